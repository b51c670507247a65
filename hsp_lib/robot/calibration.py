"""Robot calibration from the camera (Figure 13, Table 3): counts per cm and per degree by least squares.

The paper's calibration program finds "the number of signals from the encoder for 1 unit step of
the robot (30 cm) and for 90 degree rotation". This module does the same from the top-view camera:
it commands test moves of known encoder counts, measures each displacement and rotation from the
frames before and after (detector centre, robust heading), and fits ``counts = k * measured``
through the origin by least squares, separately for linear moves (``k`` = counts per cm) and turns
(``k`` = counts per degree). Distances in cm use the robot's own size as the ruler, as the paper's
equation (2) does: the median detector box side over every calibration frame is 16 cm.

With a floor calibration (:class:`hsp_lib.vision.floorcal.FloorCalibration`, notebook 06's board
views) the moves are measured on the floor instead: centres taken to floor cm through the lens and
the camera's tilt, headings measured on the floor; the calibration file then holds it too (an
optional ``floor`` section; files without one load as before, in scale mode).

Table 3 contradicts itself: 22 counts per cm but 2070 per 30 cm (69 per cm), 10 per 3 degrees
(3.3 per degree) but 900 per 90 degrees (10 per degree). :meth:`Calibration.table3` offers both
readings; the kit takes ``unit`` (the 30 cm and 90 degree rows) as the paper profile, because
Figure 15's sample packet uses exactly those counts for one unit and one quarter turn.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..kit.jsonio import read_json, write_json
from ..vision.floorcal import FloorCalibration, FloorModel, ScaleFloor, check_floor_dict
from ..vision.heading import wrap_deg
from ..vision.rig import RIG


def check_calibration_dict(d, path) -> None:
    """A ``calibration.json`` that :meth:`Calibration.load` can use, or one ValueError naming the file
    and the field: a JSON object whose ``counts_per_cm`` and ``counts_per_deg`` are JSON numbers
    (not strings, not booleans), finite and within 0.5..1000 counts (Table 3: 69 per cm, 10 per
    degree; a robot 20 times off either way is no calibration), and ``source`` (if given) a string."""
    if not isinstance(d, dict):
        raise ValueError(f"{path}: a calibration is a JSON object, got {type(d).__name__}")
    for k in ("counts_per_cm", "counts_per_deg"):
        if k not in d:
            raise ValueError(f"{path}: calibration needs counts_per_cm and counts_per_deg; {k!r} is missing")
        v = d[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ValueError(f"{path}: field {k!r} = {v!r} must be a number ({type(v).__name__} given)")
        if not math.isfinite(v) or not 0.5 <= v <= 1000:
            raise ValueError(f"{path}: field {k!r} = {v!r} must be a finite number of counts in 0.5..1000")
    if not isinstance(d.get("source", ""), str):
        raise ValueError(f"{path}: field 'source' must be a string")
    if d.get("floor") is not None:
        check_floor_dict(d["floor"], path, prefix="floor.")


@dataclass
class Calibration:
    """Encoder counts per cm of linear motion and per degree of turning (and, optionally, the floor)."""
    counts_per_cm: float
    """Encoder counts of 1 cm of linear motion."""
    counts_per_deg: float
    """Encoder counts of 1 degree of turning."""
    source: str = ""
    """Where the numbers came from."""
    floor: FloorCalibration | None = None
    """The camera's floor-plane calibration (None: scale mode, the robot's box as the ruler)."""

    def __post_init__(self):
        for k in ("counts_per_cm", "counts_per_deg"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not 0.5 <= v <= 1000:
                raise ValueError(f"calibration {k} must be a number in 0.5..1000 counts, got {v!r}")
        if self.floor is not None and not isinstance(self.floor, FloorCalibration):
            raise ValueError(f"calibration floor must be a FloorCalibration or None, got {type(self.floor).__name__}")

    def as_dict(self) -> dict:
        """The JSON form (``floor`` left out when there is none: the file then holds the counts and source only)."""
        d = {"counts_per_cm": self.counts_per_cm, "counts_per_deg": self.counts_per_deg, "source": self.source}
        if self.floor is not None:
            d["floor"] = self.floor.as_dict()
        return d

    @classmethod
    def table3(cls, reading: str = "unit") -> Calibration:
        """Table 3 as printed. ``unit``: the 30 cm and 90 degree rows (2070/30 = 69 per cm, 900/90 = 10 per
        degree, the values Figure 15's sample packet uses); ``small``: the 1 cm and 3 degree rows (22 per
        cm, 10/3 per degree). The two readings disagree by 3.1x and 3x."""
        if reading == "unit":
            return cls(2070 / 30, 900 / 90, "Table 3, 30 cm and 90 degree rows")
        if reading == "small":
            return cls(22.0, 10 / 3, "Table 3, 1 cm and 3 degree rows")
        raise ValueError(f"table3 reading must be 'unit' or 'small', got {reading!r}")

    def save(self, path) -> Path:
        return write_json(path, self.as_dict())

    @classmethod
    def load(cls, path) -> Calibration:
        path = Path(path)
        d = read_json(path, "no calibration file; run notebook 06_robot_calibration first "
                            "(or pass a calibration explicitly)")
        check_calibration_dict(d, path)
        floor = None if d.get("floor") is None else FloorCalibration.from_dict(d["floor"], path, "floor.")
        return cls(float(d["counts_per_cm"]), float(d["counts_per_deg"]), str(d.get("source", path)), floor)



# ----------------------------------------------------------------------------- test moves and the fit
def test_moves(linear_counts=(1000, 1500, 2000, 2500), turn_counts=(300, 600, 900), repeats: int = 2,
               strafe: bool = True) -> list[tuple[str, int]]:
    """The calibration sequence, ``repeats`` times: each linear count forward then backward (and, with
    ``strafe``, the two smallest strafed right then left), each turn count right then left, so the
    robot ends about where it started."""
    if repeats < 1 or not linear_counts or not turn_counts:
        raise ValueError("calibration needs at least one linear count, one turn count and repeats >= 1")
    seq = []
    for _ in range(repeats):
        for c in linear_counts:
            seq += [("forward", c), ("backward", c)]
        for c in (linear_counts[:2] if strafe else ()):
            seq += [("strafe_right", c), ("strafe_left", c)]
        for c in turn_counts:
            seq += [("turn_right", c), ("turn_left", c)]
    return seq


def fit_through_origin(counts, measured) -> tuple[float, float]:
    """Least squares ``counts = k * measured``; returns (k, relative standard error of k)."""
    c, m = np.asarray(counts, float), np.asarray(measured, float)
    if len(c) < 2 or not np.all(np.isfinite(m)) or float(m @ m) <= 0:
        raise ValueError(f"need at least two finite, non-zero measurements to fit, got {list(m)}")
    k = float(c @ m / (m @ m))
    resid = c - k * m
    se = math.sqrt(float(resid @ resid) / (len(c) - 1) / float(m @ m)) if len(c) > 1 else float("nan")
    return k, se / k


def measure(before, after, floor: float | FloorModel) -> tuple[float, float]:
    """(distance cm, signed rotation degrees, clockwise +) between two observations. ``floor``: a
    px/cm scale (scale mode, as the paper) or a floor model; the observations' headings are floor
    headings when they were measured with a floor calibration."""
    if isinstance(floor, FloorCalibration):
        a, b = floor.to_floor([before.center, after.center])
        d = math.hypot(b[0] - a[0], b[1] - a[1])
    else:
        ppc = floor.px_per_cm if isinstance(floor, ScaleFloor) else float(floor)  # type: ignore[arg-type]
        d = math.hypot(after.center[0] - before.center[0], after.center[1] - before.center[1]) / ppc
    rot = wrap_deg(after.heading - before.heading)
    return d, rot


def calibrate(session, moves=None) -> tuple[Calibration, pd.DataFrame, dict]:
    """Ask ``session`` (a :class:`hsp_lib.robot.session.Session`) to make ``moves`` (default
    :func:`test_moves`), each measured from the camera before and after, and fit. Returns the
    calibration, a table of the moves and the fit's details (:func:`fit_moves`)."""
    moves = moves or test_moves()
    floor = getattr(session, "floor", None)
    session.sync()
    before = session.observe()
    rows = []
    for mv, counts in moves:
        if mv.startswith("turn"):
            session.move([mv], rotation=counts, why="calibration")
        else:
            session.move([mv], linear=counts, why="calibration")
        after = session.settle()
        rows.append({"move": mv, "counts": counts, "before": before, "after": after})
        before = after
    return fit_moves(rows, floor)


