"""HSP generalised to rooms with walls: curriculum levels by shortest-path distance to the goal.

The paper's levels (Section 3, Table 7) are squares of cells anchored at the goal corner: level k of
the 16x16 room holds the cells within Chebyshev distance ``side_k - 1`` of the goal. A wall breaks
that picture (a cell beside the goal across a wall can be the farthest from it), so here a level is a
set of cells by *path* distance: :func:`hsp_lib.rl.rooms.cell_distance`, the 4-neighbour BFS over free
cells, computed per layout.

The thresholds follow the paper's schedule by *fraction of the room*: level k holds the cells with
distance ``<= r_k``, ``r_k`` the smallest distance at which at least the fraction of start cells
the paper's square k holds (8 of 195 cells for the 3x3 square on 16x16, ...) is covered; the last
level is the whole room. Schedules with 7 levels (the 16x16 room's Table 7, 8000 episodes) serve rooms
larger than 9x9, the 3 levels of the 8x8 room (3000 episodes) the others (:func:`default_schedule`).
On the empty 16x16 room :func:`compare_with_squares` measures how these levels overlap the squares
(Jaccard 0.70 on the first five levels, 1 on the last) and how the "same radius" reading (path
distance ``<= side - 1``, a diamond) does (0.53-0.63, and never the whole room).

Samplers: :class:`DistanceScheduleSampler` (the paper's fixed schedule) and :class:`DistanceGatedSampler`
(the next level opens once the rolling success rate reaches a threshold), with Section 3's
alternation (level k draws from its new ring and the region before it in turn), and
:class:`RoomUniformSampler` (plain DQN). Each takes the episode's layout, ``start(episode, rng, layout)``;
without one it uses the room's layout of seed 0 (the only one of the empty and dynamic rooms). With
the square regions as its levels (:class:`SquareLevels`), the shared machinery draws exactly what
:class:`hsp_lib.rl.curriculum.ScheduleSampler` draws (``tests/test_distance_curriculum.py``).
"""
from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import rooms
from .curriculum import PAPER_SCHEDULES, Level, StartSampler

LevelPools = tuple[list[np.ndarray], list[np.ndarray]]
"""Per level: the region's start states and its new ring's (the region less the level before it)."""


def default_schedule(room: str | rooms.RoomSpec) -> tuple[Level, ...]:
    """The paper's schedule a room borrows: 16x16's seven levels above 9x9, 8x8's three at 9x9 and below."""
    return PAPER_SCHEDULES[16 if rooms.get_room(room).size > 9 else 8]


def square_fractions(schedule: Sequence[Level], grid: int) -> list[float]:
    """The fraction of the room's start cells each square level of ``schedule`` covers on the empty ``grid``."""
    n = grid - 2
    return [(lv.side * lv.side - 1) / (n * n - 1) for lv in schedule]


def check_fractions(fractions: Any) -> list[float]:
    try:
        f = [float(v) for v in fractions]
    except (TypeError, ValueError):
        raise ValueError(f"level fractions {fractions!r} must be a list of numbers") from None
    if not f or any(not 0 < v <= 1 for v in f) or any(b <= a for a, b in zip(f, f[1:])) or f[-1] != 1.0:
        raise ValueError(f"level fractions {f} must increase within (0, 1] and end at 1 (the whole room)")
    return f


def distance_thresholds(lay: rooms.Layout, fractions: Sequence[float]) -> list[int]:
    """``r_k``: the smallest path distance whose ball ``d <= r_k`` covers at least ``fractions[k]`` of the
    layout's start cells (the last is the farthest cell's distance: the whole room)."""
    f = check_fractions(fractions)
    dist = rooms.cell_distance(lay)
    d = np.sort(dist[dist > 0])
    return [int(d[max(0, int(np.ceil(v * len(d) - 1e-9)) - 1)]) for v in f]


@dataclass(frozen=True, eq=False)
class DistanceLevels:
    """One layout's levels: thresholds ``r_k``, each level's start states and its new ring's."""

    layout: rooms.Layout
    thresholds: list[int]
    regions: list[np.ndarray]
    rings: list[np.ndarray]

    @classmethod
    def of(cls, lay: rooms.Layout, fractions: Sequence[float] | None = None,
           thresholds: Sequence[int] | None = None) -> DistanceLevels:
        """Levels by ``fractions`` (default: the room's paper schedule), or by explicit ``thresholds``."""
        if thresholds is None:
            if fractions is None:
                sch = default_schedule(lay.room)
                fractions = square_fractions(sch, 16 if len(sch) == 7 else 8)
            thresholds = distance_thresholds(lay, fractions)
        else:
            thresholds = [int(t) for t in thresholds]
            if not thresholds or any(t < 1 for t in thresholds) or any(b < a for a, b in zip(thresholds, thresholds[1:])):
                raise ValueError(f"distance thresholds {thresholds} must be a non-decreasing list of positive integers")
        s = rooms.start_states(lay)
        d = rooms.cell_distance(lay)[s[:, 0], s[:, 1]]
        regions = [s[d <= t] for t in thresholds]
        rings = [regions[0]] + [s[(d > a) & (d <= b)] for a, b in zip(thresholds, thresholds[1:])]
        return cls(lay, list(thresholds), regions, rings)

    def level_of(self) -> np.ndarray:
        """The 0-based level that first holds each start state (order of :func:`rooms.start_states`)."""
        s = rooms.start_states(self.layout)
        d = rooms.cell_distance(self.layout)[s[:, 0], s[:, 1]]
        return np.searchsorted(np.array(self.thresholds), d, side="left")


