"""The reverse curriculum of Florensa et al. 2017 ("Reverse Curriculum Generation for Reinforcement
Learning", Algorithm 1) as a start sampler.

Starts grow backwards from the goal. Training runs in iterations of ``iteration_episodes`` episodes.
At the start of iteration i, *SampleNearby* expands the current good starts by random actions: walks
of ``brownian_horizon`` uniformly random actions (turn left, turn right, forward; a forward into a wall
stays put) from uniformly drawn good starts, until ``brownian_samples`` states are visited; ``n_new``
of them are drawn, and ``n_old`` starts replayed from all earlier good starts join them. Each episode
of the iteration starts at one of these candidates, uniformly (the paper's ``rho_i = Unif(starts)``).
At the end of the iteration the candidates whose success rate over their episodes lies in
``[r_min, r_max]`` (the paper's R_min = 0.1, R_max = 0.9), with at least ``min_tries`` episodes, are
the new good starts, and join the replay set. The first expansion starts from the goal cell itself
(all four headings).

Kit choices the paper leaves to the continuous setting, each a named parameter or stated here:

- The walks move over the layout's static walls (the balls of the dynamic rooms are ignored; they are
  redrawn every episode anyway), and visit the goal cell freely, but only non-goal cells the goal can
  reach are kept as starts.
- When no candidate lands in ``[r_min, r_max]``: if some were too easy (rate above ``r_max``) the next
  expansion grows from those (the frontier has moved past them); otherwise from the previous good starts.
- A crossing room's layout changes per episode: a drawn candidate that is a wall or cut off in the
  episode's layout is redrawn (up to the number of candidates); if none fits, the episode starts at
  one of the layout's cells next to the goal. The expansion walks on the layout of the iteration's first episode.
- ``opened`` is always False (no epsilon reset); ``level`` is the 0-based iteration.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from . import rooms
from .distance_curriculum import RoomSampler
from .gridworld import DIR_TO_VEC

State = tuple[int, int, int]


def _positive_int(name: str, v: Any) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
        raise ValueError(f"reverse curriculum parameter {name!r} = {v!r} must be a positive integer")
    return int(v)


def brownian_starts(lay: rooms.Layout, seeds: list[State], horizon: int, n_samples: int,
                    rng: np.random.Generator) -> list[State]:
    """SampleNearby's walks: states visited by random-action walks of ``horizon`` steps from uniformly drawn
    ``seeds`` until ``n_samples`` non-goal states reachable from the goal are collected (with repeats, in order)."""
    if not seeds:
        raise ValueError("brownian_starts: no seed states to walk from")
    reach = rooms.cell_distance(lay) > 0
    if not 1 <= horizon or not 1 <= n_samples:
        raise ValueError(f"brownian_starts: horizon {horizon} and n_samples {n_samples} must be positive")
    out: list[State] = []
    while len(out) < n_samples:
        x, y, d = seeds[int(rng.integers(len(seeds)))]
        for a in rng.integers(0, 3, horizon):
            if a == 0:
                d = (d - 1) % 4
            elif a == 1:
                d = (d + 1) % 4
            else:
                fx, fy = x + int(DIR_TO_VEC[d, 0]), y + int(DIR_TO_VEC[d, 1])
                if not lay.walls[fx, fy]:
                    x, y = fx, fy
            if reach[x, y]:
                out.append((int(x), int(y), int(d)))
                if len(out) >= n_samples:
                    break
    return out


class ReverseCurriculumSampler(RoomSampler):
    """Florensa et al.'s reverse curriculum: ``start(episode, rng, layout)``, ``record(success)``.

    Parameters (the paper's names in brackets): ``r_min``, ``r_max`` [R_min, R_max], ``n_new`` [N_new],
    ``n_old`` [N_old], ``brownian_horizon`` [T_B], ``brownian_samples`` [M], ``iteration_episodes`` (the
    episodes of one ``train_pol`` call) and ``min_tries`` (episodes a candidate needs before it can be kept).
    """

    def __init__(self, room: str | rooms.RoomSpec, r_min: float = 0.1, r_max: float = 0.9, n_new: int = 20,
                 n_old: int = 10, brownian_horizon: int = 10, brownian_samples: int = 200,
                 iteration_episodes: int = 300, min_tries: int = 3):
        super().__init__(room)
        for name, v in (("r_min", r_min), ("r_max", r_max)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 <= v <= 1:
                raise ValueError(f"reverse curriculum parameter {name!r} = {v!r} must be a number in [0, 1]")
        if r_min > r_max:
            raise ValueError(f"reverse curriculum parameter 'r_min' = {r_min} exceeds 'r_max' = {r_max}")
        self.r_min, self.r_max = float(r_min), float(r_max)
        self.n_new, self.n_old = _positive_int("n_new", n_new), int(n_old)
        if isinstance(n_old, bool) or not isinstance(n_old, (int, np.integer)) or n_old < 0:
            raise ValueError(f"reverse curriculum parameter 'n_old' = {n_old!r} must be a non-negative integer")
        self.horizon = _positive_int("brownian_horizon", brownian_horizon)
        self.n_samples = _positive_int("brownian_samples", brownian_samples)
        self.iteration_episodes = _positive_int("iteration_episodes", iteration_episodes)
        self.min_tries = _positive_int("min_tries", min_tries)
        gx, gy = self._default.goal
        self._good: list[State] = [(gx, gy, d) for d in range(4)]  # the goal itself seeds the first expansion
        self._old: list[State] = []
        self._candidates: list[State] = []
        self._stats: dict[State, list[int]] = {}
        self._iteration = -1
        self._iteration_start = 0
        self._last: State | None = None

    # ------------------------------------------------------------------ Algorithm 1
    def _select(self) -> None:
        """End of an iteration: keep the candidates with success rate in [r_min, r_max]."""
        rated = {s: v[1] / v[0] for s, v in self._stats.items() if v[0] >= self.min_tries}
        good = [s for s in self._candidates if s in rated and self.r_min <= rated[s] <= self.r_max]
        good = list(dict.fromkeys(good))
        if good:
            self._good = good
            known = set(self._old)
            self._old.extend(s for s in good if s not in known)
        else:
            easy = list(dict.fromkeys(s for s in self._candidates if s in rated and rated[s] > self.r_max))
            if easy:
                self._good = easy

    def _expand(self, lay: rooms.Layout, rng: np.random.Generator) -> None:
        """Start of an iteration: SampleNearby(good starts, n_new) plus n_old replayed old starts."""
        walked = brownian_starts(lay, self._good, self.horizon, self.n_samples, rng)
        pick = rng.choice(len(walked), min(self.n_new, len(walked)), replace=False)
        new = list(dict.fromkeys(walked[int(i)] for i in pick))
        old: list[State] = []
        if self._old and self.n_old:
            idx = rng.choice(len(self._old), min(self.n_old, len(self._old)), replace=False)
            old = [self._old[int(i)] for i in idx]
        self._candidates = list(dict.fromkeys(new + old))
        self._stats = {}

    def start(self, episode, rng, layout=None):
        lay = self._layout(layout)
        if self._iteration < 0 or episode - self._iteration_start >= self.iteration_episodes:
            if self._iteration >= 0:
                self._select()
            self._iteration += 1
            self._iteration_start = episode
            self._expand(lay, rng)
        state = self._fit(lay, rng)
        self._last = state
        return np.array(state, np.int64), self._iteration, False

    def _fit(self, lay: rooms.Layout, rng: np.random.Generator) -> State:
        dist = self._cached(lay, rooms.cell_distance)
        for _ in range(len(self._candidates)):
            x, y, d = self._candidates[int(rng.integers(len(self._candidates)))]
            if dist[x, y] > 0:
                return x, y, d
        near = [tuple(int(v) for v in s) for s in rooms.start_states(lay) if dist[s[0], s[1]] == 1]
        x, y, d = near[int(rng.integers(len(near)))]
        return x, y, d

    def record(self, success: bool) -> None:
        if self._last is None:
            raise ValueError("record() before start(): no episode under way")
        tries = self._stats.setdefault(self._last, [0, 0])
        tries[0] += 1
        tries[1] += int(bool(success))
        self._last = None

    # ------------------------------------------------------------------ inspection and checkpoints
    @property
    def good_starts(self) -> list[State]:
        return list(self._good)

    @property
    def candidates(self) -> list[State]:
        return list(self._candidates)

    @property
    def iteration(self) -> int:
        return self._iteration

    def state_dict(self) -> dict:
        return {"good": [list(s) for s in self._good], "old": [list(s) for s in self._old],
                "candidates": [list(s) for s in self._candidates],
                "stats": [[*s, *v] for s, v in self._stats.items()],
                "iteration": self._iteration, "iteration_start": self._iteration_start,
                "last": list(self._last) if self._last is not None else None}

    def load_state_dict(self, d: dict) -> None:
        need = {"good", "old", "candidates", "stats", "iteration", "iteration_start", "last"}
        missing = sorted(need - set(d))
        if missing:
            raise ValueError(f"reverse curriculum state lacks field(s) {missing}")

        def triples(name):
            try:
                return [rooms.as_triple(s) for s in d[name]]
            except ValueError as e:
                raise ValueError(f"reverse curriculum state field {name!r}: {e}") from None

        self._good, self._old, self._candidates = triples("good"), triples("old"), triples("candidates")
        self._stats = {}
        for row in d["stats"]:
            if len(row) != 5:
                raise ValueError(f"reverse curriculum state field 'stats': row {row!r} is not (x, y, dir, tries, successes)")
            self._stats[rooms.as_triple(row[:3])] = [int(row[3]), int(row[4])]
        self._iteration, self._iteration_start = int(d["iteration"]), int(d["iteration_start"])
        self._last = rooms.as_triple(d["last"]) if d["last"] is not None else None
