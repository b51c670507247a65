"""Planning several robots on one grid: the network's path for each robot, conflict-based search where paths meet.

Each robot has its own target cell on a real grid of ``shape`` (columns, rows; cells ``(x, y)`` with
``0 <= x < cols``, ``0 <= y < rows``, directions as in :mod:`hsp_lib.rl.zones`: 0 right, 1 down,
2 left, 3 up). Time runs in steps; in one step every robot does one of turn left (0), turn right
(1), forward (2) or :data:`WAIT` (3). Turning and waiting keep the robot on its cell.

What a plan guarantees (:class:`FleetPlan`; ``tests/test_fleet_plan.py`` checks it with its own
simulation of every step):

- no two robots on one cell at one step (vertex conflict);
- no two robots swapping cells in one step (edge conflict);
- unless ``allow_following``, no robot entering a cell that another robot occupied at the step
  before (a following conflict: on the floor two robots do not start and stop at exactly the same
  moment, so the one behind could touch the one leaving); this also rules out every swap, and it
  makes a missed move safe: a robot that stays on its cell instead of moving is run into by nobody;
- a robot's plan ends when it enters its target (as an episode of the grid world does); from then
  on it stays there, heading unchanged, and its cell is blocked for the others for good. A robot
  is never sent aside once it has arrived: the search may instead make it arrive later (wait or
  go round) so that another robot can pass first. A robot whose pose is already on its target is
  arrived from step 0 and never moves;
- every robot arrives within ``horizon`` steps; forward is never planned into the edge of the grid.

Where the paths come from. Each robot's *preferred* path is the single-robot planner's
(:func:`hsp_lib.robot.planner.plan_from`, ``planner = "repair"`` by default, as the live run): the
trained network's greedy path through the zone mapping of :mod:`hsp_lib.rl.zones` when it is valid
(``source = "network"``), else the network's Q-ordered repair (``"repair"``). The grid must fit the
network's virtual room (at most ``size - 2`` cells each way). Where that path is longer than the
horizon or crosses a robot already parked on its target, a shortest path on the real grid around
the parked robots is the fallback (``"bfs"``; the space-time search below without constraints).
When the preferred paths conflict, the robot that gives way is replanned by a space-time A* (the
breadth-first distance to its target as an exact heuristic, waiting allowed) that prefers, among
the shortest paths allowed, those stepping on fewest cells the other robots' current paths hold,
then the network's ranking of the actions (:meth:`FleetPlanner.ranking`: the 3 actions by Q-value
in that robot's zone frame; a wait counts as the best action); ``"search"``.

Why conflict-based search (CBS) and not prioritised planning. Prioritised planning (plan robots one
after another, each around the reservations of those before) is cheap but incomplete: a robot
planned early can park on, or pass through at the wrong time, the only way another robot has, and
no order may work. It also cannot tell "no plan exists" from "this order failed", and the executor
must know which it is. CBS keeps every robot's own path (the network's) until it actually meets
another, and resolves the earliest conflict by branching on which of the two robots must avoid the
contested cell (or move) at that step; each branch replans one robot only. Within a bounded
horizon the tree of constraints is finite and each split keeps every conflict-free plan in one of
its branches, so an exhausted tree proves that no plan within the horizon exists (:class:`GaveUp`
with ``exhausted``). Two refinements: a robot that meets another on the other's target after it
has arrived is kept off that cell for good in its branch (the other branch: the other arrives
later), one node where point constraints would need one per step; and when the node budget
(``max_nodes``) is spent on an instance small enough (``joint_limit`` joint poses, a few cells:
a narrow corridor, where the ways to time two robots' waits multiply with the horizon), an exact
breadth-first search over the joint poses decides it (``"joint"``, or a proof of no plan). Running
out of the budget otherwise is reported as such (``exhausted`` False), never as a proof. Measured
with the committed networks on random instances of four robots: on 14 x 14 cells at most 10 nodes,
on the arena's 7 x 5 up to about 600 (a second or so in Python).

The executor's contract (what the live code does with the answer). A :class:`FleetPlan` is run in
lockstep: for step ``t`` every robot is sent ``plan.step(t)[robot]`` (nothing for :data:`WAIT`),
and step ``t + 1`` starts only once every robot has settled and its pose been measured. A robot
found elsewhere than ``plan.at(robot, t + 1)`` makes the executor call :meth:`FleetPlanner.replan`
with the fresh poses of all robots (the replanning hook; it keeps the rest of the plan when every
pose is where the plan says). A :class:`GaveUp` (from the first plan or any replan) means: stop
every robot at once and end the run; it names the robots whose conflicts could not be resolved.
"""
from __future__ import annotations