def fit_moves(rows: list[dict], floor: FloorCalibration | None = None) -> tuple[Calibration, pd.DataFrame, dict]:
    """The fit from measured moves: ``rows`` of {"move", "counts", "before", "after"} (observations with
    ``center``, ``box`` and ``heading``). ``floor`` None (scale mode): distances in cm use the robot as
    the ruler, the median box side over every observation is the robot's diameter; a floor
    calibration: distances measured on the floor (and kept in the returned calibration)."""
    if not rows:
        raise ValueError("calibration needs at least one measured move")
    obs = [rows[0]["before"]] + [r["after"] for r in rows]
    sides = [max(o.box[2] - o.box[0], o.box[3] - o.box[1]) for o in obs]
    px_per_cm = float(np.median(sides)) / RIG.robot_diameter_cm
    ruler: float | FloorModel = px_per_cm if floor is None else floor
    table = []
    for r in rows:
        d, rot = measure(r["before"], r["after"], ruler)
        table.append({"move": r["move"], "counts": r["counts"], "distance_cm": d, "rotation_deg": rot,
                      "measured": abs(rot) if r["move"].startswith("turn") else d})
    df = pd.DataFrame(table)
    lin, rot = df[~df.move.str.startswith("turn")], df[df.move.str.startswith("turn")]
    k_lin, se_lin = fit_through_origin(lin.counts, lin.measured)
    k_rot, se_rot = fit_through_origin(rot.counts, rot.measured)
    df["fitted_counts"] = np.where(df.move.str.startswith("turn"), df.measured * k_rot, df.measured * k_lin)
    df["residual_counts"] = df.counts - df.fitted_counts
    cal = Calibration(k_lin, k_rot, f"fitted from {len(df)} camera-measured test moves"
                      + ("" if floor is None else " (on the calibrated floor)"), floor)
    details = {"px_per_cm": px_per_cm, "floor_model": "scale" if floor is None else "calibrated", "counts_per_cm": k_lin, "counts_per_cm_rel_se": se_lin,
               "counts_per_deg": k_rot, "counts_per_deg_rel_se": se_rot, "counts_per_unit_30cm": 30 * k_lin,
               "counts_per_90deg": 90 * k_rot, "n_linear": len(lin), "n_turns": len(rot)}
    return cal, df, details


