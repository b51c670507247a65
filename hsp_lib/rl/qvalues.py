"""A finished run's Q-values of every start state (``qvalues.csv.gz``): all a greedy evaluation needs,
small enough to commit for a study of hundreds of runs."""
from __future__ import annotations

import gzip
from pathlib import Path

import numpy as np
import torch

from . import gridworld as gw
from .agent import QNetwork


def q_table(net: QNetwork, size: int) -> np.ndarray:
    """Q(s, a) of every start state (:func:`gridworld.start_states` order), float32, shape (N, 3)."""
    with torch.no_grad():
        return net.q_states(torch.from_numpy(gw.start_states(size))).numpy().astype(np.float32)


def write_qvalues(path: str | Path, q: np.ndarray, size: int) -> None:
    """``x, y, dir, q0, q1, q2`` per start state, gzip (mtime 0: same bytes for the same values). Nine
    significant digits: float32 values read back exactly, so the greedy actions are the network's."""
    starts = gw.start_states(size)
    lines = ["x,y,dir," + ",".join(f"q{a}" for a in range(q.shape[1]))]
    lines += [",".join(map(str, s)) + "," + ",".join(f"{v:.9g}" for v in row) for s, row in zip(starts.tolist(), q)]
    with gzip.GzipFile(path, "wb", mtime=0) as fh:
        fh.write(("\n".join(lines) + "\n").encode())


def read_qvalues(path: str | Path, size: int) -> np.ndarray:
    """The Q-table written by :func:`write_qvalues`, checked against the grid's start states."""
    import pandas as pd

    path = Path(path)
    try:
        df = pd.read_csv(path)
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: missing (a finished run writes qvalues.csv.gz)") from None
    except Exception as exc:  # truncated gzip, not CSV
        raise ValueError(f"{path}: not a readable Q-table ({type(exc).__name__}: {exc})") from None
    starts = gw.start_states(size)
    cols = [f"q{a}" for a in range(gw.N_ACTIONS)]
    if list(df.columns) != ["x", "y", "dir", *cols]:
        raise ValueError(f"{path}: columns {list(df.columns)}, expected x, y, dir, {', '.join(cols)}")
    if df[["x", "y", "dir"]].to_numpy().shape != starts.shape or (df[["x", "y", "dir"]].to_numpy() != starts).any():
        raise ValueError(f"{path}: rows are not the {len(starts)} start states of the {size}x{size} grid in order")
    q = df[cols].to_numpy(np.float32)
    if not np.isfinite(q).all():
        raise ValueError(f"{path}: Q-values hold NaN or inf")
    return q
