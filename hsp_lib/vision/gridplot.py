"""Plotting the real environment into 30 cm cells (Section 5.2, equations 2-4, Figures 20 and 23).

- Equation (2): the step between plot centres in px, from the robot's detector box: the 16 cm robot
  spans ``d`` px, so 30 cm is ``30 / 16 * d`` px (``d`` = the larger box side, so a box clipped at
  the image border still measures the robot).
- Equation (3): plot centres ``Goal ± a * Step_d`` (x) and ``Goal ± b * Step_d`` (y), integer a, b,
  kept strictly inside the image: the grid is referenced to the target centre.
- Equation (4): the distance from the robot to every centre (the paper prints a minus under the
  root; it is the Euclidean distance, a plus); the nearest centre is the robot's start plot.
- The corrections that put the robot on that centre facing a grid direction: first the turn of
  Figure 22 (:func:`hsp_lib.vision.heading.direction_correction`), then the linear moves in the robot's
  own frame after that turn (forward/backward, right/left; the robot is omni-wheeled).

Coordinates are image px (x right, y down); headings follow :mod:`hsp_lib.vision.heading` (degrees,
clockwise, 0 = +x). Grid indices are (column, row) from the top-left plot, and offsets (a, b) from
the target's plot, both y down.

Two floor models (:mod:`hsp_lib.vision.floorcal`):

- **scale mode** (``floor`` None or a :class:`~hsp_lib.vision.floorcal.ScaleFloor`): the paper's
  equations as above, in px, with one px/cm scale (from the robot's box, or the one given); exact
  only for a perfect camera straight above the floor.
- **calibrated** (a :class:`~hsp_lib.vision.floorcal.FloorCalibration`): the plot centres are laid
  out on the floor, ``target + (a, b) * 30 cm``, the robot's centre is taken to the floor and the
  nearest centre and the corrections are found there (the box is not needed as a ruler); the
  centres are drawn back into the image through the calibration (``centres``, :func:`draw_grid`).
  The grid is the largest rectangle of plots around the target whose centres all lie strictly
  inside the image. ``xs``/``ys`` then hold the centres' px along the target's row and column
  (for drawing only).
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from .floorcal import FloorCalibration, FloorModel, ScaleFloor
from .heading import DirectionCorrection, direction_correction
from .rig import RIG


def step_px(robot_box, cell_cm: float = RIG.cell_cm, robot_cm: float = RIG.robot_diameter_cm) -> float:
    """Equation (2): the plot step in px from the robot's box (x0, y0, x1, y1)."""
    x0, y0, x1, y1 = (float(v) for v in robot_box)
    d = max(x1 - x0, y1 - y0)
    if not np.isfinite(d) or d <= 0:
        raise ValueError(f"robot box {robot_box!r} has no extent; cannot scale the grid")
    return cell_cm / robot_cm * d


def plot_centres(goal, step: float, image_wh=RIG.image_wh) -> tuple[np.ndarray, np.ndarray, int, int]:
    """Equation (3): column x-centres and row y-centres strictly inside the image, and the indices of
    the target's column and row in them."""
    if not step > 0:
        raise ValueError(f"step must be positive, got {step!r}")
    gx, gy = (float(v) for v in goal)
    w, h = image_wh
    if not (0 <= gx < w and 0 <= gy < h):
        raise ValueError(f"target centre {goal!r} lies outside the {w}x{h} image")

    def axis(g, n):
        lo, hi = int(np.ceil(-g / step)), int(np.floor((n - g) / step))
        ks = np.arange(lo, hi + 1)
        v = g + ks * step
        keep = (v > 0) & (v < n)
        return v[keep], int(np.nonzero(ks[keep] == 0)[0][0])

    xs, ix = axis(gx, w)
    ys, iy = axis(gy, h)
    return xs, ys, ix, iy