import heapq
import itertools
from dataclasses import dataclass, field

import numpy as np

from ..rl import zones
from . import planner
from .fleet_grid import WAIT, Cell, Conflict, Pose, action_between, apply, distances, first_conflict, inside, joint_search
from .planner import Room

__all__ = ["SOURCES", "STEP_NAMES", "WAIT", "FleetPlan", "FleetPlanner", "GaveUp", "RobotPlan", "check_fleet", "first_conflict"]

STEP_NAMES = {**planner.ACTION_NAMES, WAIT: "wait"}
SOURCES = ("network", "repair", "bfs", "search", "joint", "arrived")
"""Where a robot's plan came from: the network's greedy path, the network's Q-ordered repair, the
BFS fallback, the space-time search (it had to give way), the exact joint search of a small
instance, or nothing to do (already on its target)."""

# ----------------------------------------------------------------------------- results
@dataclass(frozen=True)
class RobotPlan:
    """One robot's part of a :class:`FleetPlan`: its poses at steps 0..arrival and the steps between."""
    robot: int
    states: tuple[Pose, ...]         # pose at step 0, 1, ..., arrival (the last on the target)
    actions: tuple[int, ...]         # len(states) - 1 steps: 0 left, 1 right, 2 forward, 3 wait
    source: str                      # one of SOURCES

    @property
    def arrival(self) -> int:
        """The step at which the robot is on its target (0: it starts there)."""
        return len(self.actions)

    def at(self, t: int) -> Pose:
        return self.states[min(t, len(self.states) - 1)]

    def action(self, t: int) -> int:
        return self.actions[t] if t < len(self.actions) else WAIT


@dataclass(frozen=True)
class FleetPlan:
    """A conflict-free plan: every robot's steps until it is on its target (see the module doc)."""
    robots: dict[int, RobotPlan]
    targets: dict[int, Cell]
    horizon: int
    nodes: int = 1                   # constraint-tree nodes the search expanded

    @property
    def makespan(self) -> int:
        """Steps until the last robot is on its target."""
        return max((p.arrival for p in self.robots.values()), default=0)

    def step(self, t: int) -> dict[int, int]:
        """What every robot does in step ``t`` (:data:`WAIT` once it has arrived)."""
        return {r: p.action(t) for r, p in self.robots.items()}

    def at(self, robot: int, t: int) -> Pose:
        """Where ``robot`` is after ``t`` steps."""
        return self.robots[robot].at(t)

    def after(self, t: int) -> FleetPlan:
        """The rest of this plan from step ``t`` on (itself conflict-free)."""
        rest = {r: RobotPlan(r, p.states[min(t, p.arrival):], p.actions[t:], p.source if t < p.arrival else "arrived")
                for r, p in self.robots.items()}
        return FleetPlan(rest, self.targets, self.horizon, 0)


@dataclass(frozen=True)
class GaveUp:
    """No plan: ``robots`` are the ones whose paths could not be made conflict-free (or the robot
    that cannot reach its target at all); ``exhausted`` True means it is proven that no plan within
    the horizon exists, False that the node budget ran out first. The executor stops every robot."""
    robots: tuple[int, ...]
    reason: str
    exhausted: bool
    nodes: int = 0

    def __str__(self) -> str:
        return f"gave up (robots {', '.join(map(str, self.robots))}): {self.reason}"


# ----------------------------------------------------------------------------- validation
def _int(v, what: str) -> int:
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)):
        raise ValueError(f"{what} {v!r} is not an integer")
    return int(v)


def check_shape(shape) -> tuple[int, int]:
    try:
        cols, rows = shape
    except (TypeError, ValueError):
        raise ValueError(f"grid shape {shape!r} is not (columns, rows)") from None
    cols, rows = _int(cols, "grid shape: columns"), _int(rows, "grid shape: rows")
    if cols < 1 or rows < 1:
        raise ValueError(f"grid shape {(cols, rows)} must have at least one column and one row")
    return cols, rows


