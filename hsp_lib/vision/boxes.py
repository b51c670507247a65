"""Static obstacles on the rig's floor: the box as data, its placement checks, its render and its detection.

A box is a cube-like obstacle of one kind, :class:`BoxSpec` (footprint side, height, colour of its
top face), standing at floor positions (cm, :mod:`hsp_lib.vision.rig`'s convention: from the view's
top-left corner, x right, y down). :data:`BOX` is the kit's box.

- :func:`check_boxes`: bad placements are refused with one ValueError naming the field (``boxes[i]``):
  a footprint off the floor the camera sees, one on the target's plot or over the target marker, one
  on the robot's start plot or touching the robot's plate.
- :func:`stop_before`: where the robot's plate stops when a straight move would push it into a box
  (the simulated robot's bump); :func:`disc_hits` whether a plate overlaps one.
- :func:`overlay`: a drawing hook for :func:`hsp_lib.vision.scene.render` (``overlay=``): the boxes
  are drawn onto the floor canvas after the scene has drawn the robot and the target, the top face in
  the spec's colour and the sides in a darker shade. The top face lies ``height_cm`` above the floor,
  so it is drawn where the camera's rays through it meet the floor (scaled away from the point below
  the camera by H / (H - h)): through a tilted camera the canvas is resampled along the same rays,
  so the top face lands where that camera sees it.
- :func:`detect`: finds the top faces in a frame by colour, takes them to the floor through the
  grid's floor model (or its one px/cm scale), undoes the parallax of the height (towards the point
  below the camera, from the floor calibration's recovered pose, or the view's centre at the rig's
  180 cm), and marks every plot the footprint overlaps by more than ``overlap_cm`` as blocked.

The box is its own dataclass beside :class:`~hsp_lib.vision.rig.Rig`, not a field of it: the rig's
constants feed the detector, the floor calibration and the heading code, whose results (notebooks 04
and 05) are recorded against the rig module's code; a box is an optional thing on the floor, not a
property of the camera or the robot.
"""
from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field

import cv2
import numpy as np

from .rig import RIG

CAMERA_HEIGHT_CM = 180.0
"""The rig's camera height (Section 5): the parallax of a box's top face when no floor calibration
says better."""


@dataclass(frozen=True)
class BoxSpec:
    """One kind of box: a square footprint, a height and the colour (BGR) of its top face."""
    side_cm: float = 20.0
    """Side of the square footprint (and top face); at most one plot (``RIG.cell_cm``)."""
    height_cm: float = 12.0
    """Height above the floor: the camera sees the top face displaced away from the point below it."""
    bgr: tuple[int, int, int] = (200, 110, 30)
    """Top face colour, a saturated blue: far from the floor palette, the plate, the red triangle and the green target."""
    side_shade: float = 0.55
    """The sides are drawn at this fraction of the top's brightness (the detector keeps tops only)."""

    def __post_init__(self):
        if not 0 < self.side_cm <= RIG.cell_cm:
            raise ValueError(f"box spec side_cm: must be in (0, {RIG.cell_cm:g}] cm, got {self.side_cm!r}")
        if not 0 <= self.height_cm < CAMERA_HEIGHT_CM / 2:
            raise ValueError(f"box spec height_cm: must be in [0, {CAMERA_HEIGHT_CM / 2:g}) cm, got {self.height_cm!r}")
        if len(self.bgr) != 3 or not all(0 <= int(v) <= 255 for v in self.bgr):
            raise ValueError(f"box spec bgr: must be three values 0..255, got {self.bgr!r}")
        if not 0 < self.side_shade < 1:
            raise ValueError(f"box spec side_shade: must be in (0, 1), got {self.side_shade!r}")


BOX = BoxSpec()
"""The kit's box."""


def footprint(xy, spec: BoxSpec = BOX) -> tuple[float, float, float, float]:
    """The box's footprint (x0, y0, x1, y1) cm."""
    h = spec.side_cm / 2
    return float(xy[0]) - h, float(xy[1]) - h, float(xy[0]) + h, float(xy[1]) + h


def _rect_disc_gap(rect, xy, r: float) -> float:
    """Distance from the disc of radius ``r`` at ``xy`` to the rectangle (negative: they overlap)."""
    x0, y0, x1, y1 = rect
    dx = max(x0 - xy[0], 0.0, xy[0] - x1)
    dy = max(y0 - xy[1], 0.0, xy[1] - y1)
    return math.hypot(dx, dy) - r


def disc_hits(boxes: Iterable, xy, r: float, spec: BoxSpec = BOX) -> bool:
    """Whether a disc of radius ``r`` cm at ``xy`` overlaps any box's footprint."""
    return any(_rect_disc_gap(footprint(b, spec), xy, r) < 0 for b in boxes)


