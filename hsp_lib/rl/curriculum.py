"""The hierarchical start-position curriculum of Section 3 as data.

A schedule is a list of :class:`Level`: from episode ``start_episode`` on, start states come from
the ``side x side`` region anchored at the goal corner (:func:`hsp_lib.rl.gridworld.region_start_states`).

- 16x16: the paper's Table 7 (regions 3, 5, 7, 9, 11, 13, 14 opening at episodes 1, 501, 1001, 2001,
  3001, 4001, 5001; 1-based as the paper prints them).
- 8x8: Figure 6 shows three stages (episodes 0-500, 500-1000, 1000-3000) but not their sizes; the kit
  takes regions 3x3, 5x5 and 6x6 (the whole 6x6 interior), the 16x16 progression's odd sides ending
  at the full grid. This is a choice, named here so it can be changed.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .gridworld import check_size, region_start_states


@dataclass(frozen=True)
class Level:
    start_episode: int  # 1-based episode at which this level opens
    side: int  # side of the square start region anchored at the goal corner


PAPER_SCHEDULES: dict[int, tuple[Level, ...]] = {
    16: tuple(Level(e, s) for e, s in [(1, 3), (501, 5), (1001, 7), (2001, 9), (3001, 11), (4001, 13), (5001, 14)]),
    8: tuple(Level(e, s) for e, s in [(1, 3), (501, 5), (1001, 6)]),
}


def level_table(size: int, schedule: tuple[Level, ...] | None = None, n_episodes: int | None = None) -> list[dict]:
    """Rows of Table 7: level, episodes, area and the number of start states."""
    size = check_size(size)
    schedule = PAPER_SCHEDULES[size] if schedule is None else schedule
    last = n_episodes if n_episodes is not None else {16: 8000, 8: 3000}[size]
    rows = []
    for i, lv in enumerate(schedule):
        end = schedule[i + 1].start_episode - 1 if i + 1 < len(schedule) else last
        rows.append({
            "level": i + 1,
            "episodes": f"{lv.start_episode}-{end}",
            "area": f"{lv.side}x{lv.side}",
            "start_states": int(len(region_start_states(size, lv.side))),
        })
    return rows


def region_mask(size: int, side: int) -> np.ndarray:
    """Boolean (size, size) image of the cells in the region, indexed [y, x] for plotting."""
    m = np.zeros((size, size), bool)
    for x, y, _ in region_start_states(size, side):
        m[y, x] = True
    return m


# ----------------------------------------------------------------------------- samplers
class StartSampler:
    """Chooses the start state of each episode.

    ``start(episode, rng) -> (state, level, opened)``: ``episode`` is 1-based, ``level`` the 0-based
    curriculum level, ``opened`` whether this episode opened a new level (the trainer raises epsilon).
    ``record(success)`` reports how the episode ended (the gated sampler uses it).
    """

    def __init__(self, size: int):
        self.size = check_size(size)

    def start(self, episode: int, rng: np.random.Generator) -> tuple[np.ndarray, int, bool]:
        raise NotImplementedError

    def record(self, success: bool) -> None:
        pass

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, d: dict) -> None:
        pass


class UniformSampler(StartSampler):
    """Plain DQN: every episode starts at one of all start states, uniformly (Section 3)."""

    def __init__(self, size: int):
        super().__init__(size)
        from .gridworld import start_states

        self.pool = start_states(size)

    def start(self, episode, rng):
        return self.pool[rng.integers(len(self.pool))], 0, False


class _LevelSampler(StartSampler):
    """Shared by the HSP samplers: level ``k`` alternates between its new ring and the region before it."""

    def __init__(self, size: int, sides: list[int]):
        super().__init__(size)
        if not sides or any(b <= a for a, b in zip(sides, sides[1:])):
            raise ValueError(f"curriculum region sides {sides} must be a non-empty increasing list")
        self.sides = list(sides)
        self.regions = [region_start_states(size, s) for s in self.sides]
        self.rings = [self.regions[0]]
        for prev, cur in zip(self.regions, self.regions[1:]):
            old = {tuple(r) for r in prev}
            self.rings.append(np.array([r for r in cur if tuple(r) not in old]))
        self._level = -1
        self._level_start = 1

    def _draw(self, episode: int, level: int, rng) -> tuple[np.ndarray, int, bool]:
        opened = level != self._level
        if opened:
            self._level, self._level_start = level, episode
        if level == 0:
            pool = self.regions[0]
        else:
            # Section 3: "one of the two [regions] is chosen alternately": the new ring first.
            pool = self.rings[level] if (episode - self._level_start) % 2 == 0 else self.regions[level - 1]
        return pool[rng.integers(len(pool))], level, opened and level > 0

    def state_dict(self):
        return {"level": self._level, "level_start": self._level_start}

    def load_state_dict(self, d):
        self._level, self._level_start = int(d["level"]), int(d["level_start"])


class ScheduleSampler(_LevelSampler):
    """HSP-DQN with the paper's fixed schedule: level ``k`` opens at ``schedule[k].start_episode``."""

    def __init__(self, size: int, schedule: tuple[Level, ...] | None = None):
        schedule = PAPER_SCHEDULES[check_size(size)] if schedule is None else tuple(schedule)
        if schedule[0].start_episode != 1 or any(b.start_episode <= a.start_episode for a, b in zip(schedule, schedule[1:])):
            raise ValueError(f"schedule {schedule} must start at episode 1 with increasing episodes")
        super().__init__(size, [lv.side for lv in schedule])
        self.schedule = schedule

    def level_at(self, episode: int) -> int:
        return max(i for i, lv in enumerate(self.schedule) if lv.start_episode <= episode)

    def start(self, episode, rng):
        return self._draw(episode, self.level_at(episode), rng)


class GatedSampler(_LevelSampler):
    """Beyond the paper: open the next level once the rolling success rate over the last ``window``
    episodes of the current level reaches ``threshold`` (at least ``window`` episodes per level)."""

    def __init__(self, size: int, sides: list[int] | None = None, threshold: float = 0.9, window: int = 100):
        sides = [lv.side for lv in PAPER_SCHEDULES[check_size(size)]] if sides is None else sides
        super().__init__(size, sides)
        self.threshold, self.window = float(threshold), int(window)
        self._current = 0
        self._recent: list[bool] = []

    def start(self, episode, rng):
        return self._draw(episode, self._current, rng)

    def record(self, success: bool) -> None:
        self._recent = (self._recent + [bool(success)])[-self.window:]
        if (self._current + 1 < len(self.sides) and len(self._recent) == self.window
                and sum(self._recent) / self.window >= self.threshold):
            self._current += 1
            self._recent = []

    def state_dict(self):
        return super().state_dict() | {"current": self._current, "recent": list(self._recent)}

    def load_state_dict(self, d):
        super().load_state_dict(d)
        self._current, self._recent = int(d["current"]), [bool(v) for v in d["recent"]]


def make_sampler(size: int, algorithm: str, threshold: float = 0.9, window: int = 100) -> StartSampler:
    if algorithm == "dqn":
        return UniformSampler(size)
    if algorithm == "hsp-dqn":
        return ScheduleSampler(size)
    if algorithm == "hsp-gated":
        return GatedSampler(size, threshold=threshold, window=window)
    raise ValueError(f"unknown algorithm {algorithm!r}: use 'dqn', 'hsp-dqn', 'hsp-gated', 'hsp-distance', "
                     "'hsp-distance-gated' or 'reverse'")
