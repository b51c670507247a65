"""What a live run measures on and where its files are: the floor section or the paper's box step, the
simulated camera, and the repository's default model, calibration and output paths.

:func:`live_floor` picks what a run measures on (``grid_step``: ``floor``, through the calibration
file's floor section, or ``box``, the paper's equation 2 with one px/cm scale) and the simulated
camera (notebook 06's hidden real-rig camera or the perfect one), refusing a floor section that is
not the simulated camera's. The single-robot run (:mod:`hsp_lib.robot.live`) and the fleet run
(:mod:`hsp_lib.robot.fleet_cli`) both use it.
"""
from __future__ import annotations

from pathlib import Path

from ..rl.rundir import run_name
from .calibration import Calibration

# ----------------------------------------------------------------------------- which floor the run measures on
GRID_STEPS = ("floor", "box")
"""How pixels become floor cm and cells: ``floor`` through the calibration file's floor section (the
default), ``box`` the paper's equation 2 (the step from the robot's detector box, one px/cm scale)."""
SIM_CAMERAS = ("hidden", "perfect")
"""The simulated camera: ``hidden`` a real rig's (notebook 06's hidden camera, calibrated from the
board), ``perfect`` the kit's ideal renders (straight above, no lens distortion)."""
FLOOR_MATCH_PX = 1.0
"""A floor section is the simulated camera's when a board lying at a fresh place reprojects within this."""


def live_floor(calibration: Calibration, grid_step: str = "floor", sim_camera: str | None = None,
               floor_camera_seed: int = 0, floor_tilt_max_deg: float = 8.0, where: str = "calibration file"):
    """The calibration the run measures with and the simulated camera's model: ``grid_step`` (one of
    :data:`GRID_STEPS`; ``floor`` needs the file's floor section), ``sim_camera`` (one of
    :data:`SIM_CAMERAS`, None for a real camera; ``hidden`` is
    :func:`hsp_lib.robot.camera.hidden_camera_model` of ``floor_camera_seed``). On the simulator a
    floor section must be that camera's: a board at a fresh place reprojects within
    :data:`FLOOR_MATCH_PX` (else ValueError naming ``where``). Returns (calibration, camera model or
    None, reprojection px or None)."""
    from ..vision import floorcal_eval
    from .camera import hidden_camera_model

    if grid_step not in GRID_STEPS:
        raise ValueError(f"grid step must be one of {list(GRID_STEPS)}, got {grid_step!r}")
    if sim_camera is not None and sim_camera not in SIM_CAMERAS:
        raise ValueError(f"simulated camera must be one of {list(SIM_CAMERAS)}, got {sim_camera!r}")
    if grid_step == "floor" and calibration.floor is None:
        raise ValueError(f"{where}: no floor section, so grid step 'floor' has nothing to measure through; calibrate "
                         "the camera from the board (notebook 06, save_floor) or use grid step 'box' (the paper's)")
    floor = calibration.floor if grid_step == "floor" else None
    cal = Calibration(calibration.counts_per_cm, calibration.counts_per_deg, calibration.source, floor)
    model = hidden_camera_model(floor_camera_seed, floor_tilt_max_deg) if sim_camera == "hidden" else None
    reproj = None
    if sim_camera is not None and floor is not None:
        reproj = floorcal_eval.check_reprojection(floor, model)
        if not reproj < FLOOR_MATCH_PX:
            raise ValueError(f"{where}: its floor section is not this simulated camera's ({sim_camera}, floor camera seed "
                             f"{floor_camera_seed}): a board at a fresh place reprojects {reproj:.1f} px off; calibrate "
                             "the same camera (notebook 06's floor_camera_seed and floor_tilt_max_deg) or use grid step 'box'")
    return cal, model, reproj


# ----------------------------------------------------------------------------- the repository's paths
REPO = Path(__file__).resolve().parents[2]
DEFAULT_MODEL = REPO / "results" / "runs" / run_name(16, "hsp-dqn", 0)
DEFAULT_CALIBRATION = REPO / "results" / "calibration" / "calibration.json"
DEFAULT_OUT = REPO / "results" / "live" / "cli"  # git-ignored