@dataclass
class GridPlot:
    """The plotted environment and the robot's place in it."""
    step_px: float
    xs: np.ndarray               # column centres, px
    ys: np.ndarray               # row centres, px
    target_cell: tuple           # (column, row) of the target's plot
    robot_cell: tuple            # (column, row) of the plot nearest the robot
    robot_offset: tuple          # robot_cell - target_cell, (a, b) in plots
    robot_center: tuple
    nearest_center: tuple        # centre of robot_cell, px
    distance_px: float           # equation (4) minimum
    px_per_cm: float             # d / 16 (calibrated: 30 cm's px at the target, for drawing and logs)
    floor: FloorModel | None = None
    """The floor model the grid was plotted with (None: scale mode at ``px_per_cm``)."""
    xs_cm: np.ndarray | None = None
    """Column centres, floor cm (scale mode: ``xs / px_per_cm``)."""
    ys_cm: np.ndarray | None = None
    """Row centres, floor cm."""
    robot_floor: tuple | None = None
    """The robot's centre on the floor, cm."""
    nearest_floor: tuple | None = None
    """The centre of ``robot_cell`` on the floor, cm."""

    @property
    def calibrated(self) -> bool:
        """Plotted through a floor calibration (not the single px/cm scale)."""
        return isinstance(self.floor, FloorCalibration)

    @property
    def shape(self) -> tuple[int, int]:
        """(columns, rows) of the plotted grid."""
        return len(self.xs), len(self.ys)

    @property
    def centres(self) -> np.ndarray:
        """All plot centres, (rows * columns, 2) px, row-major (calibrated: drawn back into the image)."""
        if self.calibrated:
            return self.floor.to_pixel(self.centres_cm)   # type: ignore[union-attr]
        gx, gy = np.meshgrid(self.xs, self.ys)
        return np.column_stack([gx.ravel(), gy.ravel()])

    @property
    def centres_cm(self) -> np.ndarray:
        """All plot centres, (rows * columns, 2) floor cm, row-major."""
        gx, gy = np.meshgrid(np.asarray(self.xs_cm), np.asarray(self.ys_cm))
        return np.column_stack([gx.ravel(), gy.ravel()])

    def centre_px(self, cell) -> tuple[float, float]:
        """The px of ``cell``'s (column, row) centre."""
        if self.calibrated:
            return tuple(float(v) for v in self.floor.to_pixel([(self.xs_cm[cell[0]], self.ys_cm[cell[1]])])[0])  # type: ignore
        return float(self.xs[cell[0]]), float(self.ys[cell[1]])

    @property
    def distance_cm(self) -> float:
        """Equation (4)'s minimum on the floor, cm."""
        if self.calibrated:
            return float(np.hypot(self.nearest_floor[0] - self.robot_floor[0], self.nearest_floor[1] - self.robot_floor[1]))  # type: ignore
        return self.distance_px / self.px_per_cm

    def floor_delta_cm(self) -> tuple[float, float]:
        """The floor move (dx, dy) cm from the robot's centre to its plot's centre."""
        if self.calibrated:
            return (float(self.nearest_floor[0] - self.robot_floor[0]),      # type: ignore[index]
                    float(self.nearest_floor[1] - self.robot_floor[1]))      # type: ignore[index]
        return ((self.nearest_center[0] - self.robot_center[0]) / self.px_per_cm,
                (self.nearest_center[1] - self.robot_center[1]) / self.px_per_cm)


def floor_distance_cm(model: FloorModel | None, a_px, b_px, px_per_cm: float) -> float:
    """Floor distance between two image points: through ``model`` when it is a calibration, else
    (scale mode) their px distance over ``px_per_cm`` (a ScaleFloor's own scale when given)."""
    if isinstance(model, FloorCalibration):
        fa, fb = model.to_floor(np.array([a_px, b_px], float))
        return float(np.hypot(*(fb - fa)))
    ppc = model.px_per_cm if isinstance(model, ScaleFloor) else px_per_cm
    return float(np.hypot(b_px[0] - a_px[0], b_px[1] - a_px[1]) / ppc)


def _scale_fields(plot: GridPlot) -> GridPlot:
    s = plot.px_per_cm
    return replace(plot, floor=ScaleFloor(s), xs_cm=plot.xs / s, ys_cm=plot.ys / s,
                   robot_floor=(plot.robot_center[0] / s, plot.robot_center[1] / s),
                   nearest_floor=(plot.nearest_center[0] / s, plot.nearest_center[1] / s))


def plot_grid(robot_box, robot_center, target_center, image_wh=RIG.image_wh,
              floor: FloorModel | None = None) -> GridPlot:
    """Equations (2)-(4) from the robot's box and centre and the target's centre (all px).

    ``floor`` None: scale mode with equation (2)'s scale from the box; a ScaleFloor: scale mode at
    its scale; a FloorCalibration: the grid laid out on the floor (module docstring)."""
    if isinstance(floor, FloorCalibration):
        return _plot_calibrated(floor, robot_center, target_center, image_wh)
    step = step_px(robot_box) if floor is None else RIG.cell_cm * float(floor.px_per_cm)   # type: ignore[attr-defined]
    xs, ys, ix, iy = plot_centres(target_center, step, image_wh)
    ax, ay = (float(v) for v in robot_center)
    d = np.hypot(ax - xs[None, :], ay - ys[:, None])                    # equation (4), rows x columns
    r, c = np.unravel_index(int(np.argmin(d)), d.shape)
    return _scale_fields(GridPlot(step, xs, ys, (ix, iy), (int(c), int(r)), (int(c) - ix, int(r) - iy), (ax, ay),
                                  (float(xs[c]), float(ys[r])), float(d[r, c]), step / RIG.cell_cm))


