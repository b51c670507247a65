"""The live run's path planner (Section 5.4, Figure 28): pure functions of the Q-values and the grid.

The trained network is queried once for the Q-values of every state of the virtual room
(:func:`q_values`); everything else is a function of those values, the room's dynamics
(:class:`Room`) and the real grid seen through the zone rotation of :mod:`hsp_lib.rl.zones`:

- :func:`greedy_plan`: argmax Q at every step, as the paper describes.
- :func:`inside_mask`: which virtual states lie on a plot of the real grid (the virtual 14 x 14 room
  is larger than the arena's 7 x 5 plots, so a plan fine in the virtual room can leave the floor).
- :func:`search`: the greedy plan where it is valid (reaches the goal, no state visited twice, never
  off the real grid), otherwise a depth-first search in the network's Q order that skips revisits
  and off-grid states (``planner = "repair"``).
- :func:`blocked_mask`: which virtual states lie on a plot the camera found a box on (the zone
  rotation maps the boxes with the rest of the real grid).
- :func:`guarded`: the plan for a floor with boxes (``planner = "guarded"``): the greedy plan when
  it is valid on the free plots (reaches the goal, no revisit, never off the grid, never onto a
  blocked plot), otherwise at every step the action the network prefers among those that keep a
  shortest path over the free plots (:func:`bfs_steps`, the BFS optimum that knows the walls). It
  reaches the goal exactly when the free plots connect the robot to it, and never enters a blocked
  plot whatever the network says. ``repair`` also keeps off blocked plots; ``greedy`` is refused
  when any plot is blocked.
- :func:`other_frames`: with boxes, the way round them can leave the zone's quadrant, which the
  virtual room (the goal in its corner) does not hold; the other quarter-turns whose virtual room
  holds the robot are tried next, and last :func:`grid_plan`, a BFS over the free plots of the real
  grid itself (``k`` = :data:`GRID`), which reaches the target whenever the free plots connect the
  robot to it.
- :func:`coverage`: both planners from every situation a real grid can present.
- :func:`expected_after`: the real (cell, direction) one action should lead to (:func:`grid_after`
  on the real grid).

Where the preferences come from is pluggable (:class:`QSource`): :class:`EmptyRoomNetwork` wraps the
empty-room network (it never sees the boxes; the guard does); a network trained with obstacles
implements the same ``q_values(room, walls)`` and is given the virtual room's blocked cells.

States are rows of :func:`hsp_lib.rl.gridworld.start_states`; virtual states are ``(x, y, dir)``.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Protocol, runtime_checkable

import numpy as np
import torch

from ..rl import gridworld as gw
from ..rl import zones

PLANNERS = ("greedy", "repair", "guarded")
GRID = -1
"""The ``k`` of a plan made on the real grid (:func:`grid_plan`), not in a rotated virtual room."""
DIR_VEC = ((1, 0), (0, 1), (-1, 0), (0, -1))          # directions 0 right, 1 down, 2 left, 3 up
ACTION_NAMES = {0: "turn_left", 1: "turn_right", 2: "forward"}      # minigrid's left, right, forward


@dataclass(frozen=True, eq=False)
class Room:
    """The virtual room's deterministic dynamics: its states, next-state and reaches-goal tables."""
    size: int
    states: np.ndarray               # (N, 3) of (x, y, dir)
    nxt: np.ndarray                  # (N, 3) next state index per action (-1 into the goal)
    goal: np.ndarray                 # (N, 3) whether the action enters the goal

    @staticmethod
    @lru_cache(maxsize=4)
    def of(size: int) -> Room:
        nxt, goal = gw.transition_table(size)
        return Room(size, gw.start_states(size), nxt, goal)

    def index(self, vstate) -> int:
        """Row of the virtual state ``(x, y, dir)``."""
        return int(gw.state_index(self.size, np.array([vstate]))[0])

    def state(self, s: int) -> tuple[int, int, int]:
        x, y, d = (int(v) for v in self.states[s])
        return x, y, d


@dataclass(frozen=True)
class Plan:
    """A planner's answer from one state."""
    actions: list[int]
    reached: bool                    # the actions end by entering the goal
    repaired: bool                   # the search replaced an invalid greedy plan
    greedy_valid: bool               # the greedy plan reaches the goal without a revisit and stays on the grid


def check_planner(planner: str) -> str:
    if planner not in PLANNERS:
        raise ValueError(f"planner must be one of {PLANNERS}, got {planner!r}")
    return planner


