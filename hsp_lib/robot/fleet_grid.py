"""The grid under :mod:`hsp_lib.robot.fleet_plan`: one robot's moves, distances, conflicts between robots, joint search.

A pose is ``(x, y, direction)`` on a real grid of ``shape`` (columns, rows), directions 0 right,
1 down, 2 left, 3 up; actions 0 turn left, 1 turn right, 2 forward, :data:`WAIT` 3 stay. A robot's
path is its poses at steps 0, 1, ...; after its last pose it stays where that leaves it.
"""
from __future__ import annotations

import itertools
from collections import deque
from dataclasses import dataclass

WAIT = 3
"""The action "stay on the cell this step" (the grid world's actions are 0 left, 1 right, 2 forward)."""
DIRS = ((1, 0), (0, 1), (-1, 0), (0, -1))

Cell = tuple[int, int]
Pose = tuple[int, int, int]


# ----------------------------------------------------------------------------- the grid
def forward(cell: Cell, d: int) -> Cell:
    return cell[0] + DIRS[d][0], cell[1] + DIRS[d][1]


def inside(cell: Cell, shape) -> bool:
    return 0 <= cell[0] < shape[0] and 0 <= cell[1] < shape[1]


def apply(pose: Pose, a: int) -> Pose:
    """The pose after action ``a`` (forward is not checked against the edge here)."""
    x, y, d = pose
    if a == 0:
        return x, y, (d - 1) % 4
    if a == 1:
        return x, y, (d + 1) % 4
    if a == 2:
        fx, fy = forward((x, y), d)
        return fx, fy, d
    return pose


def distances(shape, target: Cell, blocked: frozenset = frozenset()) -> dict[Pose, int]:
    """Fewest steps from every pose (not on ``target``) to entering ``target``, off ``blocked`` cells
    (breadth-first search backwards from the target; poses that cannot reach it are absent)."""
    dist: dict[Pose, int] = {}
    q: deque[Pose] = deque()
    for d in range(4):                                   # entering the target facing d
        p = forward(target, (d + 2) % 4)
        pose = (p[0], p[1], d)
        if inside(p, shape) and p not in blocked and pose not in dist:
            dist[pose] = 1
            q.append(pose)
    while q:
        x, y, d = q.popleft()
        n = dist[(x, y, d)] + 1
        back = forward((x, y), (d + 2) % 4)
        for prev in ((x, y, (d + 1) % 4), (x, y, (d - 1) % 4), (back[0], back[1], d)):
            c = (prev[0], prev[1])
            if inside(c, shape) and c != target and c not in blocked and prev not in dist:
                dist[prev] = n
                q.append(prev)
    return dist



# ----------------------------------------------------------------------------- conflicts
@dataclass(frozen=True)
class Conflict:
    """The earliest conflict of a joint plan, as the two constraints that would each remove it:
    ``(robot, cell, t)`` (robot not on cell at step t) or ``(robot, (from, to), t)`` (robot not moving
    from -> to in step t)."""
    kind: str                        # "vertex", "swap" or "follow"
    t: int
    a: tuple
    b: tuple


def first_conflict(paths: dict[int, tuple[Pose, ...]], allow_following: bool = False) -> Conflict | None:
    """The earliest vertex, swap or (unless allowed) following conflict among ``paths`` (each robot's
    poses from step 0; a robot stays on its last pose after its path ends)."""
    robots = sorted(paths)
    end = max(len(p) for p in paths.values())

    def cell(r, t):
        p = paths[r]
        s = p[min(t, len(p) - 1)]
        return s[0], s[1]

    for t in range(end):
        seen: dict[Cell, int] = {}
        for r in robots:
            c = cell(r, t)
            if c in seen:
                return Conflict("vertex", t, (seen[c], c, t), (r, c, t))
            seen[c] = r
        if t + 1 >= end:
            break
        for i, j in itertools.combinations(robots, 2):
            ci, cj, ni, nj = cell(i, t), cell(j, t), cell(i, t + 1), cell(j, t + 1)
            if ci != ni and ni == cj and nj == ci:
                return Conflict("swap", t, (i, (ci, ni), t), (j, (cj, nj), t))
            if not allow_following:
                if ni == cj and ci != ni:         # i enters the cell j held
                    return Conflict("follow", t, (i, ni, t + 1), (j, cj, t))
                if nj == ci and cj != nj:
                    return Conflict("follow", t, (j, nj, t + 1), (i, ci, t))
    return None


# ----------------------------------------------------------------------------- joint search
def joint_search(shape, starts: list[Pose], goals: list[Cell], horizon: int, allow_following: bool = False,
                 limit: int = 50_000) -> list[tuple[Pose, ...]] | int | None:
    """Breadth-first search over the joint poses of all robots, step by step up to ``horizon``, by
    the plan's rules (a robot on its goal only waits; no shared cell, no swap, no following unless
    allowed). The joint poses from ``starts`` until every robot is on its goal (fewest steps), the
    number of joint states visited when that cannot be done within the horizon, or None (nothing
    searched) when there are more than ``limit`` joint poses, ``(4 x cells) ** robots``."""
    if (4.0 * shape[0] * shape[1]) ** len(starts) > limit:
        return None
    start, goal = tuple(starts), tuple(goals)
    parent: dict[tuple, tuple | None] = {start: None}
    layer = [start]
    for _ in range(horizon + 1):
        nxt = []
        for js in layer:
            if all(s[:2] == g for s, g in zip(js, goal)):
                states = [js]
                while (prev := parent[states[-1]]) is not None:
                    states.append(prev)
                return states[::-1]
            moves = [[s] if s[:2] == g else [m for a in (0, 1, 2, WAIT) if inside((m := apply(s, a))[:2], shape)]
                     for s, g in zip(js, goal)]
            held = [s[:2] for s in js]
            for new in itertools.product(*moves):
                cells = [s[:2] for s in new]
                if new in parent or len(set(cells)) < len(cells):
                    continue
                entered = [(i, held.index(c)) for i, c in enumerate(cells) if c != held[i] and c in held]
                if any(not allow_following or cells[j] == held[i] for i, j in entered):
                    continue                              # a swap, or following when it is not allowed
                parent[new] = js
                nxt.append(new)
        layer = nxt
    return len(parent)


def action_between(a: Pose, b: Pose) -> int:
    """The action that takes pose ``a`` to ``b`` in one step (ValueError if none does)."""
    for act in (0, 1, 2, WAIT):
        if apply(a, act) == b:
            return act
    raise ValueError(f"no single action takes {a} to {b}")