def _inside(px: np.ndarray, image_wh) -> np.ndarray:
    w, h = image_wh
    return (px[..., 0] > 0) & (px[..., 0] < w) & (px[..., 1] > 0) & (px[..., 1] < h)


def _plot_calibrated(floor: FloorCalibration, robot_center, target_center, image_wh) -> GridPlot:
    w, h = image_wh
    gx, gy = (float(v) for v in target_center)
    if not (0 <= gx < w and 0 <= gy < h):
        raise ValueError(f"target centre {target_center!r} lies outside the {w}x{h} image")
    tf = floor.to_floor([target_center])[0]
    step = RIG.cell_cm
    span = int(np.ceil(2 * max(RIG.view_w_cm, RIG.view_h_cm) / step))   # wider than any camera sees
    ks = np.arange(-span, span + 1)
    a, b = np.meshgrid(ks, ks)                                          # b rows (y), a columns (x)
    px = floor.to_pixel(np.column_stack([tf[0] + step * a.ravel(), tf[1] + step * b.ravel()])).reshape(*a.shape, 2)
    ok = _inside(px, image_wh)
    z = span                                                            # index of offset 0
    if not ok[z, z]:
        raise ValueError(f"target centre {target_center!r} does not map back inside the image")

    def run(line):                                                      # contiguous inside run through z
        lo, hi = z, z
        while lo > 0 and line[lo - 1]:
            lo -= 1
        while hi < len(line) - 1 and line[hi + 1]:
            hi += 1
        return lo, hi

    c0, c1 = run(ok[z, :])
    r0, r1 = run(ok[:, z])
    while not ok[r0:r1 + 1, c0:c1 + 1].all():                           # shrink to a rectangle all inside
        sub = ~ok[r0:r1 + 1, c0:c1 + 1]
        sides = {"r0": sub[0].sum() if r0 < z else -1, "r1": sub[-1].sum() if r1 > z else -1,
                 "c0": sub[:, 0].sum() if c0 < z else -1, "c1": sub[:, -1].sum() if c1 > z else -1}
        worst = max(sides, key=lambda k: sides[k])
        r0, r1, c0, c1 = r0 + (worst == "r0"), r1 - (worst == "r1"), c0 + (worst == "c0"), c1 - (worst == "c1")
    xs_cm = tf[0] + step * ks[c0:c1 + 1]
    ys_cm = tf[1] + step * ks[r0:r1 + 1]
    ix, iy = z - c0, z - r0
    row = floor.to_pixel(np.column_stack([xs_cm, np.full(len(xs_cm), tf[1])]))
    col = floor.to_pixel(np.column_stack([np.full(len(ys_cm), tf[0]), ys_cm]))
    xs, ys = row[:, 0], col[:, 1]
    diffs = np.concatenate([np.hypot(*np.diff(row, axis=0).T), np.hypot(*np.diff(col, axis=0).T)])
    step_px_ = float(np.mean(diffs)) if len(diffs) else float(RIG.cell_cm * RIG.px_per_cm)
    base = GridPlot(step_px_, xs, ys, (ix, iy), (ix, iy), (0, 0), (gx, gy), (gx, gy), 0.0, step_px_ / RIG.cell_cm,
                    floor, xs_cm, ys_cm, (float(tf[0]), float(tf[1])), (float(tf[0]), float(tf[1])))
    return locate(base, robot_center)


def locate(plot: GridPlot, robot_center, cell=None) -> GridPlot:
    """``plot`` (a grid fixed earlier) with the robot at ``robot_center`` px, on the nearest plot or,
    given, on ``cell`` (column, row): the robot fields and equation (4)'s distance recomputed."""
    ax, ay = (float(v) for v in robot_center)
    if plot.calibrated:
        rf = plot.floor.to_floor([(ax, ay)])[0]                         # type: ignore[union-attr]
        if cell is None:
            cell = (int(np.argmin(np.abs(plot.xs_cm - rf[0]))), int(np.argmin(np.abs(plot.ys_cm - rf[1]))))
        c, r = int(cell[0]), int(cell[1])
        nf = (float(plot.xs_cm[c]), float(plot.ys_cm[r]))              # type: ignore[index]
        nx, ny = (float(v) for v in plot.floor.to_pixel([nf])[0])      # type: ignore[union-attr]
        tc = plot.target_cell
        return replace(plot, robot_cell=(c, r), robot_offset=(c - tc[0], r - tc[1]), robot_center=(ax, ay),
                       nearest_center=(nx, ny), distance_px=float(np.hypot(ax - nx, ay - ny)),
                       robot_floor=(float(rf[0]), float(rf[1])), nearest_floor=nf)
    if cell is None:
        cell = (int(np.argmin(np.abs(plot.xs - ax))), int(np.argmin(np.abs(plot.ys - ay))))
    c, r = int(cell[0]), int(cell[1])
    nx, ny = float(plot.xs[c]), float(plot.ys[r])
    tc = plot.target_cell
    return _scale_fields(replace(plot, robot_cell=(c, r), robot_offset=(c - tc[0], r - tc[1]), robot_center=(ax, ay),
                                 nearest_center=(nx, ny), distance_px=float(np.hypot(ax - nx, ay - ny))))


