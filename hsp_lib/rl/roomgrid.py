"""A batched numpy twin of the rooms with obstacles (:mod:`hsp_lib.rl.rooms`).

The same dynamics, observation, reward and termination as the kit's minigrid envs (which the tests
in turn prove equal to plain minigrid), for ``n`` episodes at once without minigrid's per-step object
work and full-grid encoding (``tests/test_roomgrid.py`` proves it equal along random action sequences,
collisions included). Measured per episode-step on a loaded 2-core machine: 160 us against minigrid's
1080 us on dynamic-16x16 (the balls' random draws stay one call at a time, to replay minigrid's
generator), 0.8 us against 325 us on crossing-s11n5.

    g = BatchedRoomGrid("dynamic-16x16", n=780)
    obs = g.reset(starts, seeds)                       # starts (n, 3), one reset seed per episode
    obs, reward, terminated, truncated = g.step(actions)

The balls are replayed exactly: each episode owns the generator minigrid's reset would seed
(``gymnasium.utils.seeding.np_random(seed)``), and draws from it what minigrid draws, in the same
order: at reset each ball's position by rejection over the whole grid (after the agent); every step,
before the agent moves, each ball in turn a cell of its 3x3 neighbourhood by rejection (at most 101
tries, else it stays), never a wall, the goal, another ball, itself or the agent. Moving forward into a
ball or a wall (checked before the balls move) ends the episode with reward -1. Crossing rooms draw
their walls from the seed (:func:`hsp_lib.rl.rooms.layout`) and have no balls and no penalty.
Ended episodes stay frozen (``done``), as in :class:`hsp_lib.rl.fastgrid.BatchedGrid`.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import seeding

from . import rooms
from .gridworld import AGENT, DIR_TO_VEC, MAX_STEPS

FREE, WALL_CELL, GOAL_CELL, BALL_CELL = 0, 1, 2, 3


class BatchedRoomGrid:
    def __init__(self, room: str | rooms.RoomSpec, n: int = 1, max_steps: int = MAX_STEPS):
        self.spec = rooms.get_room(room)
        if self.spec.kind not in ("dynamic", "crossing"):
            raise ValueError(f"BatchedRoomGrid: room {self.spec.name!r} has no obstacles (use fastgrid.BatchedGrid)")
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"batch size n={n!r} must be a positive integer")
        self.n, self.size = int(n), self.spec.size
        self.max_steps = rooms.check_max_steps(max_steps)
        self.side = self.size - 2
        self.k = self.spec.n_obstacles if self.spec.kind == "dynamic" else 0
        self.x = np.zeros(self.n, np.int64)
        self.y = np.zeros(self.n, np.int64)
        self.d = np.zeros(self.n, np.int64)
        self.steps = np.zeros(self.n, np.int64)
        self.done = np.ones(self.n, bool)
        self.cells = np.zeros((self.n, self.size, self.size), np.int8)  # FREE, WALL_CELL, GOAL_CELL, BALL_CELL
        self.balls = np.zeros((self.n, self.k, 2), np.int64)
        self.rngs: list[np.random.Generator] = []
        self._base = np.zeros((self.n, self.side * self.side * 3), np.uint8)
        self._layouts: dict[int, rooms.Layout] = {}
        self._rows = np.arange(self.n)

    # ------------------------------------------------------------------ reset
    def _layout(self, seed: int) -> rooms.Layout:
        if self.spec.kind != "crossing":
            return rooms.empty_layout(self.spec)
        if seed not in self._layouts:
            self._layouts[seed] = rooms.layout(self.spec, seed)
        return self._layouts[seed]

    def reset(self, starts: Any, seeds: Any) -> np.ndarray:
        """Start episode i at ``starts[i]`` under reset seed ``seeds[i]`` (its layout, its balls)."""
        starts = np.asarray(starts, dtype=np.int64).reshape(-1, 3)
        seeds = [rooms.check_seed(s, "reset seed") for s in np.asarray(seeds).reshape(-1).tolist()]
        if len(starts) != self.n or len(seeds) != self.n:
            raise ValueError(f"reset got {len(starts)} start states and {len(seeds)} seeds for a batch of {self.n}")
        self.rngs = []
        for i, (s, seed) in enumerate(zip(starts.tolist(), seeds)):
            lay = self._layout(seed)
            x, y, d = rooms.check_start(lay, s)
            self.x[i], self.y[i], self.d[i] = x, y, d
            cells = np.where(lay.walls, WALL_CELL, FREE).astype(np.int8)
            cells[lay.goal] = GOAL_CELL
            rng = seeding.np_random(seed)[0]
            for b in range(self.k):  # minigrid's place_obj over the whole grid, after the agent
                while True:
                    bx, by = int(rng.integers(0, self.size)), int(rng.integers(0, self.size))
                    if cells[bx, by] == FREE and (bx, by) != (x, y):
                        break
                cells[bx, by] = BALL_CELL
                self.balls[i, b] = bx, by
            self.cells[i] = cells
            self.rngs.append(rng)
            self._base[i] = rooms.base_obs(lay)
        self.steps[:] = 0
        self.done[:] = False
        return self.observe()

    # ------------------------------------------------------------------ observation
    def observe(self) -> np.ndarray:
        obs = self._base.copy()
        if self.k:
            bx, by = self.balls[:, :, 0], self.balls[:, :, 1]
            cell = ((bx - 1) * self.side + (by - 1)) * 3
            rows = np.repeat(self._rows[:, None], self.k, 1)
            obs[rows, cell] = rooms.BALL[0]
            obs[rows, cell + 1] = rooms.BALL[1]
            obs[rows, cell + 2] = rooms.BALL[2]
        cell = ((self.x - 1) * self.side + (self.y - 1)) * 3
        obs[self._rows, cell] = AGENT[0]
        obs[self._rows, cell + 1] = AGENT[1]
        obs[self._rows, cell + 2] = self.d
        return obs

    @property
    def states(self) -> np.ndarray:
        return np.stack([self.x, self.y, self.d], 1)

    # ------------------------------------------------------------------ dynamics
    def _move_balls(self, i: int) -> None:
        cells, rng, ax, ay = self.cells[i], self.rngs[i], int(self.x[i]), int(self.y[i])
        for b in range(self.k):
            ox, oy = int(self.balls[i, b, 0]), int(self.balls[i, b, 1])
            tx, ty = max(ox - 1, 0), max(oy - 1, 0)
            hx, hy = min(tx + 3, self.size), min(ty + 3, self.size)
            for _ in range(101):  # place_obj(max_tries=100) tries 101 times, then raises: the ball stays
                px, py = int(rng.integers(tx, hx)), int(rng.integers(ty, hy))
                if cells[px, py] == FREE and (px, py) != (ax, ay):
                    cells[px, py] = BALL_CELL
                    cells[ox, oy] = FREE
                    self.balls[i, b] = px, py
                    break

    def step(self, actions: Any):
        """One action per episode; returns ``(obs, reward, terminated, truncated)``."""
        a = np.asarray(actions)
        if a.shape != (self.n,) or not np.issubdtype(a.dtype, np.integer):
            raise ValueError(f"actions must be an integer array of shape ({self.n},), got {a.dtype} {a.shape}")
        if ((a < 0) | (a > 2)).any():
            bad = a[(a < 0) | (a > 2)][0]
            raise ValueError(f"action {int(bad)} out of range: must be 0 (left), 1 (right) or 2 (forward)")
        live = ~self.done
        fwd = live & (a == 2)
        fx = self.x + DIR_TO_VEC[self.d, 0]
        fy = self.y + DIR_TO_VEC[self.d, 1]
        front = self.cells[self._rows, fx, fy]
        if self.spec.kind == "dynamic":  # minigrid checks the cell in front before the balls move
            collide = fwd & ((front == WALL_CELL) | (front == BALL_CELL))
        else:
            collide = np.zeros(self.n, bool)
        if self.k:
            for i in np.flatnonzero(live):
                self._move_balls(int(i))
            front = self.cells[self._rows, fx, fy]  # the agent moves after the balls
        move = fwd & ((front == FREE) | (front == GOAL_CELL))
        reached = fwd & (front == GOAL_CELL)
        self.x = np.where(move, fx, self.x)
        self.y = np.where(move, fy, self.y)
        self.d = np.where(live & (a == 0), (self.d - 1) % 4, np.where(live & (a == 1), (self.d + 1) % 4, self.d))
        self.steps = self.steps + live
        reward = np.where(reached, 1 - 0.9 * (self.steps / self.max_steps), 0.0)
        reward = np.where(collide, -1.0, reward)
        terminated = reached | collide
        truncated = live & (self.steps >= self.max_steps)
        self.done = self.done | terminated | truncated
        return self.observe(), reward, terminated, truncated


def rollout(room: str | rooms.RoomSpec, starts: Any, seeds: Any, policy, max_steps: int = MAX_STEPS) -> dict[str, np.ndarray]:
    """Run ``policy(obs_batch) -> actions`` from each (start, seed) until every episode has ended.

    Returns per episode: ``outcome`` (0 success, 1 collision, 2 timeout, as
    :data:`hsp_lib.rl.room_evaluation.OUTCOMES`), ``steps`` and ``reward`` (the return).
    """
    starts = np.asarray(starts, np.int64).reshape(-1, 3)
    g = BatchedRoomGrid(room, n=len(starts), max_steps=max_steps)
    obs = g.reset(starts, seeds)
    outcome = np.full(g.n, 2, np.int64)
    ret = np.zeros(g.n)
    while not g.done.all():
        live = ~g.done
        actions = np.zeros(g.n, np.int64)
        actions[live] = np.asarray(policy(obs[live]), dtype=np.int64)
        obs, r, term, _ = g.step(actions)
        outcome = np.where(term & (r > 0), 0, np.where(term & (r < 0), 1, outcome))
        ret += r
    return {"outcome": outcome, "steps": g.steps.copy(), "reward": ret}
