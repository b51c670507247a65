"""Figures of the live run (Figures 20, 23, 26-28 and the trajectory), drawn from a finished LiveRun.

A grid plotted through a floor calibration (``run.grid.calibrated``) is drawn as it lies on the
floor: its cells are 30 cm squares on the floor, bent in the image by the lens and the tilt
(:func:`cell_polygon`, :func:`cell_borders`), and :func:`trajectory_figure` draws the run in floor cm
on the floor as a camera straight above would see it (:func:`floor_view`). In scale mode (the
paper's one px/cm scale) the cells are the image squares of equation (2) and the figure's cm are the
image px over that scale."""
from __future__ import annotations

from typing import Protocol

import cv2
import numpy as np
from matplotlib.patches import Rectangle

from ..rl import gridworld as gw
from ..rl import zones
from ..vision.gridplot import GridPlot, draw_grid, locate
from ..vision.rig import RIG
from .planner import GRID, grid_after, path_states

ZONE_BGR = {1: (230, 160, 60), 2: (60, 200, 230), 3: (90, 90, 230), 4: (120, 210, 120)}


def cell_polygon(grid: GridPlot, cell, n: int = 8) -> np.ndarray:
    """The outline of ``cell`` (column, row) in image px, (4 n, 2) int32: the 30 cm floor square
    drawn back into the image through the calibration (calibrated grid), or the equation (2) square
    around the centre (scale mode)."""
    if grid.calibrated:
        assert grid.floor is not None and grid.xs_cm is not None and grid.ys_cm is not None
        h = RIG.cell_cm / 2
        cx, cy = float(grid.xs_cm[cell[0]]), float(grid.ys_cm[cell[1]])
        t = np.linspace(-h, h, n, endpoint=False)
        sq = np.concatenate([np.column_stack([cx + t, np.full(n, cy - h)]), np.column_stack([np.full(n, cx + h), cy + t]),
                             np.column_stack([cx - t, np.full(n, cy + h)]), np.column_stack([np.full(n, cx - h), cy - t])])
        return np.round(grid.floor.to_pixel(sq)).astype(np.int32)
    cx, cy = grid.centre_px(cell)
    h = grid.step_px / 2
    return np.round(np.array([(cx - h, cy - h), (cx + h, cy - h), (cx + h, cy + h), (cx - h, cy + h)])).astype(np.int32)


def cell_borders(grid: GridPlot, image_wh=RIG.image_wh, n: int = 48) -> list[np.ndarray]:
    """The plot borders as image polylines (int32 px): straight floor lines bent by the lens
    (calibrated grid, over the grid's extent) or image lines across the frame (scale mode)."""
    w, h = image_wh
    if grid.calibrated:
        assert grid.floor is not None and grid.xs_cm is not None and grid.ys_cm is not None
        half = RIG.cell_cm / 2
        xe = np.append(grid.xs_cm - half, grid.xs_cm[-1] + half)
        ye = np.append(grid.ys_cm - half, grid.ys_cm[-1] + half)
        t = np.linspace(0, 1, n)
        lines = [np.column_stack([np.full(n, x), ye[0] + t * (ye[-1] - ye[0])]) for x in xe]
        lines += [np.column_stack([xe[0] + t * (xe[-1] - xe[0]), np.full(n, y)]) for y in ye]
        return [np.round(grid.floor.to_pixel(ln)).astype(np.int32) for ln in lines]
    half = grid.step_px / 2
    out = [np.round([(x, 0), (x, h - 1)]).astype(np.int32) for x in np.append(grid.xs - half, grid.xs[-1] + half)]
    out += [np.round([(0, y), (w - 1, y)]).astype(np.int32) for y in np.append(grid.ys - half, grid.ys[-1] + half)]
    return out


def draw_blocked(img: np.ndarray, grid: GridPlot, blocked, colour=(0, 0, 230)) -> np.ndarray:
    """Mark the ``blocked`` plots (column, row) in place: outline and both diagonals."""
    for c in blocked:
        poly = cell_polygon(grid, c, n=2)
        cv2.polylines(img, [poly], True, colour, 2, cv2.LINE_AA)
        q = len(poly) // 4
        cv2.line(img, tuple(int(v) for v in poly[0]), tuple(int(v) for v in poly[2 * q]), colour, 2, cv2.LINE_AA)
        cv2.line(img, tuple(int(v) for v in poly[q]), tuple(int(v) for v in poly[3 * q]), colour, 2, cv2.LINE_AA)
    return img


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
            poly = cell_polygon(run.grid, (c, r))
            cv2.fillPoly(over, [poly], ZONE_BGR[z])
            x0, y0 = poly.min(axis=0)
            cv2.putText(over, str(z), (int(x0) + 6, int(y0) + 22), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (0, 0, 0), 2)
    img = cv2.addWeighted(over, 0.35, img, 0.65, 0)
    if run.mapping is not None:
        cell = run.mapping.get("real_cell")
        if cell is not None:
            cv2.polylines(img, [cell_polygon(run.grid, cell)], True, (255, 0, 255), 3)
    return img