def q_values(net, room: Room) -> np.ndarray:
    """Q-values of every state of ``room``: one forward pass of the network (780 states, about 2 ms)."""
    with torch.no_grad():
        return net.q_states(torch.from_numpy(room.states)).numpy()


@runtime_checkable
class QSource(Protocol):
    """Where a plan's action preferences come from: Q-values (N, 3) for every state of ``room``, given
    ``walls`` (bool ``[x, y]`` of the virtual room's cells: off the real grid or blocked by a box)."""

    def q_values(self, room: Room, walls: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class EmptyRoomNetwork:
    """The empty-room network as a :class:`QSource`: the same Q-values whatever the walls (the
    planner's guard keeps its plans off blocked plots)."""
    net: Any

    def q_values(self, room: Room, walls: np.ndarray) -> np.ndarray:
        return q_values(self.net, room)


def as_source(net) -> QSource:
    """``net`` itself when it is a :class:`QSource`, else the empty-room network wrapped."""
    return net if isinstance(net, QSource) else EmptyRoomNetwork(net)


def greedy_plan(room: Room, q: np.ndarray, s0: int, max_steps: int = gw.MAX_STEPS) -> tuple[list[int], bool]:
    """Argmax Q from ``s0`` until the goal or ``max_steps``: (actions, reaches the goal)."""
    actions: list[int] = []
    s = s0
    while len(actions) < max_steps:
        a = int(np.argmax(q[s]))
        actions.append(a)
        if room.goal[s, a]:
            return actions, True
        s = int(room.nxt[s, a])
    return actions, False


def path_states(room: Room, s0: int, actions: list[int]) -> list[int]:
    """The states ``actions`` pass through from ``s0`` (``s0`` first), stopping where one enters the goal."""
    states, s = [s0], s0
    for a in actions:
        if room.goal[s, a]:
            break
        s = int(room.nxt[s, a])
        states.append(s)
    return states


def inside_mask(room: Room, k: int, target_cell, shape) -> np.ndarray:
    """Which states of ``room``, seen through the zone rotation ``k`` with the goal on ``target_cell``,
    lie on a plot of a real grid of ``shape`` (columns, rows)."""
    cols, rows = shape
    rx, ry = real_cells(room, k, target_cell)
    return (rx >= 0) & (rx < cols) & (ry >= 0) & (ry < rows)


def real_cells(room: Room, k: int, target_cell) -> tuple[np.ndarray, np.ndarray]:
    """The real (column, row) of every state of ``room`` seen through rotation ``k`` with the goal on
    ``target_cell``."""
    gx, gy = gw.goal_cell(room.size)
    dx, dy = room.states[:, 0] - gx, room.states[:, 1] - gy
    for _ in range((-k) % 4):
        dx, dy = -dy, dx
    return target_cell[0] + dx, target_cell[1] + dy


def blocked_mask(room: Room, k: int, target_cell, blocked) -> np.ndarray:
    """Which states of ``room``, seen through rotation ``k`` with the goal on ``target_cell``, lie on
    one of the real plots ``blocked`` ((column, row) pairs)."""
    rx, ry = real_cells(room, k, target_cell)
    cells = {(int(c), int(r)) for c, r in blocked}
    return np.fromiter(((int(x), int(y)) in cells for x, y in zip(rx, ry)), bool, len(rx))


def virtual_walls(room: Room, allowed: np.ndarray) -> np.ndarray:
    """Bool ``[x, y]`` of the virtual room: its outer wall and every interior cell none of whose
    states is allowed (off the real grid or blocked)."""
    walls = np.ones((room.size, room.size), bool)
    ok = room.states[allowed]
    walls[ok[:, 0], ok[:, 1]] = False
    g = gw.goal_cell(room.size)
    walls[g[0], g[1]] = False
    return walls


def bfs_steps(room: Room, allowed: np.ndarray) -> np.ndarray:
    """Fewest actions from each state to the goal moving only through ``allowed`` states (-1: the
    goal cannot be reached from it); the same arithmetic as :func:`hsp_lib.rl.rooms.optimal_steps`."""
    inf = np.iinfo(np.int64).max // 4
    nxt = np.where(allowed[np.maximum(room.nxt, 0)] & (room.nxt >= 0), room.nxt, -1)
    dist = np.full(len(nxt), inf, np.int64)
    while True:
        via = np.where(nxt >= 0, dist[np.maximum(nxt, 0)], inf) + 1
        via = np.where(room.goal, 1, via)
        new = np.where(allowed, np.minimum(dist, via.min(1)), inf)
        if (new == dist).all():
            break
        dist = new
    return np.where(dist >= inf, -1, dist)


def _greedy_valid(room: Room, q: np.ndarray, s0: int, allowed: np.ndarray) -> tuple[list[int], bool, bool]:
    greedy, reached = greedy_plan(room, q, s0)
    passed = path_states(room, s0, greedy[:-1])
    return greedy, reached, reached and len(set(passed)) == len(passed) and bool(allowed[passed[1:]].all())


def guarded(room: Room, q: np.ndarray, s0: int, allowed: np.ndarray) -> Plan:
    """The ``guarded`` plan from state ``s0`` over the ``allowed`` states (see the module docstring)."""
    greedy, reached, valid = _greedy_valid(room, q, s0, allowed)
    if valid:
        return Plan(greedy, True, False, True)
    dist = bfs_steps(room, allowed)
    if dist[s0] < 0:
        return Plan([], False, True, False)
    order = np.argsort(-q, axis=1, kind="stable")
    acts: list[int] = []
    s = s0
    while True:
        d = int(dist[s])
        for a in (int(x) for x in order[s]):
            if room.goal[s, a] and d == 1:
                return Plan(acts + [a], True, True, False)
            n = int(room.nxt[s, a])
            if n >= 0 and allowed[n] and dist[n] == d - 1:
                break
        else:                                # pragma: no cover - a state at distance d has a move to d - 1
            raise RuntimeError("internal: no shortest-path action from a reachable state")
        acts.append(a)
        s = n


def search(room: Room, q: np.ndarray, s0: int, inside: np.ndarray, planner: str = "repair") -> Plan:
    """Plan from state ``s0``.

    The greedy plan is valid if it reaches the goal without revisiting a state (a loop, or a bump
    into a virtual wall) and without leaving the real grid (``inside``). ``planner = "greedy"``
    returns it whatever it does. ``planner = "repair"`` returns it when valid; otherwise it keeps the
    greedy order but skips any action that would revisit a state of the path or leave the real grid,
    taking the next-best action by Q there and backing up when a state has none left (a depth-first
    search ordered by the network's Q-values). It reaches the goal whenever the real grid connects
    the robot to it."""
    check_planner(planner)
    if planner == "guarded":
        return guarded(room, q, s0, inside)
    greedy, reached, valid = _greedy_valid(room, q, s0, inside)
    if planner == "greedy" or valid:
        return Plan(greedy, reached, False, valid)
    order = np.argsort(-q, axis=1)
    path, on_path = [s0], {s0}
    acts: list[int] = []
    tried: dict[int, set[int]] = {}
    for _ in range(20 * len(room.states)):
        s = path[-1]
        a = next((int(x) for x in order[s] if int(x) not in tried.setdefault(s, set())), None)
        if a is None:                        # dead end: back up one state
            on_path.discard(path.pop())
            if not path:
                break
            acts.pop()
            continue
        tried[s].add(a)
        if room.goal[s, a]:
            return Plan(acts + [a], True, True, False)
        s2 = int(room.nxt[s, a])
        if s2 in on_path or not inside[s2]:
            continue
        path.append(s2)
        on_path.add(s2)
        acts.append(a)
    return Plan(acts, False, True, False)


def allowed_mask(room: Room, k: int = 0, target_cell=None, shape=None, blocked=()) -> np.ndarray:
    """The states a plan may pass through: on a real grid of ``shape`` with the target on
    ``target_cell`` (``shape`` None: the whole virtual room) and on none of the ``blocked`` plots."""
    ok = np.ones(len(room.states), bool) if shape is None else inside_mask(room, k, target_cell, shape)
    if len(blocked):
        if target_cell is None:
            raise ValueError("blocked plots need the target's plot to be mapped into the virtual room")
        ok &= ~blocked_mask(room, k, target_cell, blocked)
    return ok


def plan_from(room: Room, q: np.ndarray, vstate, k: int = 0, target_cell=None, shape=None,
              planner: str = "repair", blocked=()) -> Plan:
    """:func:`search` from the virtual state ``vstate`` seen through rotation ``k``, kept on a real grid
    of ``shape`` with the target on ``target_cell`` (both None: the virtual room only) and off the
    ``blocked`` plots ((column, row) pairs; ``planner = "greedy"`` is refused when there are any)."""
    check_planner(planner)
    if len(blocked) and planner == "greedy":
        raise ValueError(f"planner 'greedy' ignores the {len(blocked)} blocked plot(s) the camera found and can drive "
                         "into a box; use 'guarded' or 'repair'")
    return search(room, q, room.index(vstate), allowed_mask(room, k, target_cell, shape, blocked), planner)


def coverage(room: Room, q: np.ndarray, shape) -> dict:
    """Both planners from every situation a real grid of ``shape`` (columns, rows) can present: every
    target plot, every other robot plot, every direction."""
    cols, rows = shape
    masks: dict[tuple, np.ndarray] = {}
    n, greedy_ok, repair_ok, lengths = 0, 0, 0, []
    for tc in np.ndindex(cols, rows):
        for rc in np.ndindex(cols, rows):
            if rc == tc:
                continue
            for d in range(4):
                m = zones.to_virtual(room.size, rc, d, tc)
                key = (m["k"], tc)
                if key not in masks:
                    masks[key] = inside_mask(room, m["k"], tc, shape)
                p = search(room, q, room.index(m["state"]), masks[key], "repair")
                n += 1
                greedy_ok += int(p.greedy_valid)
                repair_ok += int(p.reached)
                lengths.append(len(p.actions))
    return {"situations": n, "greedy_valid": greedy_ok, "repair_reaches": repair_ok,
            "mean_plan_length": float(np.mean(lengths)) if lengths else 0.0}


def frame_mapping(size: int, cell, direction: int, goal, k: int) -> dict | None:
    """The real (cell, direction) as a state of the virtual room seen through quarter-turn ``k`` (as
    :func:`hsp_lib.rl.zones.to_virtual` returns it, with that ``k``), or None when that room does not
    hold the robot (it lies outside the quadrant ``k`` brings to the goal's upper left)."""
    z = zones.to_virtual(size, cell, direction, goal)
    vx, vy = zones.rotate(cell[0] - goal[0], cell[1] - goal[1], k)
    gx, gy = gw.goal_cell(size)
    if vx > 0 or vy > 0 or gx + vx < 1 or gy + vy < 1:
        return None
    return {"zone": z["zone"], "k": k, "state": (gx + vx, gy + vy, (direction + k) % 4)}


def other_frames(size: int, cell, direction: int, goal) -> list[dict]:
    """The mappings through every quarter-turn other than the zone's whose virtual room holds the robot."""
    own = zones.to_virtual(size, cell, direction, goal)["k"]
    return [m for k in range(4) if k != own and (m := frame_mapping(size, cell, direction, goal, k)) is not None]


def grid_after(cell, direction: int, a: int) -> tuple[int, int, int]:
    """The real (cell x, cell y, direction) action ``a`` leads to on the real grid."""
    if a == 2:
        return int(cell[0]) + DIR_VEC[direction][0], int(cell[1]) + DIR_VEC[direction][1], int(direction)
    return int(cell[0]), int(cell[1]), (int(direction) + (1 if a == 1 else -1)) % 4


def grid_plan(shape, blocked, cell, direction: int, goal) -> list[int] | None:
    """The fewest actions from the real (cell, direction) onto ``goal`` over the free plots of a real
    grid of ``shape`` (a BFS over (cell, direction); forward first among equals), or None when the
    free plots do not connect them."""
    cols, rows = shape
    bad = {(int(c), int(r)) for c, r in blocked}
    start = (int(cell[0]), int(cell[1]), int(direction))
    back: dict[tuple, tuple | None] = {start: None}
    frontier = [start]
    while frontier:
        nxt = []
        for st in frontier:
            for a in (2, 0, 1):
                s2 = grid_after(st[:2], st[2], a)
                if s2 in back or not (0 <= s2[0] < cols and 0 <= s2[1] < rows) or s2[:2] in bad:
                    continue
                back[s2] = (st, a)
                if s2[:2] == (int(goal[0]), int(goal[1])):
                    acts = []
                    cur: tuple = s2
                    while back[cur] is not None:
                        cur, act = back[cur]          # type: ignore[misc]
                        acts.append(act)
                    return acts[::-1]
                nxt.append(s2)
        frontier = nxt
    return None


def expected_after(room: Room, vstate, a: int, k: int, target_cell) -> tuple[int, int, int]:
    """The real (cell x, cell y, direction) the robot should reach by action ``a`` from ``vstate``."""
    s = room.index(vstate)
    if room.goal[s, a]:
        return int(target_cell[0]), int(target_cell[1]), (int(vstate[2]) - k) % 4
    return zones.to_real(room.size, room.state(int(room.nxt[s, a])), k, target_cell)
