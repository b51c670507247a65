"""Figures of the live run (Figures 20, 23, 26-28 and the trajectory), drawn from a finished LiveRun."""
from __future__ import annotations

import cv2
import numpy as np
from matplotlib.patches import Rectangle

from ..rl import gridworld as gw
from ..rl import zones
from ..vision.gridplot import draw_grid, locate
from ..vision.rig import RIG
from .planner import path_states

ZONE_BGR = {1: (230, 160, 60), 2: (60, 200, 230), 3: (90, 90, 230), 4: (120, 210, 120)}


def _cell_rect(grid, cell):
    cx, cy = float(grid.xs[cell[0]]), float(grid.ys[cell[1]])
    h = grid.step_px / 2
    return (int(round(cx - h)), int(round(cy - h))), (int(round(cx + h)), int(round(cy + h)))


def plotted_environment(run) -> np.ndarray:
    """Figure 20: the first frame with the plot grid, the target and the robot's nearest plot."""
    return draw_grid(run.first_frame, run.grid, run.target_center)


def positioned(run) -> np.ndarray:
    """Figure 23: the frame after the start corrections, the robot on its plot centre."""
    g = locate(run.grid, run.corrected_center, run.start_cell)
    return draw_grid(run.corrected_frame, g, run.target_center, colour=(60, 220, 60))


def zones_overlay(run) -> np.ndarray:
    """Figure 26: every plot coloured by its zone (the quadrant relative to the target), the robot's
    plot outlined."""
    img = run.corrected_frame.copy()
    over = img.copy()
    tc = run.grid.target_cell
    for c in range(run.grid.shape[0]):
        for r in range(run.grid.shape[1]):
            if (c, r) == tuple(tc):
                continue
            z = zones.zone_of(c - tc[0], r - tc[1])
            p0, p1 = _cell_rect(run.grid, (c, r))
            cv2.rectangle(over, p0, p1, ZONE_BGR[z], -1)
            cv2.putText(over, str(z), (p0[0] + 6, p0[1] + 22), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (0, 0, 0), 2)
    img = cv2.addWeighted(over, 0.35, img, 0.65, 0)
    if run.mapping is not None:
        cell = run.mapping.get("real_cell")
        if cell is not None:
            p0, p1 = _cell_rect(run.grid, cell)
            cv2.rectangle(img, p0, p1, (255, 0, 255), 3)
    return img


def virtual_states(run) -> list[tuple[int, int, int]]:
    """The virtual states the plan visits, from the mapped start (the goal itself not included)."""
    if run.mapping is None:
        return []
    room = run.room
    return [room.state(s) for s in path_states(room, room.index(run.mapping["state"]), run.plan)]


def draw_virtual(ax, run, states=None):
    """Figure 27-28, virtual side: the 16x16 room, its goal, the mapped start and the plan's path."""
    size = run.cfg.size
    states = virtual_states(run) if states is None else states
    ax.set_xlim(0, size)
    ax.set_ylim(size, 0)
    ax.set_aspect("equal")
    ax.add_patch(Rectangle((1, 1), size - 2, size - 2, fill=False, lw=1.5))
    gx, gy = gw.goal_cell(size)
    ax.add_patch(Rectangle((gx, gy), 1, 1, color="C2", alpha=0.7))
    if states:
        xs = [s[0] + 0.5 for s in states] + [gx + 0.5]
        ys = [s[1] + 0.5 for s in states] + [gy + 0.5]
        ax.plot(xs, ys, "C3-o", ms=3, lw=1.5)
        x, y, d = states[0]
        vx, vy = gw.DIR_TO_VEC[d]
        ax.arrow(x + 0.5, y + 0.5, 0.6 * vx, 0.6 * vy, head_width=0.35, color="C0")
    ax.set_xticks(range(0, size + 1, 2))
    ax.set_yticks(range(0, size + 1, 2))
    ax.grid(True, lw=0.3)


def planned_path(run) -> np.ndarray:
    """Figure 28, real side: the plan's virtual path mapped back onto the real plots."""
    img = draw_grid(run.corrected_frame, run.grid, run.target_center)
    if run.mapping is None:
        return img
    pts = []
    for st in virtual_states(run):
        x, y, _ = zones.to_real(run.cfg.size, st, run.mapping["k"], run.grid.target_cell)
        pts.append((int(round(run.grid.xs[x])), int(round(run.grid.ys[y]))))
    tc = run.grid.target_cell
    pts.append((int(round(run.grid.xs[tc[0]])), int(round(run.grid.ys[tc[1]]))))
    for a, b in zip(pts[:-1], pts[1:]):
        cv2.arrowedLine(img, a, b, (0, 0, 255), 3, cv2.LINE_AA, tipLength=0.15)
    return img


def trajectory(run, last_frame=None) -> np.ndarray:
    """The measured (camera) trajectory, and on the simulator the true one, over the last frame."""
    img = (last_frame if last_frame is not None else run.last.frame).copy()
    meas = [(int(round(p["x_px"])), int(round(p["y_px"]))) for p in run.trajectory]
    for a, b in zip(meas[:-1], meas[1:]):
        cv2.line(img, a, b, (0, 0, 255), 2, cv2.LINE_AA)
    if run.trajectory and "true_x_cm" in run.trajectory[0]:
        true = [RIG.cm_to_px(p["true_x_cm"], p["true_y_cm"]) for p in run.trajectory]
        for (x0, y0), (x1, y1) in zip(true[:-1], true[1:]):
            cv2.line(img, (int(round(x0)), int(round(y0))), (int(round(x1)), int(round(y1))), (255, 200, 0), 1, cv2.LINE_AA)
    return img