def run_calibration(port: str | None = None, camera: str | None = None, *, sim=None, moves=None, detector=None,
                    config=None, robot_id: int = 1, link_kw: dict | None = None, sim_camera: dict | None = None,
                    out_dir=None, floor: FloorCalibration | None = None) -> tuple[Calibration, pd.DataFrame, dict, dict | None]:
    """Calibrate a robot: the simulated one (``port`` None; started and ended here) or a real one on
    ``port`` seen by ``camera``, through :func:`hsp_lib.robot.session.open_session` (which stops the
    robot and closes the port and the camera on every exit). The moves' event log goes to
    ``out_dir/live_log.json``. ``floor``: the camera's floor calibration (None: scale mode); the
    moves are measured on it and it is kept in the result. Returns (calibration, moves table, fit
    details, simulator report)."""
    from dataclasses import asdict

    from .session import open_session, write_log

    outcome, error = "failed", None
    with open_session(port, camera, detector=detector, sim=sim, target_cm=None, sim_camera=sim_camera,
                      config=config, robot_id=robot_id, link_kw=link_kw, floor=floor) as session:
        try:
            cal, df, details = calibrate(session, moves)
            outcome = "calibrated"
        except BaseException as e:
            error = f"{type(e).__name__}: {e}"
            raise
        finally:
            session.stop(outcome)
            write_log(out_dir, summary={"outcome": outcome, "error": error, "link": session.link.stats.as_dict()},
                      events=session.events, trajectory=session.trajectory, timings_ms=session.timings,
                      config=asdict(session.cfg))
    return cal, df, details, session.report