def virtual_states(run) -> list[tuple[int, int, int]]:
    """The virtual states the plan visits, from the mapped start (the goal itself not included)."""
    if run.mapping is None or run.mapping["k"] == GRID:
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
    """Figure 28, real side: the plan's virtual path mapped back onto the real plots (and the plots
    the camera found boxes on, crossed out)."""
    img = draw_blocked(draw_grid(run.corrected_frame, run.grid, run.target_center), run.grid, getattr(run, "blocked", ()))
    if run.mapping is None:
        return img
    pts = _plan_points(run)
    for a, b in zip(pts[:-1], pts[1:]):
        cv2.arrowedLine(img, a, b, (0, 0, 255), 3, cv2.LINE_AA, tipLength=0.15)
    return img


def _true_px(run) -> np.ndarray:
    """The simulator's true centres drawn into the image: through the floor calibration when the
    grid has one (the simulated camera may be tilted and distorted), else at the rig's scale."""
    cm = np.array([(p["true_x_cm"], p["true_y_cm"]) for p in run.trajectory], float).reshape(-1, 2)
    g = run.grid
    if g is not None and g.calibrated:
        return g.floor.to_pixel(cm)
    return np.array([RIG.cm_to_px(x, y) for x, y in cm], float).reshape(-1, 2)


def trajectory(run, last_frame=None) -> np.ndarray:
    """The measured (camera) trajectory, and on the simulator the true one, over the last frame."""
    img = (last_frame if last_frame is not None else run.last.frame).copy()
    meas = [(int(round(p["x_px"])), int(round(p["y_px"]))) for p in run.trajectory]
    for a, b in zip(meas[:-1], meas[1:]):
        cv2.line(img, a, b, (0, 0, 255), 2, cv2.LINE_AA)
    if run.trajectory and "true_x_cm" in run.trajectory[0]:
        true = _true_px(run)
        for (x0, y0), (x1, y1) in zip(true[:-1], true[1:]):
            cv2.line(img, (int(round(x0)), int(round(y0))), (int(round(x1)), int(round(y1))), (255, 200, 0), 1, cv2.LINE_AA)
    return img


# ----------------------------------------------------------------------------- the trajectory, in cm
def floor_extent(floor, image_wh=RIG.image_wh, n: int = 32) -> tuple[float, float, float, float]:
    """(x0, y0, x1, y1) floor cm: the bounding box of what the calibrated camera sees."""
    w, h = image_wh
    t = np.linspace(0, 1, n)
    edge = np.concatenate([np.column_stack([t * (w - 1), np.zeros(n)]), np.column_stack([t * (w - 1), np.full(n, h - 1)]),
                           np.column_stack([np.zeros(n), t * (h - 1)]), np.column_stack([np.full(n, w - 1), t * (h - 1)])])
    f = floor.to_floor(edge)
    return float(f[:, 0].min()), float(f[:, 1].min()), float(f[:, 0].max()), float(f[:, 1].max())


