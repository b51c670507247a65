"""The replay memory of a population: one ring buffer of transitions per member, stacked on the device.

Member ``m`` holds up to ``capacities[m]`` transitions ``(s, a, r, s2, done)`` (states as ``(x, y, dir)``,
``done`` as 0.0 / 1.0) in rows ``[0, capacity)`` of its slice; a new transition overwrites the oldest
once the ring is full. On the CPU the writes and the minibatch gathers go through numpy views of the
same tensors (one fancy-indexed assignment per array instead of building tensors every step); on
another device through torch indexing. Both store and return the same values.
"""
from __future__ import annotations

from typing import Any

import numpy as np
import torch


class ReplayMemory:
    """Ring buffers of transitions, one per member (see the module docstring)."""

    def __init__(self, capacities: list[int], device: str | torch.device = "cpu"):
        self.device = torch.device(device)
        self.capacity = np.asarray(capacities, np.int64)
        n, cap = len(capacities), int(self.capacity.max())
        dev, f32 = self.device, torch.float32
        self.s = torch.zeros((n, cap, 3), dtype=torch.long, device=dev)
        self.a = torch.zeros((n, cap), dtype=torch.long, device=dev)
        self.r = torch.zeros((n, cap), dtype=f32, device=dev)
        self.s2 = torch.zeros((n, cap, 3), dtype=torch.long, device=dev)
        self.done = torch.zeros((n, cap), dtype=f32, device=dev)
        self.pos = np.zeros(n, np.int64)
        self.full = np.zeros(n, bool)
        self._arrays = (self.s, self.a, self.r, self.s2, self.done)
        self._np = tuple(t.numpy() for t in self._arrays) if self.device.type == "cpu" else None

    def length(self, m: int) -> int:
        """Transitions member ``m`` holds."""
        return int(self.capacity[m]) if self.full[m] else int(self.pos[m])

    def push(self, rows: list[int], s: np.ndarray, a: np.ndarray, r: np.ndarray, s2: np.ndarray,
             done: np.ndarray) -> None:
        """Add one transition to each member in ``rows``: row ``m`` of each array (arrays over all members)."""
        ri = np.asarray(rows, np.int64)
        pos = self.pos[ri]
        values = (s[ri], a[ri], r[ri].astype(np.float32), s2[ri], done[ri].astype(np.float32))
        if self._np is not None:
            for arr, v in zip(self._np, values):
                arr[ri, pos] = v
        else:
            ti, tp = torch.from_numpy(ri).to(self.device), torch.from_numpy(pos).to(self.device)
            for t, v in zip(self._arrays, values):
                t[ti, tp] = torch.from_numpy(np.ascontiguousarray(v)).to(self.device, t.dtype)
        self.pos[ri] = (pos + 1) % self.capacity[ri]
        self.full[ri] |= self.pos[ri] == 0

    def sample(self, idx: np.ndarray) -> tuple[torch.Tensor, ...]:
        """``(s, a, r, s2, done)`` at positions ``idx`` (N, B) of each member's ring, on the device."""
        rows = np.arange(idx.shape[0])[:, None]
        if self._np is not None:
            return tuple(torch.from_numpy(arr[rows, idx]) for arr in self._np)
        ix = torch.from_numpy(idx).to(self.device)
        tr = torch.from_numpy(rows).to(self.device)
        return tuple(t[tr, ix] for t in self._arrays)

    def state(self, m: int) -> dict[str, Any]:
        """Member ``m``'s ring (its capacity's rows, on the CPU), position and fullness, for a checkpoint."""
        cap = int(self.capacity[m])
        return {"s": self.s[m, :cap].clone().cpu(), "a": self.a[m, :cap].clone().cpu(),
                "r": self.r[m, :cap].clone().cpu(), "s2": self.s2[m, :cap].clone().cpu(),
                "done": self.done[m, :cap].clone().cpu(), "pos": int(self.pos[m]), "full": bool(self.full[m])}

    def load(self, m: int, mem: dict[str, Any], where: str = "checkpoint") -> None:
        """Restore member ``m``'s ring from :meth:`state`'s dict."""
        cap = int(self.capacity[m])
        if mem["s"].shape[0] != cap:
            raise ValueError(f"{where}: replay memory of capacity {mem['s'].shape[0]} does not fit capacity {cap}")
        for t, key in zip(self._arrays, ("s", "a", "r", "s2", "done")):
            t[m, :cap] = mem[key]
        self.pos[m], self.full[m] = int(mem["pos"]), bool(mem["full"])