def check_fleet(shape, poses: dict, targets: dict) -> tuple[dict[int, Pose], dict[int, Cell]]:
    """Validate the robots' poses and targets; a ValueError names the robot and the field."""
    if not isinstance(poses, dict) or not isinstance(targets, dict):
        raise ValueError("poses and targets must be dicts keyed by robot id")
    if not poses:
        raise ValueError("no robots: poses is empty")
    if set(poses) != set(targets):
        missing = sorted(set(poses) - set(targets), key=str)
        extra = sorted(set(targets) - set(poses), key=str)
        raise ValueError(f"robot(s) {missing} have a pose but no target" if missing
                         else f"robot(s) {extra} have a target but no pose")
    ps: dict[int, Pose] = {}
    ts: dict[int, Cell] = {}
    for r in poses:
        rid = _int(r, "robot id")
        try:
            x, y, d = poses[r]
        except (TypeError, ValueError):
            raise ValueError(f"robot {rid}: pose {poses[r]!r} is not (x, y, direction)") from None
        x, y, d = (_int(v, f"robot {rid}: pose {w}") for v, w in ((x, "x"), (y, "y"), (d, "direction")))
        if not 0 <= d <= 3:
            raise ValueError(f"robot {rid}: pose direction {d} out of range: must be 0..3 (right, down, left, up)")
        if not inside((x, y), shape):
            raise ValueError(f"robot {rid}: pose cell {(x, y)} is outside the {shape[0]}x{shape[1]} grid")
        try:
            tx, ty = targets[r]
        except (TypeError, ValueError):
            raise ValueError(f"robot {rid}: target {targets[r]!r} is not a cell (x, y)") from None
        tx, ty = _int(tx, f"robot {rid}: target x"), _int(ty, f"robot {rid}: target y")
        if not inside((tx, ty), shape):
            raise ValueError(f"robot {rid}: target cell {(tx, ty)} is outside the {shape[0]}x{shape[1]} grid")
        for other, op in ps.items():
            if op[:2] == (x, y):
                raise ValueError(f"robots {other} and {rid} both start on cell {(x, y)}")
            if ts[other] == (tx, ty):
                raise ValueError(f"robots {other} and {rid} have the same target cell {(tx, ty)}")
        ps[rid], ts[rid] = (x, y, d), (tx, ty)
    return ps, ts


# ----------------------------------------------------------------------------- the planner
@dataclass
class _Node:
    constraints: dict[int, frozenset]
    paths: dict[int, tuple[Pose, ...]]
    acts: dict[int, tuple[int, ...]]
    sources: dict[int, str]
    conflict: Conflict | None
    cost: tuple[int, int] = field(init=False)

    def __post_init__(self):
        """Best first: fewest steps in all (sum of arrivals), then a node without conflict."""
        self.cost = (sum(len(a) for a in self.acts.values()), int(self.conflict is not None))