def compare_with_squares(size: int = 16) -> list[dict]:
    """On the empty room, per level of the paper's schedule: the square's cells, the distance level's
    (by fraction, the default) and the same-radius diamond's (``d <= side - 1``), their overlaps and Jaccard indices."""
    lay = rooms.empty_layout(f"empty-{size}x{size}")
    sch = PAPER_SCHEDULES[size]
    lv = DistanceLevels.of(lay, square_fractions(sch, size))
    dist = rooms.cell_distance(lay)
    gx, gy = lay.goal
    xs, ys = np.meshgrid(np.arange(size), np.arange(size), indexing="ij")
    cheb = np.maximum(abs(xs - gx), abs(ys - gy))
    cells = dist > 0
    rows = []
    for k, level in enumerate(sch):
        square = cells & (cheb <= level.side - 1)
        by_dist = cells & (dist <= lv.thresholds[k])
        diamond = cells & (dist <= level.side - 1)
        rows.append({
            "level": k + 1, "side": level.side, "square_cells": int(square.sum()),
            "threshold": lv.thresholds[k], "distance_cells": int(by_dist.sum()),
            "overlap": int((square & by_dist).sum()),
            "jaccard": round(float((square & by_dist).sum() / (square | by_dist).sum()), 3),
            "diamond_cells": int(diamond.sum()),
            "diamond_jaccard": round(float((square & diamond).sum() / (square | diamond).sum()), 3),
        })
    return rows


class SquareLevels:
    """The paper's square regions as a level function (the empty rooms only)."""

    def __init__(self, sides: Sequence[int]):
        self.sides = [int(s) for s in sides]

    def __call__(self, lay: rooms.Layout) -> LevelPools:
        from .gridworld import region_start_states

        if rooms.get_room(lay.room).kind != "empty":
            raise ValueError(f"square levels assume the empty room, not {lay.room!r}: use distance levels")
        regions = [region_start_states(lay.size, s) for s in self.sides]
        rings = [regions[0]]
        for prev, cur in zip(regions, regions[1:]):
            old = {tuple(r) for r in prev}
            rings.append(np.array([r for r in cur if tuple(r) not in old]))
        return regions, rings


class DistanceLevelFn:
    """Distance levels as a level function (any room), by ``fractions`` of the room."""

    def __init__(self, fractions: Sequence[float]):
        self.fractions = check_fractions(fractions)

    def __call__(self, lay: rooms.Layout) -> LevelPools:
        lv = DistanceLevels.of(lay, self.fractions)
        return lv.regions, lv.rings


# ----------------------------------------------------------------------------- samplers
class RoomSampler(StartSampler):
    """A start sampler over a room's layouts: ``start(episode, rng, layout=None)``; without a layout, the
    room's layout of seed 0. Per-layout tables are cached (the last ``cache`` layouts)."""

    def __init__(self, room: str | rooms.RoomSpec, cache: int = 256):
        self.spec = rooms.get_room(room)
        self.size = self.spec.size
        self._default = rooms.layout(self.spec, 0)
        self._cache: OrderedDict[str, Any] = OrderedDict()
        self._cache_size = int(cache)

    def _layout(self, lay: rooms.Layout | None) -> rooms.Layout:
        if lay is None:
            return self._default
        if lay.room != self.spec.name:
            raise ValueError(f"layout of room {lay.room!r} given to a sampler of room {self.spec.name!r}")
        return lay

    def _cached(self, lay: rooms.Layout, make: Callable[[rooms.Layout], Any]) -> Any:
        key = lay.fingerprint
        if key in self._cache:
            self._cache.move_to_end(key)
        else:
            self._cache[key] = make(lay)
            while len(self._cache) > self._cache_size:
                self._cache.popitem(last=False)
        return self._cache[key]

    def start(self, episode, rng, layout: rooms.Layout | None = None):
        raise NotImplementedError


class RoomUniformSampler(RoomSampler):
    """Plain DQN: uniform over the layout's start states."""

    def start(self, episode, rng, layout=None):
        pool = self._cached(self._layout(layout), rooms.start_states)
        return pool[rng.integers(len(pool))], 0, False