def stop_before(boxes: Sequence, start, end, r: float, spec: BoxSpec = BOX, step_cm: float = 0.25):
    """Where a plate of radius ``r`` moving straight from ``start`` to ``end`` (cm) stops: ``end`` if
    it touches no box on the way, else the last point (to ``step_cm``) before contact. Returns
    ``(x, y, bumped)``."""
    if not len(boxes):
        return float(end[0]), float(end[1]), False
    sx, sy = float(start[0]), float(start[1])
    dx, dy = float(end[0]) - sx, float(end[1]) - sy
    n = max(1, int(math.ceil(math.hypot(dx, dy) / step_cm)))
    last = (sx, sy)
    for i in range(1, n + 1):
        p = (sx + dx * i / n, sy + dy * i / n)
        if disc_hits(boxes, p, r, spec):
            return last[0], last[1], True
        last = p
    return float(end[0]), float(end[1]), False


def cell_of(xy, target_cm) -> tuple[int, int]:
    """The plot offset (columns, rows from the target's plot) of floor point ``xy``: plots are
    ``RIG.cell_cm`` squares laid out from the target's centre."""
    return (int(math.floor((xy[0] - target_cm[0]) / RIG.cell_cm + 0.5)),
            int(math.floor((xy[1] - target_cm[1]) / RIG.cell_cm + 0.5)))


def check_boxes(boxes, target_cm=None, start_cm=None, spec: BoxSpec = BOX, name: str = "boxes") -> list[tuple]:
    """The placements as a list of (x, y) cm, or ValueError naming the field: each box must lie on the
    floor the camera sees, off the target's plot and marker and off the robot's start plot and plate."""
    out: list[tuple] = []
    if boxes is None:
        return out
    for i, b in enumerate(boxes):
        f = f"{name}[{i}]"
        try:
            x, y = (float(v) for v in b)
        except (TypeError, ValueError):
            raise ValueError(f"{f}: a box is (x_cm, y_cm), got {b!r}") from None
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError(f"{f}: position must be finite, got {b!r}")
        x0, y0, x1, y1 = footprint((x, y), spec)
        if x0 < 0 or y0 < 0 or x1 > RIG.view_w_cm or y1 > RIG.view_h_cm:
            raise ValueError(f"{f}: the box at ({x:g}, {y:g}) cm is off the floor the camera sees "
                             f"(0..{RIG.view_w_cm:g} x 0..{RIG.view_h_cm:g} cm for its {spec.side_cm:g} cm footprint)")
        if target_cm is not None:
            t = (float(target_cm[0]), float(target_cm[1]))
            ht = RIG.target_side_cm / 2
            over = x0 < t[0] + ht and x1 > t[0] - ht and y0 < t[1] + ht and y1 > t[1] - ht
            if over or cell_of((x, y), t) == (0, 0):
                raise ValueError(f"{f}: the box at ({x:g}, {y:g}) cm is on the target's plot (target at "
                                 f"({t[0]:g}, {t[1]:g}) cm)")
            if start_cm is not None:
                s = (float(start_cm[0]), float(start_cm[1]))
                if cell_of((x, y), t) == cell_of(s, t) or disc_hits([(x, y)], s, RIG.robot_radius_cm, spec):
                    raise ValueError(f"{f}: the box at ({x:g}, {y:g}) cm is on the robot's start plot (robot at "
                                     f"({s[0]:g}, {s[1]:g}) cm)")
        out.append((x, y))
    return out


def to_json(boxes, spec: BoxSpec = BOX) -> str:
    """Placements and their spec as the JSON text the simulated robot's ``--boxes`` takes ("" for none)."""
    if not boxes:
        return ""
    return json.dumps({"spec": {**asdict(spec), "bgr": list(spec.bgr)}, "at": [[float(x), float(y)] for x, y in boxes]})


def from_json(text: str) -> tuple[list[tuple], BoxSpec]:
    """Inverse of :func:`to_json`: (placements, spec)."""
    if not text:
        return [], BOX
    d = json.loads(text)
    spec = BoxSpec(**{**d["spec"], "bgr": tuple(int(v) for v in d["spec"]["bgr"])})
    return [(float(x), float(y)) for x, y in d["at"]], spec


