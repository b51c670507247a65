"""Which floor the live run measures on: the calibration's floor section (default) or the paper's box step."""
import numpy as np
import pytest

from hsp_lib.robot.calibration import Calibration
from hsp_lib.robot.camera import SimCamera, hidden_camera_model
from hsp_lib.robot.live import live_floor
from hsp_lib.vision.floorcal import FloorCalibration, floor_homography


def exact_floor(cam):
    """The exact floor calibration of ``cam`` (from its own projections of floor points; no rendering)."""
    grid_cm = np.random.default_rng(0).uniform([0, 0], [210, 157], (60, 2))
    return FloorCalibration(cam.matrix, cam.dist, floor_homography(cam.floor_to_px(grid_cm), grid_cm, cam.matrix, cam.dist))


def test_hidden_camera_model_is_the_sim_cameras(tmp_path):
    assert SimCamera(tmp_path / "p.json", None, seed=3, hidden_camera=True, tilt_max_deg=6.0).camera_model == \
        hidden_camera_model(3, 6.0)


@pytest.mark.slow
def test_floor_step_uses_the_floor_section_checked_against_the_simulated_camera():
    cam = hidden_camera_model(0)
    cal = Calibration(60.0, 10.0, "test", exact_floor(cam))
    run_cal, model, reproj = live_floor(cal, "floor", "hidden", 0)
    assert run_cal.floor is cal.floor and model == cam and reproj < 0.5
    # the paper's box step: no floor section in the run, through the same hidden camera
    box_cal, model, reproj = live_floor(cal, "box", "hidden", 0)
    assert box_cal.floor is None and box_cal.counts_per_cm == 60.0 and model == cam and reproj is None
    # a floor section made for another camera is refused, naming the file
    with pytest.raises(ValueError, match="cal.json: its floor section is not this simulated camera's"):
        live_floor(cal, "floor", "perfect", where="cal.json")
    with pytest.raises(ValueError, match="not this simulated camera's"):
        live_floor(cal, "floor", "hidden", 1)
    # a real camera: nothing to check it against
    assert live_floor(cal, "floor", None)[1:] == (None, None)


def test_floor_step_without_a_floor_section_names_the_file_and_the_way_out():
    with pytest.raises(ValueError, match="cal.json: no floor section.*'box'"):
        live_floor(Calibration.table3("unit"), "floor", "perfect", where="cal.json")
    with pytest.raises(ValueError, match="grid step must be one of"):
        live_floor(Calibration.table3("unit"), "cells")
    with pytest.raises(ValueError, match="simulated camera must be one of"):
        live_floor(Calibration.table3("unit"), "box", "fisheye")
    cal, model, _ = live_floor(Calibration.table3("unit"), "box", "perfect")
    assert cal.floor is None and model is None