def floor_view(frame: np.ndarray, floor, extent, px_per_cm: float = 2.0) -> np.ndarray:
    """``frame`` resampled onto the floor rectangle ``extent`` (x0, y0, x1, y1 cm) at ``px_per_cm``,
    as a camera straight above the floor would see it (every output pixel's floor point mapped into
    the frame through the calibration); white where the camera does not see the floor."""
    x0, y0, x1, y1 = extent
    nx, ny = max(2, int(round((x1 - x0) * px_per_cm))), max(2, int(round((y1 - y0) * px_per_cm)))
    gx, gy = np.meshgrid(x0 + (np.arange(nx) + 0.5) / px_per_cm, y0 + (np.arange(ny) + 0.5) / px_per_cm)
    mp = floor.to_pixel(np.column_stack([gx.ravel(), gy.ravel()])).reshape(ny, nx, 2).astype(np.float32)
    return cv2.remap(frame, mp[..., 0], mp[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                     borderValue=(255, 255, 255))


def trajectory_figure(run, last_frame=None, ax=None):
    """The trajectory over the last frame on axes in cm, with the plot grid, the target's plot, the
    camera-measured track and, on the simulator, the true one. Returns the matplotlib figure.

    Calibrated grid: floor cm through the floor calibration, the last frame resampled onto the floor
    (:func:`floor_view`), the cells the 30 cm floor squares the run used. Scale mode: the image at the
    camera's one scale (measured from the robot's known diameter when the grid was plotted)."""
    import matplotlib.pyplot as plt

    img = last_frame if last_frame is not None else run.last.frame
    g = run.grid
    if ax is None:
        _, ax = plt.subplots(figsize=(9, 7))
    if g.calibrated:
        ext = floor_extent(g.floor, img.shape[1::-1])
        ax.imshow(cv2.cvtColor(floor_view(img, g.floor, ext), cv2.COLOR_BGR2RGB), extent=(ext[0], ext[2], ext[3], ext[1]))
        half = RIG.cell_cm / 2
        xs, ys, step = np.asarray(g.xs_cm, float), np.asarray(g.ys_cm, float), RIG.cell_cm
        xlim, ylim = (ext[0], ext[2]), (ext[3], ext[1])
        xb, yb = np.append(xs - half, xs[-1] + half), np.append(ys - half, ys[-1] + half)
        ax.vlines(xb, yb[0], yb[-1], color="orange", lw=0.8, alpha=0.8, label="30 cm plots (on the floor)")
        ax.hlines(yb, xb[0], xb[-1], color="orange", lw=0.8, alpha=0.8)

        def to_cm(px):
            return g.floor.to_floor(px)
        tilt = g.floor.camera_pose()["tilt_deg"]
        title = f"floor cm through the calibration (camera {tilt:.1f} deg off vertical); plots of {step:.0f} cm"
        xl, yl = "x on the floor (cm)", "y on the floor (cm)"
    else:
        ppc = g.px_per_cm
        h, w = img.shape[:2]
        ax.imshow(cv2.cvtColor(img, cv2.COLOR_BGR2RGB), extent=(0, w / ppc, h / ppc, 0))
        half = g.step_px / 2 / ppc
        xs, ys, step = g.xs / ppc, g.ys / ppc, g.step_px / ppc
        xlim, ylim = (0, w / ppc), (h / ppc, 0)
        for k, x in enumerate(np.append(xs - half, xs[-1] + half)):
            ax.axvline(x, color="orange", lw=0.8, alpha=0.8, label="plots (equation 2, image scale)" if k == 0 else None)
        for y in np.append(ys - half, ys[-1] + half):
            ax.axhline(y, color="orange", lw=0.8, alpha=0.8)

        def to_cm(px):
            return np.asarray(px, float).reshape(-1, 2) / ppc
        title = f"plots of {step:.0f} cm; {ppc:.2f} px/cm (one image scale)"
        xl, yl = "x (cm, image px / scale)", "y (cm, image px / scale)"
    tc = g.target_cell
    ax.add_patch(Rectangle((xs[tc[0]] - half, ys[tc[1]] - half), 2 * half, 2 * half, fill=False, ec="lime", lw=2,
                           label="target's plot"))
    if run.trajectory:
        m = to_cm(np.array([(p["x_px"], p["y_px"]) for p in run.trajectory], float))
        ax.plot(m[:, 0], m[:, 1], "-o", color="red", ms=3, lw=1.8, label="measured by the camera")
        ax.plot(m[0, 0], m[0, 1], "s", color="red", ms=8, mfc="none", mew=2, label="start")
        if "true_x_cm" in run.trajectory[0]:
            true = to_cm(_true_px(run)) if not g.calibrated else \
                np.array([(p["true_x_cm"], p["true_y_cm"]) for p in run.trajectory], float)
            ax.plot(true[:, 0], true[:, 1], "-", color="cyan", lw=1.2, label="true (simulator)")
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_xlabel(xl)
    ax.set_ylabel(yl)
    ax.legend(loc="upper right", fontsize=8, framealpha=0.85)
    ax.set_title(title)
    return ax.figure


# ----------------------------------------------------------------------------- the run as an animation
class TapedRun(Protocol):
    """What a :class:`FrameTape` reads of the run it records (a ``hsp_lib.robot.live.LiveRun``, which
    imports this module, so it is described here rather than imported)."""

    grid: GridPlot | None

    @property
    def events(self) -> list[dict]: ...

    @property
    def trajectory(self) -> list[dict]: ...


class FrameTape:
    """Records every camera frame a live run reads (JPEG in memory), with how far the run had got,
    so that :func:`write_animation` can replay it. Attach it with ``run_live(..., on_start=tape.attach)``
    (the CLI and notebook 07 do); it wraps the run's camera and changes nothing else."""

    def __init__(self, max_frames: int = 600, jpeg_quality: int = 85):
        self.max_frames, self.quality = max_frames, jpeg_quality
        self.frames: list[tuple[bytes, int, int]] = []   # (jpeg, poses measured before it, plans made before it)
        self.run: TapedRun | None = None  # set by attach()

    def attach(self, run, proc=None) -> None:
        self.run = run
        session = run.session
        camera, tape = session.camera, self

        class _Tapped:
            def read(self):
                frame = camera.read()
                tape._keep(frame)
                return frame

            def __getattr__(self, name):
                return getattr(camera, name)

        session.camera = _Tapped()

    def _attached_run(self) -> TapedRun:
        """The run this tape records; ValueError if :meth:`attach` was never called."""
        if self.run is None:
            raise ValueError("FrameTape: not attached to a run (pass on_start=tape.attach to run_live)")
        return self.run

    def _keep(self, frame) -> None:
        if frame is None or len(self.frames) >= self.max_frames:
            return
        ok, buf = cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, self.quality])
        if ok:
            run = self._attached_run()
            plans = sum(1 for e in run.events if e["ev"] == "plan")
            self.frames.append((buf.tobytes(), len(run.trajectory), plans))


