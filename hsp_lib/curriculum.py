"""The hierarchical start-position curriculum of Section 3 as data.

A schedule is a list of :class:`Level`: from episode ``start_episode`` on, start states come from
the ``side x side`` region anchored at the goal corner (:func:`hsp_lib.gridworld.region_start_states`).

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
