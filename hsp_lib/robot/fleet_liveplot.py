"""The fleet run's figures: each robot's track on the floor grid, and the run's GIF."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from .fleet_live import FleetLiveRun

COLOURS = ("#0072B2", "#E69F00", "#009E73", "#CC79A7", "#56B4E9", "#D55E00")   # the Okabe-Ito palette (hsp_lib.kit.style)


def plot_tracks(run: FleetLiveRun, ax=None):
    """Each robot's accepted poses (and, on the simulator, its true ones) over the floor grid, its
    start and its target cell; returns the axes."""
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(7, 5.5))
    c = run.cfg
    ox, oy = c.origin_cm
    for i in range(c.shape[0] + 1):
        ax.plot([ox + i * c.cell_cm] * 2, [oy, oy + c.shape[1] * c.cell_cm], color="0.85", lw=0.8)
    for j in range(c.shape[1] + 1):
        ax.plot([ox, ox + c.shape[0] * c.cell_cm], [oy + j * c.cell_cm] * 2, color="0.85", lw=0.8)
    for k, r in enumerate(run.ids):
        col = COLOURS[k % len(COLOURS)]
        tr = run.tracks[r]
        tx, ty = run.centre_of(run.targets[r])
        ax.add_patch(plt.Rectangle((tx - c.cell_cm / 2, ty - c.cell_cm / 2), c.cell_cm, c.cell_cm, color=col, alpha=0.15))
        ax.annotate(f"target {r}", (tx, ty), ha="center", va="center", fontsize=8, color=col)
        if not tr:
            continue
        ax.plot([p["x_cm"] for p in tr], [p["y_cm"] for p in tr], "-o", ms=2.5, color=col, label=f"robot {r} (camera)")
        if "true_x_cm" in tr[0]:
            ax.plot([p["true_x_cm"] for p in tr], [p["true_y_cm"] for p in tr], ":", color=col, lw=1,
                    label=f"robot {r} (simulator's truth)")
        ax.plot(tr[0]["x_cm"], tr[0]["y_cm"], "s", color=col, ms=7)
    ax.set_xlim(ox - 5, ox + c.shape[0] * c.cell_cm + 5)
    ax.set_ylim(oy + c.shape[1] * c.cell_cm + 5, oy - 5)          # y down, as the camera sees the floor
    ax.set_aspect("equal")
    ax.set_xlabel("floor x (cm)")
    ax.set_ylabel("floor y (cm)")
    ax.legend(fontsize=7, loc="upper right")
    return ax


def write_gif(run: FleetLiveRun, path, width: int = 400, frame_ms: int = 300) -> Path | None:
    """The frames the run measured on (one per measuring round), ``width`` px wide, as a GIF;
    None when the run saw no frame."""
    from PIL import Image

    if not run.frames:
        return None
    h = int(round(run.frames[0].shape[0] * width / run.frames[0].shape[1]))
    imgs = [Image.fromarray(cv2.cvtColor(cv2.resize(f, (width, h), interpolation=cv2.INTER_AREA), cv2.COLOR_BGR2RGB))
            for f in run.frames]
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    imgs[0].save(out, save_all=True, append_images=imgs[1:], duration=frame_ms, loop=0)
    return out


def track_errors(run: FleetLiveRun) -> dict[int, float]:
    """Robot -> mean distance (cm) between its camera-measured and its true positions (simulator only)."""
    out = {}
    for r, tr in run.tracks.items():
        d = [np.hypot(p["x_cm"] - p["true_x_cm"], p["y_cm"] - p["true_y_cm"]) for p in tr if "true_x_cm" in p]
        if d:
            out[r] = float(np.mean(d))
    return out