def _plan_points(run) -> list[tuple[int, int]]:
    """The first plan's path on the real plots, px (as Figure 28 draws it)."""
    if run.mapping is None or run.grid is None:
        return []
    pts = []
    if run.mapping["k"] == GRID:                  # planned on the real grid: step it there
        cells, st = [], (*run.mapping["real_cell"], run.mapping["real_direction"])
        for a in run.plan[:-1]:
            cells.append(st[:2])
            st = grid_after(st[:2], st[2], a)
        real = cells + [st[:2]]
    else:
        real = [zones.to_real(run.cfg.size, st, run.mapping["k"], run.grid.target_cell)[:2] for st in virtual_states(run)]
    for x, y in real:
        cx, cy = run.grid.centre_px((x, y))
        pts.append((int(round(cx)), int(round(cy))))
    cx, cy = run.grid.centre_px(run.grid.target_cell)
    pts.append((int(round(cx)), int(round(cy))))
    return pts


def animation_frames(tape: FrameTape, scale: float = 0.5) -> list[np.ndarray]:
    """Each recorded camera frame (RGB, scaled) with the plot grid, the plan and the track so far."""
    run = tape._attached_run()
    g = run.grid
    plan = _plan_points(run)
    track = [(int(round(p["x_px"])), int(round(p["y_px"]))) for p in run.trajectory]
    borders = cell_borders(g) if g is not None else []
    out = []
    # a frame's own pose (if it gave one) is measured after it was read: count it with that frame
    poses_after = [f[1] for f in tape.frames[1:]] + [len(run.trajectory)]
    for i, ((jpeg, _, n_plans), n_poses) in enumerate(zip(tape.frames, poses_after)):
        img = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
        if img is None:
            raise ValueError(f"FrameTape: recorded frame {i + 1} does not decode as a JPEG image")
        h, w = img.shape[:2]
        if g is not None and n_poses > 0:
            cv2.polylines(img, borders, False, (0, 200, 255), 1, cv2.LINE_AA)
            cv2.polylines(img, [cell_polygon(g, g.target_cell)], True, (60, 220, 60), 2)
            draw_blocked(img, g, getattr(run, "blocked", ()))
        if n_plans > 0:
            for a, b in zip(plan[:-1], plan[1:]):
                cv2.arrowedLine(img, a, b, (255, 0, 255), 2, cv2.LINE_AA, tipLength=0.12)
        seen = track[:n_poses]
        for a, b in zip(seen[:-1], seen[1:]):
            cv2.line(img, a, b, (0, 0, 255), 3, cv2.LINE_AA)
        if seen:
            cv2.circle(img, seen[-1], 6, (0, 0, 255), -1, cv2.LINE_AA)
        small = cv2.resize(img, (int(w * scale), int(h * scale)), interpolation=cv2.INTER_AREA)
        label = f"frame {i + 1}/{len(tape.frames)}  poses {n_poses}  " + ("plan drawn" if n_plans else "plotting")
        cv2.rectangle(small, (0, 0), (small.shape[1], 18), (0, 0, 0), -1)
        cv2.putText(small, label, (5, 13), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (255, 255, 255), 1, cv2.LINE_AA)
        out.append(cv2.cvtColor(small, cv2.COLOR_BGR2RGB))
    return out


def write_animation(tape: FrameTape, path, fps: float = 4.0, scale: float = 0.5, hold_last_s: float = 2.0):
    """The live run as a looping GIF: camera frames with the plotted grid (orange), the target's plot
    (green), the plots blocked by boxes (crossed out in red), the first plan (magenta arrows) and the measured track (red). Returns the path, or None
    when the tape holds no frame."""
    from pathlib import Path

    from PIL import Image

    frames = animation_frames(tape, scale)
    if not frames:
        return None
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    images = [Image.fromarray(f).quantize(colors=128, method=Image.Quantize.MEDIANCUT) for f in frames]
    ms = int(round(1000 / fps))
    durations = [ms] * (len(images) - 1) + [int(1000 * hold_last_s)]
    images[0].save(path, save_all=True, append_images=images[1:], duration=durations, loop=0, optimize=True)
    return path