class LevelSampler(RoomSampler):
    """Section 3's level machinery over any level function: level ``k > 0`` draws from its new ring and
    from the region before it in turn, the ring first (a layout whose ring is empty draws from the region)."""

    def __init__(self, room: str | rooms.RoomSpec, levels: Callable[[rooms.Layout], LevelPools], n_levels: int):
        super().__init__(room)
        self.levels, self.n_levels = levels, int(n_levels)
        self._level = -1
        self._level_start = 1

    def pools(self, layout: rooms.Layout | None = None) -> LevelPools:
        regions, rings = self._cached(self._layout(layout), self.levels)
        if len(regions) != self.n_levels:
            raise ValueError(f"level function gave {len(regions)} levels, the schedule has {self.n_levels}")
        return regions, rings

    def _draw(self, episode: int, level: int, rng, layout) -> tuple[np.ndarray, int, bool]:
        regions, rings = self.pools(layout)
        opened = level != self._level
        if opened:
            self._level, self._level_start = level, episode
        if level == 0:
            pool = regions[0]
        else:
            pool = rings[level] if (episode - self._level_start) % 2 == 0 else regions[level - 1]
            if len(pool) == 0:
                pool = regions[level]
        return pool[rng.integers(len(pool))], level, opened and level > 0

    def state_dict(self):
        return {"level": self._level, "level_start": self._level_start}

    def load_state_dict(self, d):
        self._level, self._level_start = int(d["level"]), int(d["level_start"])


def _check_schedule(schedule: Sequence[Level]) -> tuple[Level, ...]:
    schedule = tuple(schedule)
    if not schedule or schedule[0].start_episode != 1 or any(
            b.start_episode <= a.start_episode for a, b in zip(schedule, schedule[1:])):
        raise ValueError(f"schedule {schedule} must start at episode 1 with increasing episodes")
    return schedule


class DistanceScheduleSampler(LevelSampler):
    """HSP-DQN by distance levels with a fixed schedule: level ``k`` opens at ``schedule[k].start_episode``.

    ``schedule`` defaults to :func:`default_schedule`; ``fractions`` to the fractions of the room its
    squares cover; ``levels`` (a level function) replaces the distance levels altogether.
    """

    def __init__(self, room: str | rooms.RoomSpec, schedule: Sequence[Level] | None = None,
                 fractions: Sequence[float] | None = None,
                 levels: Callable[[rooms.Layout], LevelPools] | None = None):
        sch = _check_schedule(default_schedule(room) if schedule is None else schedule)
        if levels is not None and fractions is not None:
            raise ValueError("give 'fractions' (distance levels) or 'levels' (a level function), not both")
        if levels is None:
            fractions = square_fractions(sch, 16 if len(sch) == 7 else 8) if fractions is None else fractions
            if len(check_fractions(fractions)) != len(sch):
                raise ValueError(f"{len(list(fractions))} level fractions for a schedule of {len(sch)} levels")
            levels = DistanceLevelFn(fractions)
        super().__init__(room, levels, len(sch))
        self.schedule = sch

    def level_at(self, episode: int) -> int:
        return max(i for i, lv in enumerate(self.schedule) if lv.start_episode <= episode)

    def start(self, episode, rng, layout=None):
        return self._draw(episode, self.level_at(episode), rng, layout)


class DistanceGatedSampler(LevelSampler):
    """HSP-gated by distance levels: the next level opens once the rolling success rate over the last
    ``window`` episodes of the current level reaches ``threshold`` (at least ``window`` episodes a level)."""

    def __init__(self, room: str | rooms.RoomSpec, n_levels: int | None = None, threshold: float = 0.9,
                 window: int = 100, fractions: Sequence[float] | None = None):
        if isinstance(threshold, bool) or not isinstance(threshold, (int, float)) or not 0 <= threshold <= 1:
            raise ValueError(f"gate threshold {threshold!r} must be a number in [0, 1]")
        if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < 1:
            raise ValueError(f"gate window {window!r} must be a positive integer")
        if fractions is None:
            sch = default_schedule(room)
            fractions = square_fractions(sch, 16 if len(sch) == 7 else 8)
        f = check_fractions(fractions)
        if n_levels is not None and n_levels != len(f):
            raise ValueError(f"n_levels {n_levels} does not match the {len(f)} level fractions")
        super().__init__(room, DistanceLevelFn(f), len(f))
        self.threshold, self.window = float(threshold), int(window)
        self._current = 0
        self._recent: list[bool] = []

    def start(self, episode, rng, layout=None):
        return self._draw(episode, self._current, rng, layout)

    def record(self, success: bool) -> None:
        self._recent = (self._recent + [bool(success)])[-self.window:]
        if (self._current + 1 < self.n_levels and len(self._recent) == self.window
                and sum(self._recent) / self.window >= self.threshold):
            self._current += 1
            self._recent = []

    def state_dict(self):
        return super().state_dict() | {"current": self._current, "recent": list(self._recent)}

    def load_state_dict(self, d):
        super().load_state_dict(d)
        self._current, self._recent = int(d["current"]), [bool(v) for v in d["recent"]]


ROOM_ALGORITHMS = ("dqn", "hsp-dqn", "hsp-gated", "reverse")
