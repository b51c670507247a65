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

Refuse rather than guess: the robust heading is refused (no heading, the reason in
``notes`` and :attr:`Perception.refusal`) when its red blob does not look like the rig's triangle on
the plate (:class:`hsp_lib.vision.heading.TriangleCheck`); a returned heading carries its
``confidence``. Two target-like detections are resolved by a ``known_target`` position when the
caller has one (the target does not move during a run), instead of being dropped. The paper's
heading method is kept as printed (no checks, confidence None); it is never the default.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import cv2
import numpy as np

from .detector import Detection, Detections, Detector
from .floorcal import FloorCalibration, FloorModel, heading_on_floor
from .frames import check_frame
from .gridplot import Correction, GridPlot, correction, locate, plot_grid
from .heading import METHODS, HeadingResult
from .rig import RIG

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
    frame_used: np.ndarray | None = field(repr=False, default=None)
    """The frame detection and heading ran on (brightened when dim: :func:`auto_gain`)."""
    target_resolved: bool = False
    """The target was one of several target-like detections, picked by the known target position."""
    robot_resolved: bool = False
    """The robot was one of several robot-like detections, picked by ``robot_prior`` (:func:`perceive`)."""

    @property
    def ok(self) -> bool:
        return self.correction is not None

    @property
    def confidence(self) -> float | None:
        """The returned heading's confidence (0..1; None: no heading, or a method without checks)."""
        return self.heading.confidence if self.heading is not None and self.heading.found else None

    @property
    def refusal(self) -> str:
        """Why no correction was given ("" when one was): the first reason in ``notes``."""
        return "" if self.ok else (self.notes[0] if self.notes else "no correction")


AUTO_GAIN_BELOW = 50.0
"""A frame whose median grey level (the floor, mostly) is below this is brightened before detection:
a dim room (camera gain under about 0.3) is outside what the detector was trained on (0.5-1.5)."""
AUTO_GAIN_TARGET = 90.0
"""The median grey level a dim frame is brightened to (inside the training range)."""
AUTO_GAIN_MAX = 5.0
"""The largest digital gain applied (beyond it the sensor noise dominates)."""


def auto_gain(frame: np.ndarray, below: float = AUTO_GAIN_BELOW, target: float = AUTO_GAIN_TARGET,
              max_gain: float = AUTO_GAIN_MAX) -> tuple[np.ndarray, float]:
    """``frame`` brightened (digital gain, clipped at 255) when its median grey is under ``below``;
    returns (frame, gain applied; 1.0 = unchanged)."""
    med = float(np.median(frame[::8, ::8]))
    if med >= below:
        return frame, 1.0
    g = float(min(target / max(med, 1.0), max_gain))
    return cv2.convertScaleAbs(frame, alpha=g), g


KNOWN_TARGET_TOL_PX = 40.0
"""Largest distance (px, about 10 cm) from the known target position at which one of several
target-like detections is taken as the target; none within it leaves the target not found."""


ROBOT_PRIOR_TOL_PX = 60.0
"""Largest distance (px, about 15 cm: half a 30 cm grid step) from the robot's expected position
(``robot_prior``: its last accepted position plus the commanded move) at which one of several
robot-like detections is taken as the robot; none or several within it leave the robot not found."""


def resolve_by_position(candidates: list[Detection], known, tol_px: float = KNOWN_TARGET_TOL_PX) -> Detection | None:
    """The candidate nearest ``known`` (px) if it lies within ``tol_px`` and no other does; else None."""
    near = [d for d in candidates if np.hypot(d.center[0] - known[0], d.center[1] - known[1]) <= tol_px]
    return near[0] if len(near) == 1 else None


def plate_box(floor: FloorCalibration, center_px) -> tuple[float, float, float, float]:
    """The image box (x0, y0, x1, y1 px) of the rig's plate (its known diameter on the floor) around
    the detected centre ``center_px``: the plate's size from the calibration, not from the detector's
    box (which a lens's edge or bloom make too big or too small)."""
    c = floor.to_floor([center_px])[0]
    r = RIG.robot_radius_cm
    e = floor.to_pixel([(c[0] - r, c[1]), (c[0] + r, c[1]), (c[0], c[1] - r), (c[0], c[1] + r)])
    return float(e[0, 0]), float(e[2, 1]), float(e[1, 0]), float(e[3, 1])


