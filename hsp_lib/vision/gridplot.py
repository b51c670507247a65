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
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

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
    px_per_cm: float             # d / 16

    @property
    def shape(self) -> tuple[int, int]:
        """(columns, rows) of the plotted grid."""
        return len(self.xs), len(self.ys)

    @property
    def centres(self) -> np.ndarray:
        """All plot centres, (rows * columns, 2) px, row-major."""
        gx, gy = np.meshgrid(self.xs, self.ys)
        return np.column_stack([gx.ravel(), gy.ravel()])


def plot_grid(robot_box, robot_center, target_center, image_wh=RIG.image_wh) -> GridPlot:
    """Equations (2)-(4) from the robot's box and centre and the target's centre (all px)."""
    step = step_px(robot_box)
    xs, ys, ix, iy = plot_centres(target_center, step, image_wh)
    ax, ay = (float(v) for v in robot_center)
    d = np.hypot(ax - xs[None, :], ay - ys[:, None])                    # equation (4), rows x columns
    r, c = np.unravel_index(int(np.argmin(d)), d.shape)
    return GridPlot(step, xs, ys, (ix, iy), (int(c), int(r)), (int(c) - ix, int(r) - iy), (ax, ay),
                    (float(xs[c]), float(ys[r])), float(d[r, c]), step / RIG.cell_cm)


def locate(plot: GridPlot, robot_center, cell=None) -> GridPlot:
    """``plot`` (a grid fixed earlier) with the robot at ``robot_center`` px, on the nearest plot or,
    given, on ``cell`` (column, row): the robot fields and equation (4)'s distance recomputed."""
    ax, ay = (float(v) for v in robot_center)
    if cell is None:
        cell = (int(np.argmin(np.abs(plot.xs - ax))), int(np.argmin(np.abs(plot.ys - ay))))
    c, r = int(cell[0]), int(cell[1])
    nx, ny = float(plot.xs[c]), float(plot.ys[r])
    tc = plot.target_cell
    return replace(plot, robot_cell=(c, r), robot_offset=(c - tc[0], r - tc[1]), robot_center=(ax, ay),
                   nearest_center=(nx, ny), distance_px=float(np.hypot(ax - nx, ay - ny)))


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
    """The angular then linear corrections to the nearest plot centre (moves under ``min_move_cm`` are dropped)."""
    turn = direction_correction(heading, step_deg)
    dx = (plot.nearest_center[0] - plot.robot_center[0]) / plot.px_per_cm
    dy = (plot.nearest_center[1] - plot.robot_center[1]) / plot.px_per_cm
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
    h, w = img.shape[:2]
    half = plot.step_px / 2
    for x in np.append(plot.xs - half, plot.xs[-1] + half):
        cv2.line(img, (int(round(x)), 0), (int(round(x)), h - 1), colour, 1, cv2.LINE_AA)
    for y in np.append(plot.ys - half, plot.ys[-1] + half):
        cv2.line(img, (0, int(round(y))), (w - 1, int(round(y))), colour, 1, cv2.LINE_AA)
    for x, y in plot.centres:
        cv2.circle(img, (int(round(x)), int(round(y))), 3, colour, -1, cv2.LINE_AA)
    nc = tuple(int(round(v)) for v in plot.nearest_center)
    rc = tuple(int(round(v)) for v in plot.robot_center)
    cv2.circle(img, nc, 6, (255, 0, 255), 2, cv2.LINE_AA)
    cv2.arrowedLine(img, rc, nc, (255, 0, 255), 2, cv2.LINE_AA, tipLength=0.2)
    if target_center is not None:
        tc = tuple(int(round(v)) for v in target_center)
        cv2.drawMarker(img, tc, (0, 0, 255), cv2.MARKER_CROSS, 14, 2)
    return img
