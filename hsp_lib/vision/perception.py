"""One perception cycle on a top-view frame: detect, heading, grid plot, corrections (Section 5, Table 11).

``perceive(frame, detector)`` is what the robot link calls each cycle. It never returns a
confident wrong pose: a frame that is not a usable BGR image raises ``ValueError`` (see
:mod:`hsp_lib.vision.frames`); a robot or target that is missing or ambiguous (two robots) gives
``ok = False`` with the reason in ``notes``. Angles follow :mod:`hsp_lib.vision.heading` (degrees,
clockwise in the image, 0 = +x).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .detector import Detections, Detector
from .frames import check_frame
from .gridplot import Correction, GridPlot, correction, plot_grid
from .heading import METHODS, HeadingResult


@dataclass
class Perception:
    detections: Detections
    heading: HeadingResult | None = None
    grid: GridPlot | None = None
    correction: Correction | None = None
    notes: list = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.correction is not None


def perceive(frame: np.ndarray, detector: Detector, method: str = "robust") -> Perception:
    """Detect the robot and target, measure the heading with ``method`` ("robust" or "paper"),
    plot the grid and compute the corrections."""
    if method not in METHODS:
        raise ValueError(f"unknown heading method {method!r}; choose one of {sorted(METHODS)}")
    check_frame(frame)
    det = detector.detect(frame, check=False)
    p = Perception(det, notes=list(det.notes))
    if det.robot is None:
        p.notes.append("robot not found")
    if det.target is None:
        p.notes.append("target not found")
    if det.robot is None:
        return p
    p.heading = METHODS[method](frame, det.robot.box)
    if not p.heading.found:
        p.notes.append(f"heading not found: {p.heading.reason}")
    if det.target is None:
        return p
    p.grid = plot_grid(det.robot.box, det.robot.center, det.target.center, frame.shape[1::-1])
    if p.heading.found:
        p.correction = correction(p.grid, p.heading.heading)
    return p
