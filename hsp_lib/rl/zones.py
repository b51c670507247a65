"""Goal anywhere: the zone mapping of Section 5.4 (Figures 26-27).

The agent was trained with the goal in the bottom-right corner, so it only knows how to approach a
goal that lies right of and below it. A real (robot cell, robot direction, goal cell) is brought into
that frame by rotating the world by a quarter-turn count ``k`` chosen from the *zone*, the quadrant
of the robot relative to the goal. Coordinates are image/grid ones (x right, y down); directions
0 right, 1 down, 2 left, 3 up; a rotation by one quarter-turn clockwise maps ``(dx, dy)`` to
``(-dy, dx)`` and direction ``d`` to ``d + 1``.

========  ==========================  =====  ===========================
zone      robot relative to the goal  k      virtual offset from the goal
========  ==========================  =====  ===========================
1         left/above  (dx<=0, dy<=0)  0      ( dx,  dy)
2         right/above (dx>0,  dy<=0)  3      ( dy, -dx)
3         right/below (dx>0,  dy>0)   2      (-dx, -dy)
4         left/below  (dx<=0, dy>0)   1      (-dy,  dx)
========  ==========================  =====  ===========================

The virtual agent is at ``goal_virtual + offset`` facing ``(d + k) % 4``. The actions turn left,
turn right and forward mean the same in every rotated frame, so the virtual plan is executed by the
real robot unchanged. (The paper's Figure 27 prints a table of the same kind for 8x8, with offsets
from 6 = the 8x8 goal coordinate; its zone numbering and direction columns are partly illegible in
the available text, so the kit derives the mapping from the rotation and verifies it exhaustively.)
"""
from __future__ import annotations

import numpy as np
from minigrid.core.grid import Grid
from minigrid.core.world_object import Goal
from minigrid.envs.empty import EmptyEnv

from . import gridworld as gw

ZONE_K = {1: 0, 2: 3, 3: 2, 4: 1}


def zone_of(dx: int, dy: int) -> int:
    if dx <= 0 and dy <= 0:
        return 1
    if dx > 0 and dy <= 0:
        return 2
    if dx > 0:
        return 3
    return 4


def rotate(dx: int, dy: int, k: int) -> tuple[int, int]:
    for _ in range(k % 4):
        dx, dy = -dy, dx
    return dx, dy


def to_virtual(size: int, robot: tuple[int, int], direction: int, goal: tuple[int, int]) -> dict:
    """Map a real state to the virtual one (goal at the bottom-right corner of a ``size`` grid).

    Returns ``zone``, ``k`` and ``state`` = virtual ``(x, y, dir)``; raises ValueError if the robot is
    on the goal, the direction is not 0..3, or the offset does not fit the virtual grid.
    """
    size = gw.check_size(size)
    if direction not in (0, 1, 2, 3):
        raise ValueError(f"direction {direction!r} out of range: must be 0..3")
    dx, dy = robot[0] - goal[0], robot[1] - goal[1]
    if dx == 0 and dy == 0:
        raise ValueError(f"robot cell {tuple(robot)} is the goal cell")
    z = zone_of(dx, dy)
    k = ZONE_K[z]
    vx, vy = rotate(dx, dy, k)
    gx, gy = gw.goal_cell(size)
    state = (gx + vx, gy + vy, (direction + k) % 4)
    if not (1 <= state[0] and 1 <= state[1]):
        raise ValueError(f"robot {tuple(robot)} is {abs(dx)}x{abs(dy)} cells from the goal: more than the "
                         f"{size - 2}x{size - 2} virtual grid holds")
    return {"zone": z, "k": k, "state": state}


def to_real(size: int, virtual_state: tuple[int, int, int], k: int, goal: tuple[int, int]) -> tuple[int, int, int]:
    """Inverse of :func:`to_virtual`: the real ``(x, y, dir)`` of a virtual state."""
    gx, gy = gw.goal_cell(size)
    dx, dy = rotate(virtual_state[0] - gx, virtual_state[1] - gy, -k)
    return goal[0] + dx, goal[1] + dy, (virtual_state[2] - k) % 4


# ----------------------------------------------------------------------------- exhaustive check
class GoalAnywhereEnv(EmptyEnv):
    """minigrid's empty room with the goal placed at ``goal`` (the "real" world of the check)."""

    def __init__(self, size: int, goal: tuple[int, int]):
        self.goal_pos = tuple(goal)
        super().__init__(size=size, agent_start_pos=(1, 1), max_steps=gw.MAX_STEPS)

    def _gen_grid(self, width, height):
        self.grid = Grid(width, height)
        self.grid.wall_rect(0, 0, width, height)
        self.put_obj(Goal(), *self.goal_pos)
        self.agent_pos, self.agent_dir = ((1, 1) if self.goal_pos != (1, 1) else (2, 1)), 0  # moved by place()
        self.mission = "get to the green goal square"

    def gen_obs(self):  # only positions matter here; skip minigrid's image encoding
        return {}

    def place(self, x: int, y: int, d: int) -> None:
        """Start a new episode at ``(x, y, d)``; the grid is unchanged by moves in an empty room."""
        self.agent_pos, self.agent_dir, self.step_count = (x, y), d, 0


def virtual_plans(size: int, action_table: np.ndarray) -> list[list[int]]:
    """The greedy plan (action list) from every virtual start state, rolled out on the numpy twin."""
    nxt, goal = gw.transition_table(size)
    plans = []
    for i in range(len(nxt)):
        plan: list[int] = []
        s = i
        while len(plan) < gw.MAX_STEPS:
            a = int(action_table[s])
            plan.append(a)
            if goal[s, a]:
                break
            s = int(nxt[s, a])
        plans.append(plan)
    return plans


def verify(size: int, action_table: np.ndarray, goals: list[tuple[int, int]] | None = None) -> dict:
    """For every goal cell and every robot state around it, map to the virtual frame, take the
    virtual plan and execute it in a real minigrid room with the goal there. Counts arrivals."""
    size = gw.check_size(size)
    plans = virtual_plans(size, action_table)
    cells = [(x, y) for x in range(1, size - 1) for y in range(1, size - 1)]
    goals = cells if goals is None else [(int(g[0]), int(g[1])) for g in goals]
    arrived = total = 0
    per_zone = {z: [0, 0] for z in ZONE_K}
    for goal in goals:
        env = GoalAnywhereEnv(size, goal)
        env.reset(seed=0)
        for x, y in cells:
            if (x, y) == goal:
                continue
            for d in range(4):
                m = to_virtual(size, (x, y), d, goal)
                plan = plans[int(gw.state_index(size, np.array([m["state"]]))[0])]
                env.place(x, y, d)
                ok = False
                for a in plan:
                    _, _, term, trunc, _ = env.step(a)
                    if term or trunc:
                        ok = bool(term)
                        break
                arrived += ok
                total += 1
                per_zone[m["zone"]][0] += ok
                per_zone[m["zone"]][1] += 1
    return {"conditions": total, "arrived": arrived, "goals": len(goals),
            "per_zone": {str(z): {"arrived": a, "conditions": n} for z, (a, n) in per_zone.items()}}