# ----------------------------------------------------------------------------- the render
def overlay(boxes: Sequence, spec: BoxSpec = BOX, camera=None) -> Callable[[np.ndarray, object], None]:
    """A :func:`hsp_lib.vision.scene.render` ``overlay`` hook drawing ``boxes`` (floor cm) as the camera
    ``camera`` (a :class:`hsp_lib.vision.scene.CameraModel`, None: the perfect one) sees them."""
    below = (RIG.view_w_cm / 2, RIG.view_h_cm / 2) if camera is None else tuple(camera.below_cm)
    height = CAMERA_HEIGHT_CM if camera is None else float(camera.height_cm)
    lift = height / (height - spec.height_cm)
    top_bgr = np.asarray(spec.bgr, np.float32)

    def draw(img: np.ndarray, truth=None) -> None:
        for b in boxes:
            x0, y0, x1, y1 = footprint(b, spec)
            foot = np.array([(x0, y0), (x1, y0), (x1, y1), (x0, y1)])
            top = np.asarray(below) + (foot - np.asarray(below)) * lift
            px = lambda pts: np.array([RIG.cm_to_px(*p) for p in pts])      # noqa: E731
            hull = cv2.convexHull(np.round(np.vstack([px(foot), px(top)]) * 16).astype(np.int32))
            cv2.fillPoly(img, [hull], tuple(float(v) for v in top_bgr * spec.side_shade), cv2.LINE_AA, shift=4)
            cv2.fillPoly(img, [np.round(px(top) * 16).astype(np.int32)], tuple(float(v) for v in top_bgr),
                         cv2.LINE_AA, shift=4)
    return draw


# ----------------------------------------------------------------------------- the detection
@dataclass
class BoxDetection:
    """What :func:`detect` found: each box's footprint on the floor and the plots they block."""
    footprints_cm: list[tuple] = field(default_factory=list)
    """(x0, y0, x1, y1) floor cm, after the parallax correction."""
    blocked: list[tuple] = field(default_factory=list)
    """(column, row) plots of the grid a footprint overlaps, sorted."""
    areas_px: list[int] = field(default_factory=list)

    def as_dict(self) -> dict:
        return asdict(self)


def colour_mask(frame: np.ndarray, spec: BoxSpec = BOX, hue_tol: int = 12) -> np.ndarray:
    """Pixels of the top face's colour: its hue within ``hue_tol`` (OpenCV's 0..179), at least half
    its saturation and three quarters of its brightness (the darker sides are left out)."""
    hsv = cv2.cvtColor(frame, cv2.COLOR_BGR2HSV)
    ref = np.asarray(cv2.cvtColor(np.array([[spec.bgr]], np.uint8), cv2.COLOR_BGR2HSV))[0, 0].astype(int)
    dh = np.abs(hsv[..., 0].astype(int) - ref[0])
    dh = np.minimum(dh, 180 - dh)
    m = (dh <= hue_tol) & (hsv[..., 1] >= ref[1] * 0.5) & (hsv[..., 2] >= ref[2] * 0.75)
    return cv2.morphologyEx(m.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))


def detect(frame: np.ndarray, grid, spec: BoxSpec = BOX, overlap_cm: float = 3.0,
           min_area_frac: float = 0.25) -> BoxDetection:
    """The boxes in ``frame`` and the plots of ``grid`` (a :class:`hsp_lib.vision.gridplot.GridPlot`)
    they block. A colour blob counts when its area is at least ``min_area_frac`` of a top face's at
    the grid's scale; a plot is blocked when a footprint overlaps it by more than ``overlap_cm`` along
    both axes (a box inside its plot blocks only that plot; one across a border blocks both)."""
    mask = colour_mask(frame, spec)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    face_px = (spec.side_cm * grid.px_per_cm) ** 2
    floor = grid.floor if grid.calibrated else None
    if floor is not None:
        pose = floor.camera_pose()
        below, height = np.asarray(pose["below_cm"], float), float(pose["height_cm"])
    else:
        below, height = np.array([RIG.view_w_cm / 2, RIG.view_h_cm / 2]), CAMERA_HEIGHT_CM
    shrink = (height - spec.height_cm) / height
    xs, ys = np.asarray(grid.xs_cm, float), np.asarray(grid.ys_cm, float)
    hx = abs(xs[1] - xs[0]) / 2 if len(xs) > 1 else RIG.cell_cm / 2
    hy = abs(ys[1] - ys[0]) / 2 if len(ys) > 1 else RIG.cell_cm / 2
    out = BoxDetection()
    blocked: set[tuple] = set()
    for i in range(1, n):
        area = int(stats[i, cv2.CC_STAT_AREA])
        if area < min_area_frac * face_px:
            continue
        v, u = np.nonzero(labels == i)
        px = np.column_stack([u, v]).astype(float)[:: max(1, area // 2000)]
        cm = floor.to_floor(px) if floor is not None else px / grid.px_per_cm
        cm = below + (np.asarray(cm, float) - below) * shrink
        (x0, y0), (x1, y1) = np.percentile(cm, 1, axis=0), np.percentile(cm, 99, axis=0)
        out.footprints_cm.append((float(x0), float(y0), float(x1), float(y1)))
        out.areas_px.append(area)
        for c, cx in enumerate(xs):
            for r, cy in enumerate(ys):
                if (min(x1, cx + hx) - max(x0, cx - hx) > overlap_cm
                        and min(y1, cy + hy) - max(y0, cy - hy) > overlap_cm):
                    blocked.add((c, r))
    out.blocked = sorted(blocked)
    return out
