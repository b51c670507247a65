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
- :func:`coverage`: both planners from every situation a real grid can present.
- :func:`expected_after`: the real (cell, direction) one action should lead to.

States are rows of :func:`hsp_lib.rl.gridworld.start_states`; virtual states are ``(x, y, dir)``.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import torch

from ..rl import gridworld as gw
from ..rl import zones

PLANNERS = ("greedy", "repair")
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
    gx, gy = gw.goal_cell(room.size)
    dx, dy = room.states[:, 0] - gx, room.states[:, 1] - gy
    for _ in range((-k) % 4):
        dx, dy = -dy, dx
    rx, ry = target_cell[0] + dx, target_cell[1] + dy
    return (rx >= 0) & (rx < cols) & (ry >= 0) & (ry < rows)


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
    greedy, reached = greedy_plan(room, q, s0)
    passed = path_states(room, s0, greedy[:-1])
    valid = reached and len(set(passed)) == len(passed) and bool(inside[passed[1:]].all())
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


def plan_from(room: Room, q: np.ndarray, vstate, k: int = 0, target_cell=None, shape=None,
              planner: str = "repair") -> Plan:
    """:func:`search` from the virtual state ``vstate`` seen through rotation ``k``, kept on a real grid
    of ``shape`` with the target on ``target_cell`` (both None: the virtual room only)."""
    inside = (np.ones(len(room.states), bool) if shape is None
              else inside_mask(room, k, target_cell, shape))
    return search(room, q, room.index(vstate), inside, planner)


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


def expected_after(room: Room, vstate, a: int, k: int, target_cell) -> tuple[int, int, int]:
    """The real (cell x, cell y, direction) the robot should reach by action ``a`` from ``vstate``."""
    s = room.index(vstate)
    if room.goal[s, a]:
        return int(target_cell[0]), int(target_cell[1]), (int(vstate[2]) - k) % 4
    return zones.to_real(room.size, room.state(int(room.nxt[s, a])), k, target_cell)