class FleetPlanner:
    """Plans a fleet on a real grid of ``shape`` from the Q-values ``q`` of the network trained in
    ``room`` (see the module doc). ``horizon``: steps every robot must arrive within;
    ``max_nodes``: constraint-tree nodes expanded before the exact joint search of small instances
    (at most ``joint_limit`` joint poses, ``(4 x cells) ** robots``: 2 robots on up to 7x7 cells,
    3 on up to 3x3; see :meth:`_joint`) or giving up; ``planner_name``: the single-robot planner giving each robot's preferred path (one of
    :data:`hsp_lib.robot.planner.PLANNERS`); ``allow_following``: see the module doc."""

    def __init__(self, room: Room, q: np.ndarray, shape, horizon: int = 60, max_nodes: int = 2000,
                 planner_name: str = "repair", allow_following: bool = False, joint_limit: int = 50_000):
        self.room, self.q = room, np.asarray(q)
        if self.q.shape != (len(room.states), 3):
            raise ValueError(f"Q-values of shape {self.q.shape} do not fit the {room.size}x{room.size} room "
                             f"({len(room.states)} states x 3 actions)")
        self.shape = check_shape(shape)
        if max(self.shape) > room.size - 2:
            raise ValueError(f"grid shape {self.shape} does not fit the network's {room.size}x{room.size} room: the zone "
                             f"mapping reaches at most {room.size - 2} cells in each direction")
        self.horizon = _int(horizon, "horizon")
        self.max_nodes = _int(max_nodes, "max_nodes")
        if self.horizon < 1 or self.max_nodes < 1:
            raise ValueError(f"horizon {self.horizon} and max_nodes {self.max_nodes} must be positive")
        self.planner_name = planner.check_planner(planner_name)
        self.allow_following = bool(allow_following)
        self.joint_limit = _int(joint_limit, "joint_limit")
        self._order = np.argsort(-self.q, axis=1, kind="stable")
        self._rank_cache: dict[Cell, np.ndarray] = {}
        self._dist_cache: dict[tuple, dict[Pose, int]] = {}

    @classmethod
    def from_network(cls, net, size: int, shape, **kw) -> FleetPlanner:
        """The planner of a trained Q-network (one forward pass over the ``size`` room's states)."""
        room = Room.of(size)
        return cls(room, planner.q_values(net, room), shape, **kw)

    # ------------------------------------------------------------------- the network's preferences
    def ranking(self, pose: Pose, target: Cell) -> tuple[int, int, int]:
        """The 3 actions from ``pose`` best first by the network's Q-values, seen through the zone
        mapping with the goal on ``target`` (the network's own tie order: lowest action first)."""
        m = zones.to_virtual(self.room.size, pose[:2], pose[2], target)
        a, b, c = (int(v) for v in self._order[self.room.index(m["state"])])
        return a, b, c

    def _ranks(self, target: Cell) -> np.ndarray:
        """rank[x, y, d, a]: position of action ``a`` in :meth:`ranking` (0 best); 0 on the target."""
        if target not in self._rank_cache:
            r = np.zeros((*self.shape, 4, 3), np.int64)
            for x, y, d in itertools.product(range(self.shape[0]), range(self.shape[1]), range(4)):
                if (x, y) != target:
                    for i, a in enumerate(self.ranking((x, y, d), target)):
                        r[x, y, d, a] = i
            self._rank_cache[target] = r
        return self._rank_cache[target]

    def preferred(self, pose: Pose, target: Cell, blocked: frozenset = frozenset()) -> tuple[tuple[int, ...], str]:
        """One robot's preferred actions to its target ignoring the other robots: the single-robot
        planner's (``network`` where greedy was valid, else ``repair``), or the shortest-path fallback
        (``bfs``) when that is longer than the horizon or enters a ``blocked`` cell (a robot parked on
        its target); ``((), "arrived")`` on the target. Raises
        ValueError when the target cannot be reached within the horizon at all."""
        if pose[:2] == target:
            return (), "arrived"
        m = zones.to_virtual(self.room.size, pose[:2], pose[2], target)
        p = planner.plan_from(self.room, self.q, m["state"], m["k"], target, self.shape, self.planner_name)
        if p.reached and len(p.actions) <= self.horizon and self._walk(pose, p.actions, target, blocked) is not None:
            return tuple(p.actions), "repair" if p.repaired else "network"
        path = self._astar(pose, target, blocked, frozenset(), {}, self._ranks(target))
        if path is None:
            raise ValueError(f"target {target} cannot be reached from {pose} within {self.horizon} steps")
        return path[1], "bfs"

    def _walk(self, pose: Pose, actions, target: Cell, blocked: frozenset) -> tuple[Pose, ...] | None:
        """The poses ``actions`` pass through, or None if one leaves the grid, enters a blocked cell or
        the path does not end by entering ``target`` (and only then)."""
        states = [pose]
        for i, a in enumerate(actions):
            s = apply(states[-1], a)
            c = (s[0], s[1])
            if not inside(c, self.shape) or c in blocked or (c == target) != (i == len(actions) - 1):
                return None
            states.append(s)
        return tuple(states)

    # ------------------------------------------------------------------- the space-time search
    def _astar(self, pose: Pose, target: Cell, blocked: frozenset, cons: frozenset, others: dict,
               ranks: np.ndarray | None = None) -> tuple[tuple[Pose, ...], tuple[int, ...]] | None:
        """Shortest path in space and time from ``pose`` (step 0) to entering ``target`` within the
        horizon, avoiding ``blocked`` cells and the constraints ``cons`` (``("v", cell, t)``: not on the
        cell at step t; ``("e", (from, to), t)``: not that move in step t). Among the shortest, fewest
        steps onto cells of ``others`` (cell -> (steps, step from which it is held for good or None)),
        then the network's preference (the sum of the actions' ``ranks``; a wait counts as the best
        action, so a robot that must give way waits rather than turning to and fro). None: no such path."""
        if ("v", pose[:2], 0) in cons:
            return None
        if pose[:2] == target:
            return None if any(k[0] == "v" and k[1] == target for k in cons) else ((pose,), ())
        dist = self._dist(target, blocked)
        if pose not in dist:
            return None
        last_on_target = max((k[2] for k in cons if k[0] == "v" and k[1] == target), default=-1)

        def busy(c: Cell, t: int) -> int:
            o = others.get(c)
            return 0 if o is None else int(t in o[0] or (o[1] is not None and t >= o[1]))

        tie = itertools.count()
        heap = [(dist[pose], 0, 0, next(tie), pose, 0)]
        best: dict[tuple[Pose, int], tuple[int, int]] = {(pose, 0): (0, 0)}
        parent: dict[tuple[Pose, int], tuple[tuple[Pose, int], int]] = {}
        closed: set[tuple[Pose, int]] = set()
        while heap:
            _, n_busy, n_rank, _, s, t = heapq.heappop(heap)
            if (s, t) in closed or best[(s, t)] != (n_busy, n_rank):
                continue
            closed.add((s, t))
            if t >= self.horizon:
                continue
            for a in (2, 0, 1, WAIT):
                s2 = apply(s, a)
                c, c0 = (s2[0], s2[1]), (s[0], s[1])
                if not inside(c, self.shape) or c in blocked or ("v", c, t + 1) in cons or ("e", (c0, c), t) in cons:
                    continue
                if c == target:
                    if t + 1 <= last_on_target:
                        continue
                    acts, node = [a], (s, t)
                    while node in parent:
                        node, act = parent[node]
                        acts.append(act)
                    acts.reverse()
                    walked = [pose]
                    for b in acts:
                        walked.append(apply(walked[-1], b))
                    return tuple(walked), tuple(acts)
                if s2 not in dist or t + 1 + dist[s2] > self.horizon or (s2, t + 1) in closed:
                    continue                              # cannot arrive in time from there, or done
                key = (n_busy + busy(c, t + 1), n_rank + (0 if a == WAIT or ranks is None else int(ranks[s[0], s[1], s[2], a])))
                if key < best.get((s2, t + 1), (1 << 30, 0)):
                    best[(s2, t + 1)] = key
                    parent[(s2, t + 1)] = ((s, t), a)
                    heapq.heappush(heap, (t + 1 + dist[s2], *key, next(tie), s2, t + 1))
        return None

    def _dist(self, target: Cell, blocked: frozenset) -> dict[Pose, int]:
        key = (target, blocked)
        if key not in self._dist_cache:
            self._dist_cache[key] = distances(self.shape, target, blocked)
        return self._dist_cache[key]

    # ------------------------------------------------------------------- conflict-based search
    def plan(self, poses: dict, targets: dict) -> FleetPlan | GaveUp:
        """A conflict-free plan from ``poses`` (robot -> (x, y, direction)) to ``targets`` (robot ->
        (x, y)), or :class:`GaveUp`. ValueError for bad input, naming the robot and the field."""
        ps, ts = check_fleet(self.shape, poses, targets)
        static = {r for r in ps if ps[r][:2] == ts[r]}          # on their targets: never move again
        blocked = {r: frozenset(ps[o][:2] for o in static if o != r) for r in ps}
        acts, paths, sources = {}, {}, {}
        for r in ps:
            try:
                acts[r], sources[r] = self.preferred(ps[r], ts[r], blocked[r])
            except ValueError as e:
                why = " (robots already on their targets block the way)" if blocked[r] else ""
                return GaveUp((r,), f"robot {r}: {e}{why}", True, 0)
            paths[r] = self._walk(ps[r], acts[r], ts[r], blocked[r]) or (ps[r],)
        root = _Node({r: frozenset() for r in ps}, paths, acts, sources, first_conflict(paths, self.allow_following))
        tie = itertools.count()
        heap = [(root.cost, next(tie), root)]
        seen = {self._key(root.constraints)}
        involved: dict[int, int] = {}
        expanded = 0

        def names() -> tuple[int, ...]:
            return tuple(sorted(involved, key=lambda r: (-involved[r], r))) or tuple(sorted(ps))

        while heap:
            if expanded >= self.max_nodes:
                joint = self._joint(ps, ts)
                if joint is None:
                    return GaveUp(names(), f"no conflict-free plan found within the search budget of {self.max_nodes} "
                                           f"constraint-tree nodes (horizon {self.horizon} steps)", False, expanded)
                if isinstance(joint, int):
                    return GaveUp(names(), f"no conflict-free plan exists within the horizon of {self.horizon} steps "
                                           f"(exhaustive search of all {joint} joint states)", True, expanded)
                return FleetPlan(joint, ts, self.horizon, expanded)
            *_, node = heapq.heappop(heap)
            expanded += 1
            conflict = node.conflict
            if conflict is None:
                return FleetPlan({r: RobotPlan(r, node.paths[r], node.acts[r], node.sources[r]) for r in ps},
                                 ts, self.horizon, expanded)
            for r, new in self._split(conflict, node.paths):
                involved[r] = involved.get(r, 0) + 1
                if r in static:
                    continue                              # an arrived robot cannot give way
                cons = {**node.constraints, r: node.constraints[r] | new}
                k = self._key(cons)
                if k in seen:
                    continue
                seen.add(k)
                others = self._occupancy({o: node.paths[o] for o in ps if o != r})
                found = self._astar(ps[r], ts[r], blocked[r], cons[r], others, self._ranks(ts[r]))
                if found is None:
                    continue
                child_paths = {**node.paths, r: found[0]}
                child = _Node(cons, child_paths, {**node.acts, r: found[1]}, {**node.sources, r: "search"},
                              first_conflict(child_paths, self.allow_following))
                heapq.heappush(heap, (child.cost, next(tie), child))
        return GaveUp(names(), f"no conflict-free plan exists within the horizon of {self.horizon} steps "
                               f"(constraint tree exhausted after {expanded} nodes)", True, expanded)

    def _split(self, conflict: Conflict, paths: dict) -> list[tuple[int, frozenset]]:
        """The two branches of a conflict: (robot, constraints it gets). A robot that meets another
        on the other's target after that one has arrived gets the cell for every step from then on
        (the other stays there for good unless it arrives later, which is the other branch); one
        constraint per branch would push that arrival back one step per node."""
        out = []
        for mine, theirs in ((conflict.a, conflict.b), (conflict.b, conflict.a)):
            r, where, t = mine
            o, where_o, t_o = theirs
            if conflict.kind == "swap":
                new = {("e", where, t)}
            elif where_o == where == paths[o][-1][:2] and t_o >= len(paths[o]) - 1:
                new = {("v", where, u) for u in range(t, self.horizon + 1)}
            else:
                new = {("v", where, t)}
            out.append((r, frozenset(new)))
        return out

    def _joint(self, ps: dict[int, Pose], ts: dict[int, Cell]) -> dict[int, RobotPlan] | int | None:
        """:func:`~hsp_lib.robot.fleet_grid.joint_search` for a small instance whose constraint tree
        grows too fast (a narrow corridor: the ways to time two robots' waits multiply with the
        horizon): the plan, the joint states visited when none exists, or None (too many joint poses)."""
        robots = sorted(ps)
        found = joint_search(self.shape, [ps[r] for r in robots], [ts[r] for r in robots], self.horizon,
                             self.allow_following, self.joint_limit)
        if not isinstance(found, list):
            return found
        out = {}
        for i, r in enumerate(robots):
            track = [j[i] for j in found]
            n = next(t for t, s in enumerate(track) if s[:2] == ts[r])
            acts = tuple(action_between(track[t], track[t + 1]) for t in range(n))
            out[r] = RobotPlan(r, tuple(track[:n + 1]), acts, "arrived" if n == 0 else "joint")
        return out

    def replan(self, poses: dict, targets: dict, plan: FleetPlan | None = None, step: int = 0) -> FleetPlan | GaveUp:
        """The replanning hook: the rest of ``plan`` from ``step`` when every robot's fresh pose (from
        the camera) is the one the plan has there and the targets are unchanged, else a new plan from
        the fresh poses (robots already on their targets stay there). Fresh poses that put two robots
        on one cell raise ValueError like any bad input (the executor stops every robot then too)."""
        if plan is not None:
            ps, ts = check_fleet(self.shape, poses, targets)
            if ts == plan.targets and set(ps) == set(plan.robots) and all(plan.at(r, step) == ps[r] for r in ps):
                return plan.after(step)
        return self.plan(poses, targets)

    @staticmethod
    def _key(constraints: dict) -> frozenset:
        return frozenset((r, c) for r, cs in constraints.items() for c in cs)

    @staticmethod
    def _occupancy(paths: dict) -> dict:
        """cell -> (steps some robot is on it, step from which a robot stays on it for good or None)."""
        occ: dict[Cell, tuple[set, int | None]] = {}
        for p in paths.values():
            for t, s in enumerate(p):
                c = (s[0], s[1])
                steps, end = occ.get(c, (set(), None))
                steps.add(t)
                occ[c] = (steps, end)
            last = (p[-1][0], p[-1][1])
            occ[last] = (occ[last][0], len(p) - 1)
        return occ