def perceive(frame: np.ndarray, detector: Detector, method: str = "robust", grid: GridPlot | None = None,
             timings: dict[str, list] | None = None, floor: FloorModel | None = None, known_target=None,
             known_target_tol_px: float = KNOWN_TARGET_TOL_PX, gain: bool = True, robot_prior=None,
             robot_prior_tol_px: float = ROBOT_PRIOR_TOL_PX, floor_plate: bool = True) -> Perception:
    """Detect the robot and target, measure the heading with ``method`` ("robust" or "paper"),
    plot the grid and compute the corrections.

    ``grid``: a grid plotted earlier (the live run fixes it from its first frame, as the paper does):
    the robot is located on it (:func:`hsp_lib.vision.gridplot.locate`) and the target is not needed.
    ``timings``: a dict that gets each stage's milliseconds appended under Table 11's names.
    ``floor``: the floor model (module docstring; a given ``grid`` carries its own).
    ``known_target``: the target's position (px) known from earlier frames; it resolves several
    target-like detections (:func:`resolve_by_position`). ``gain``: brighten a dim frame first
    (:func:`auto_gain`; the note says by how much). ``robot_prior``: where the robot is expected (px;
    the last accepted position plus the commanded move), an optional hint that resolves several
    robot-like detections the detector left ambiguous (:func:`resolve_by_position` within
    ``robot_prior_tol_px``); the detector's own answer is never overridden. ``floor_plate``
    (calibrated only): the heading takes the plate's size from the floor (:func:`plate_box`: the rig's 16 cm plate around the
    detected centre), so its triangle checks compare with the true plate; False: from the detector's
    box (near a wide-angle lens's edge that box is up to about 20 % too big, and every heading
    there is refused as a fragment)."""
    if method not in METHODS:
        raise ValueError(f"unknown heading method {method!r}; choose one of {sorted(METHODS)}")
    check_frame(frame)

    def timed(stage: str, t0: float):
        if timings is not None:
            timings.setdefault(stage, []).append((time.perf_counter() - t0) * 1000)

    t = time.perf_counter()
    applied = 1.0
    if gain:
        frame, applied = auto_gain(frame)
    det = detector.detect(frame, check=False)
    timed(DETECTION, t)
    p = Perception(det, notes=list(det.notes), frame_used=frame)
    if applied != 1.0:
        p.notes.append(f"dim frame brightened x{applied:.2f} before detection")
    for kind, where, tol, at in (("target", known_target, known_target_tol_px, "known"),
                                 ("robot", robot_prior, robot_prior_tol_px, "expected")):
        cands = det.alternatives.get(kind)
        if getattr(det, kind) is None and where is not None and cands:
            pick = resolve_by_position(cands, where, tol)
            if pick is not None:                  # several look-alikes: the one where it must be is kept
                setattr(det, kind, pick)
                setattr(p, f"{kind}_resolved", True)
                p.notes = [n for n in p.notes if f"{kind}s found" not in n]
                p.notes.append(f"{kind}: {len(cands)} candidates, the one at the {at} position kept")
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
    kw = {"center": det.robot.center} if method == "robust" else {}
    if calibrated:                    # measured on the floor around the robot (floorcal.heading_on_floor)
        box = plate_box(floor, det.robot.center) if floor_plate else det.robot.box     # type: ignore[arg-type]
        p.heading = heading_on_floor(frame, box, floor, METHODS[method], **kw)  # type: ignore[arg-type]
    elif method == "robust":
        p.heading = METHODS[method](frame, det.robot.box, center=det.robot.center)
    else:
        p.heading = METHODS[method](frame, det.robot.box)
    timed(HEADING, t)
    if p.heading.refused:
        p.notes.insert(0, f"heading {p.heading.reason}")
    elif not p.heading.found:
        p.notes.insert(0, f"heading not found: {p.heading.reason}")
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
