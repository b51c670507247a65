"""The files of a trained run that its readers need: the Q-table (``qvalues.csv.gz``), the model
(``model.pt`` + ``config.json``) and torch files read with errors that name them. The trainer
(:mod:`hsp_lib.rl.training`) writes them and re-exports these functions.
"""
from __future__ import annotations

import gzip
import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from . import gridworld as gw
from .agent import DQNConfig, QNetwork
from .checks import check_state_dict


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


def load_torch_file(path: str | Path) -> Any:
    """``torch.load(weights_only=True)`` with a clear error naming the file."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such checkpoint")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # truncated zip, foreign pickle, random bytes...
        raise ValueError(f"{path}: not a readable torch checkpoint (truncated or foreign file?): "
                         f"{type(exc).__name__}") from None


def load_model(run_dir: str | Path, size: int | None = None) -> tuple[QNetwork, DQNConfig]:
    """The trained Q-network of a run folder (``model.pt`` + ``config.json``), checked before use."""
    run_dir = Path(run_dir)
    cfg_path = run_dir / "config.json"
    try:
        cfg = DQNConfig.from_dict(json.loads(cfg_path.read_text()), source=str(cfg_path))
    except FileNotFoundError:
        raise FileNotFoundError(f"{cfg_path}: missing (a run folder holds config.json and model.pt)") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{cfg_path}: not valid JSON ({exc.msg})") from None
    if size is not None and cfg.size != size:
        raise ValueError(f"{run_dir}: model was trained on the {cfg.size}x{cfg.size} grid, not {size}x{size}")
    state = load_torch_file(run_dir / "model.pt")
    net = QNetwork(cfg.size, cfg.hidden)
    expected = net.state_dict()
    if not isinstance(state, dict) or set(state) != set(expected):
        raise ValueError(f"{run_dir / 'model.pt'}: not a Q-network state_dict (keys {sorted(state)[:4]}...)"
                         if isinstance(state, dict) else f"{run_dir / 'model.pt'}: not a state_dict")
    check_state_dict(state, expected, str(run_dir / "model.pt"))     # tensors, floating point, finite
    for k, v in state.items():
        if tuple(v.shape) != tuple(expected[k].shape):
            n_in = state["net.0.weight"].shape[1] if "net.0.weight" in state else "?"
            raise ValueError(f"{run_dir / 'model.pt'}: tensor {k} has shape {tuple(v.shape)}, expected "
                             f"{tuple(expected[k].shape)}: the weights (input {n_in}) do not fit the "
                             f"{cfg.size}x{cfg.size} network of config.json")
    net.load_state_dict(state)
    net.eval()
    return net, cfg
