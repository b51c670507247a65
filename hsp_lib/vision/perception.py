"""One perception cycle on a top-view frame: detect, heading, grid plot, corrections (Section 5, Table 11).

``perceive(frame, detector)`` is what the live run calls each cycle (through
:meth:`hsp_lib.robot.session.Session.observe`). It never returns a
confident wrong pose: a frame that is not a usable BGR image raises ``ValueError`` (see
:mod:`hsp_lib.vision.frames`); a robot or target that is missing or ambiguous (two robots) gives
``ok = False`` with the reason in ``notes``. Angles follow :mod:`hsp_lib.vision.heading` (degrees,
clockwise in the image, 0 = +x).

``floor`` (a :mod:`hsp_lib.vision.floorcal` model) is how pixels become floor positions: None is
the paper's scale mode (the robot's box as the ruler, exactly as before); a ``FloorCalibration``
takes the detector's centres to floor cm (``robot_floor``, ``target_floor``), measures the heading
on the floor (:func:`hsp_lib.vision.floorcal.heading_on_floor`: the robot's surroundings resampled
as a perfect camera would see them, so ``heading.heading`` is the floor heading) and plots the grid
on the floor.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .detector import Detections, Detector
from .floorcal import FloorCalibration, FloorModel, heading_on_floor
from .frames import check_frame
from .gridplot import Correction, GridPlot, correction, locate, plot_grid
from .heading import METHODS, HeadingResult

# Table 11's names of the perception stages (the live run adds its own; notebook 07 joins on them)
DETECTION = "object detection"
HEADING = "heading of the robot"
PARCELING = "parceling the environment"


@dataclass
class Perception:
    detections: Detections
    heading: HeadingResult | None = None
    grid: GridPlot | None = None
    correction: Correction | None = None
    notes: list = field(default_factory=list)
    robot_floor: tuple | None = None
    """The robot's centre on the floor, cm (scale mode: px over the box's scale)."""
    target_floor: tuple | None = None
    """The target's centre on the floor, cm."""

    @property
    def ok(self) -> bool:
        return self.correction is not None


def perceive(frame: np.ndarray, detector: Detector, method: str = "robust", grid: GridPlot | None = None,
             timings: dict[str, list] | None = None, floor: FloorModel | None = None) -> Perception:
    """Detect the robot and target, measure the heading with ``method`` ("robust" or "paper"),
    plot the grid and compute the corrections.

    ``grid``: a grid plotted earlier (the live run fixes it from its first frame, as the paper does):
    the robot is located on it (:func:`hsp_lib.vision.gridplot.locate`) and the target is not needed.
    ``timings``: a dict that gets each stage's milliseconds appended under Table 11's names.
    ``floor``: the floor model (module docstring; a given ``grid`` carries its own)."""
    if method not in METHODS:
        raise ValueError(f"unknown heading method {method!r}; choose one of {sorted(METHODS)}")
    check_frame(frame)

    def timed(stage: str, t0: float):
        if timings is not None:
            timings.setdefault(stage, []).append((time.perf_counter() - t0) * 1000)

    t = time.perf_counter()
    det = detector.detect(frame, check=False)
    timed(DETECTION, t)
    p = Perception(det, notes=list(det.notes))
    if det.robot is None:
        p.notes.append("robot not found")
    if det.target is None:
        p.notes.append("target not found")
    if det.robot is None:
        return p
    if grid is not None:                  # a grid plotted earlier keeps the floor model it was plotted with
        floor = grid.floor
    calibrated = isinstance(floor, FloorCalibration)
    if calibrated:
        pts = [det.robot.center] + ([det.target.center] if det.target is not None else [])
        f = floor.to_floor(pts)                                        # type: ignore[union-attr]
        p.robot_floor = (float(f[0, 0]), float(f[0, 1]))
        if det.target is not None:
            p.target_floor = (float(f[1, 0]), float(f[1, 1]))
    t = time.perf_counter()
    if calibrated:                    # measured on the floor around the robot (floorcal.heading_on_floor)
        p.heading = heading_on_floor(frame, det.robot.box, floor, METHODS[method])  # type: ignore[arg-type]
    else:
        p.heading = METHODS[method](frame, det.robot.box)
    timed(HEADING, t)
    if not p.heading.found:
        p.notes.append(f"heading not found: {p.heading.reason}")
    if grid is not None:
        p.grid = locate(grid, det.robot.center)
    elif det.target is None:
        return p
    else:
        t = time.perf_counter()
        p.grid = plot_grid(det.robot.box, det.robot.center, det.target.center, frame.shape[1::-1], floor=floor)
        timed(PARCELING, t)
    if not calibrated:
        p.robot_floor = p.grid.robot_floor
        if det.target is not None:
            p.target_floor = tuple(float(v) / p.grid.px_per_cm for v in det.target.center)
    if p.heading.heading is not None:
        p.correction = correction(p.grid, p.heading.heading)
    return p