@dataclass
class Correction:
    """What the robot must do to sit on its plot centre facing a grid direction."""
    turn: DirectionCorrection     # the angular correction (first)
    dx_cm: float                  # the linear correction in image axes (x right, y down), cm
    dy_cm: float
    forward_cm: float             # the same move in the robot's frame after the turn
    right_cm: float
    moves: list                   # [("forward" | "backward" | "right" | "left", cm)], zero moves left out


def correction(plot: GridPlot, heading: float, step_deg: float = 3.0, min_move_cm: float = 0.5) -> Correction:
    """The angular then linear corrections to the nearest plot centre (moves under ``min_move_cm`` are
    dropped). ``heading`` is the floor heading (scale mode: the image heading)."""
    turn = direction_correction(heading, step_deg)
    dx, dy = plot.floor_delta_cm()          # floor cm (scale mode: the px over the one scale, as before)
    t = np.deg2rad(turn.direction_heading)
    fwd = dx * np.cos(t) + dy * np.sin(t)
    right = -dx * np.sin(t) + dy * np.cos(t)
    moves = []
    if abs(fwd) >= min_move_cm:
        moves.append(("forward" if fwd > 0 else "backward", float(abs(fwd))))
    if abs(right) >= min_move_cm:
        moves.append(("right" if right > 0 else "left", float(abs(right))))
    return Correction(turn, float(dx), float(dy), float(fwd), float(right), moves)


def draw_grid(frame: np.ndarray, plot: GridPlot, target_center=None, colour=(0, 200, 255)) -> np.ndarray:
    """A copy of ``frame`` with the plot borders, the centres, the target and the robot's nearest
    plot drawn on (Figures 20 and 23)."""
    img = frame.copy()
    if plot.calibrated:                    # the cell borders are straight on the floor, bent in the image
        half_cm = RIG.cell_cm / 2
        xe = np.append(plot.xs_cm - half_cm, plot.xs_cm[-1] + half_cm)          # type: ignore[operator,index]
        ye = np.append(plot.ys_cm - half_cm, plot.ys_cm[-1] + half_cm)          # type: ignore[operator,index]
        t = np.linspace(0, 1, 48)
        for x in xe:
            line = plot.floor.to_pixel(np.column_stack([np.full(48, x), ye[0] + t * (ye[-1] - ye[0])]))  # type: ignore
            cv2.polylines(img, [np.round(line).astype(np.int32)], False, colour, 1, cv2.LINE_AA)
        for y in ye:
            line = plot.floor.to_pixel(np.column_stack([xe[0] + t * (xe[-1] - xe[0]), np.full(48, y)]))  # type: ignore
            cv2.polylines(img, [np.round(line).astype(np.int32)], False, colour, 1, cv2.LINE_AA)
    else:
        _draw_scale_lines(img, plot, colour)
    _draw_marks(img, plot, target_center, colour)
    return img


def _draw_scale_lines(img: np.ndarray, plot: GridPlot, colour) -> None:
    h, w = img.shape[:2]
    half = plot.step_px / 2
    for x in np.append(plot.xs - half, plot.xs[-1] + half):
        cv2.line(img, (int(round(x)), 0), (int(round(x)), h - 1), colour, 1, cv2.LINE_AA)
    for y in np.append(plot.ys - half, plot.ys[-1] + half):
        cv2.line(img, (0, int(round(y))), (w - 1, int(round(y))), colour, 1, cv2.LINE_AA)


def _draw_marks(img: np.ndarray, plot: GridPlot, target_center, colour) -> None:
    for x, y in plot.centres:
        cv2.circle(img, (int(round(x)), int(round(y))), 3, colour, -1, cv2.LINE_AA)
    nc = tuple(int(round(v)) for v in plot.nearest_center)
    rc = tuple(int(round(v)) for v in plot.robot_center)
    cv2.circle(img, nc, 6, (255, 0, 255), 2, cv2.LINE_AA)
    cv2.arrowedLine(img, rc, nc, (255, 0, 255), 2, cv2.LINE_AA, tipLength=0.2)
    if target_center is not None:
        tc = tuple(int(round(v)) for v in target_center)
        cv2.drawMarker(img, tc, (0, 0, 255), cv2.MARKER_CROSS, 14, 2)
