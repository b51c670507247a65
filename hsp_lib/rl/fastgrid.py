"""A batched numpy twin of :class:`hsp_lib.rl.gridworld.HSPEmptyEnv`.

Same dynamics, observation, reward and termination as the minigrid env (the tests prove it state
by state and along random action sequences), for ``n`` independent episodes at once and without
minigrid's per-step Python object work. Used for evaluating a policy from every start state and
for the training loop's environment steps.

    g = BatchedGrid(16, n=780)
    obs = g.reset(start_states(16))
    obs, reward, terminated, truncated = g.step(actions)    # actions: int array (n,)

Episodes that have ended stay frozen (their ``done`` flag set); stepping them is a no-op that
returns zero reward, so a caller can step the whole batch until ``g.done.all()``.
"""
from __future__ import annotations

import numpy as np

from .gridworld import (
    AGENT,
    DIR_TO_VEC,
    EMPTY,
    GOAL,
    MAX_STEPS,
    check_size,
    check_start,
    goal_cell,
)


class BatchedGrid:
    def __init__(self, size: int, n: int = 1, max_steps: int = MAX_STEPS):
        self.size = check_size(size)
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"batch size n={n!r} must be a positive integer")
        self.n = int(n)
        self.max_steps = int(max_steps)
        self.side = self.size - 2
        base = np.empty((self.side, self.side, 3), dtype=np.uint8)
        base[:] = EMPTY
        base[self.side - 1, self.side - 1] = GOAL
        self._base = base.reshape(-1)
        self.gx, self.gy = goal_cell(self.size)
        self.x = np.zeros(self.n, np.int64)
        self.y = np.zeros(self.n, np.int64)
        self.d = np.zeros(self.n, np.int64)
        self.steps = np.zeros(self.n, np.int64)
        self.done = np.ones(self.n, bool)
        self._rows = np.arange(self.n)

    # ------------------------------------------------------------------ state <-> observation
    def observe(self) -> np.ndarray:
        """Flat observations, shape (n, (size-2)**2 * 3), uint8."""
        obs = np.broadcast_to(self._base, (self.n, self._base.size)).copy()
        cell = ((self.x - 1) * self.side + (self.y - 1)) * 3
        obs[self._rows, cell] = AGENT[0]
        obs[self._rows, cell + 1] = AGENT[1]
        obs[self._rows, cell + 2] = self.d
        return obs

    @property
    def states(self) -> np.ndarray:
        return np.stack([self.x, self.y, self.d], 1)

    def reset(self, starts: np.ndarray) -> np.ndarray:
        starts = np.asarray(starts, dtype=np.int64).reshape(-1, 3)
        if len(starts) != self.n:
            raise ValueError(f"reset got {len(starts)} start states for a batch of {self.n}")
        bad = (
            (starts[:, 0] < 1) | (starts[:, 0] > self.size - 2) | (starts[:, 1] < 1) | (starts[:, 1] > self.size - 2)
            | (starts[:, 2] < 0) | (starts[:, 2] > 3) | ((starts[:, 0] == self.gx) & (starts[:, 1] == self.gy))
        )
        if bad.any():
            check_start(self.size, starts[np.flatnonzero(bad)[0]])  # raises with the minigrid env's message
        self.x, self.y, self.d = starts[:, 0].copy(), starts[:, 1].copy(), starts[:, 2].copy()
        self.steps = np.zeros(self.n, np.int64)
        self.done = np.zeros(self.n, bool)
        return self.observe()

    # ------------------------------------------------------------------ dynamics
    def step(self, actions: np.ndarray, observe: bool = True):
        """One step of every episode: ``(obs, reward, terminated, truncated)``; ``obs`` is None with
        ``observe=False`` (a caller that reads the states ``x, y, d`` only)."""
        a = np.asarray(actions)
        if a.shape != (self.n,) or not np.issubdtype(a.dtype, np.integer):
            raise ValueError(f"actions must be an integer array of shape ({self.n},), got {a.dtype} {a.shape}")
        if ((a < 0) | (a > 2)).any():
            bad = a[(a < 0) | (a > 2)][0]
            raise ValueError(f"action {int(bad)} out of range: must be 0 (left), 1 (right) or 2 (forward)")
        live = ~self.done
        d = self.d
        d = np.where(live & (a == 0), (d - 1) % 4, d)
        d = np.where(live & (a == 1), (d + 1) % 4, d)
        fwd = live & (a == 2)
        fx = self.x + DIR_TO_VEC[self.d, 0]
        fy = self.y + DIR_TO_VEC[self.d, 1]
        inside = (fx >= 1) & (fx <= self.size - 2) & (fy >= 1) & (fy <= self.size - 2)
        move = fwd & inside
        self.x = np.where(move, fx, self.x)
        self.y = np.where(move, fy, self.y)
        self.d = d
        self.steps = self.steps + live
        terminated = move & (fx == self.gx) & (fy == self.gy)
        truncated = live & (self.steps >= self.max_steps)
        reward = np.where(terminated, 1 - 0.9 * (self.steps / self.max_steps), 0.0)
        self.done = self.done | terminated | truncated
        return (self.observe() if observe else None), reward, terminated, truncated


def rollout(size: int, starts: np.ndarray, policy, max_steps: int = MAX_STEPS) -> dict[str, np.ndarray]:
    """Run ``policy(obs) -> actions`` from each start state until every episode has ended.

    Returns per start state: ``success`` (entered the goal), ``steps`` (actions taken) and
    ``reward`` (the episode's return).
    """
    g = BatchedGrid(size, n=len(starts), max_steps=max_steps)
    obs = g.reset(starts)
    success = np.zeros(g.n, bool)
    ret = np.zeros(g.n)
    while not g.done.all():
        live = ~g.done
        actions = np.zeros(g.n, np.int64)
        actions[live] = np.asarray(policy(obs[live]), dtype=np.int64)
        obs, r, term, _ = g.step(actions)
        success |= term
        ret += r
    return {"success": success, "steps": g.steps.copy(), "reward": ret}
