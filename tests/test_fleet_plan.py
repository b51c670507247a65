"""The fleet planner (hsp_lib.robot.fleet_plan) on the committed networks, checked by code of its own.

``check_plan`` re-simulates every step of every robot's actions from its start (its own dynamics,
not the planner's) and checks the guarantee: no two robots on one cell at one step, no swap, no
robot entering a cell another held the step before (unless following is allowed), each robot ends
on its target, entering it with its last action, and stays there. ``solvable`` is an exhaustive
breadth-first search over the joint states of all robots, used on small grids to check every
"no plan exists" the planner claims. Random instances are seeded loops (no property-testing library).
"""
from __future__ import annotations

import itertools
import random

import pytest

from hsp_lib.rl.training import load_model
from hsp_lib.robot import planner
from hsp_lib.robot.fleet_plan import WAIT, FleetPlan, FleetPlanner, GaveUp, RobotPlan

STEP = {0: (1, 0), 1: (0, 1), 2: (-1, 0), 3: (0, -1)}
ROOMS = {8: (6, 6), 16: (14, 14)}   # MiniGrid-Empty-NxN: the (N-2)x(N-2) cells inside the wall


@pytest.fixture(scope="module")
def nets():
    return {size: load_model(f"results/runs/{size}x{size}/hsp-dqn/seed0", size=size)[0] for size in ROOMS}


def move(pose, a, shape):
    """Independent dynamics: the pose after action a, or None if forward leaves the grid."""
    x, y, d = pose
    if a == WAIT:
        return pose
    if a in (0, 1):
        return x, y, (d + (1 if a == 1 else 3)) % 4
    assert a == 2, a
    x, y = x + STEP[d][0], y + STEP[d][1]
    return (x, y, d) if 0 <= x < shape[0] and 0 <= y < shape[1] else None


def check_plan(shape, poses, targets, plan, horizon, allow_following=False):
    assert isinstance(plan, FleetPlan), plan
    assert set(plan.robots) == set(poses)
    cells = {}
    for r, p in plan.robots.items():
        pose, track = tuple(poses[r]), [tuple(poses[r][:2])]
        assert p.states[0] == pose
        for i, a in enumerate(p.actions):
            assert (pose[0], pose[1]) != tuple(targets[r]), f"robot {r} moves on after arriving"
            pose = move(pose, a, shape)
            assert pose is not None, f"robot {r} drives off the grid at step {i}"
            assert p.states[i + 1] == pose
            track.append(pose[:2])
        assert pose[:2] == tuple(targets[r]), f"robot {r} does not end on its target"
        assert len(p.actions) <= horizon
        cells[r] = track
    end = max(len(t) for t in cells.values())
    at = {r: [t[min(i, len(t) - 1)] for i in range(end)] for r, t in cells.items()}
    for i in range(end):
        now = [at[r][i] for r in at]
        assert len(set(now)) == len(now), f"two robots on one cell at step {i}: {now}"
        if i + 1 < end:
            for r, o in itertools.permutations(at, 2):
                if at[r][i + 1] == at[o][i] and at[r][i] != at[r][i + 1]:
                    assert at[o][i + 1] != at[r][i], f"robots {r} and {o} swap cells in step {i}"
                    assert allow_following, f"robot {r} enters the cell robot {o} held, in step {i}"
    for t in range(end + 2):
        assert plan.step(t) == {r: (p.actions[t] if t < len(p.actions) else WAIT) for r, p in plan.robots.items()}


def solvable(shape, poses, targets, horizon, allow_following=False) -> bool:
    """Exhaustive: can every robot be on its target within ``horizon`` steps (same rules)?"""
    robots = sorted(poses)
    goal = [tuple(targets[r]) for r in robots]
    start = tuple(tuple(poses[r]) for r in robots)
    seen, frontier = {start}, [start]
    for _ in range(horizon + 1):
        nxt = []
        for js in frontier:
            if all(js[i][:2] == goal[i] for i in range(len(robots))):
                return True
            options = []
            for i, s in enumerate(js):
                opts = [s] if s[:2] == goal[i] else [m for a in (0, 1, 2, WAIT) if (m := move(s, a, shape)) is not None]
                options.append(opts)
            for new in itertools.product(*options):
                cs = [n[:2] for n in new]
                if len(set(cs)) < len(cs) or new in seen:
                    continue
                ok = True
                for i, j in itertools.permutations(range(len(robots)), 2):
                    if cs[i] == js[j][:2] and js[i][:2] != cs[i] and (not allow_following or cs[j] == js[i][:2]):
                        ok = False
                        break
                if ok:
                    seen.add(new)
                    nxt.append(new)
        frontier = nxt
    return False


def instance(rng, shape, n):
    cells = [(x, y) for x in range(shape[0]) for y in range(shape[1])]
    starts = rng.sample(cells, n)
    targets = rng.sample(cells, n)
    return ({r + 1: (*starts[r], rng.randrange(4)) for r in range(n)}, {r + 1: targets[r] for r in range(n)})


# ----------------------------------------------------------------------------- the guarantee
@pytest.mark.parametrize("size", sorted(ROOMS))
def test_random_instances_give_conflict_free_plans(nets, size):
    shape, rng = ROOMS[size], random.Random(size)
    fp = FleetPlanner.from_network(nets[size], size, shape)
    sources = set()
    for _ in range(40):
        n = rng.randint(2, 4)
        poses, targets = instance(rng, shape, n)
        plan = fp.plan(poses, targets)
        check_plan(shape, poses, targets, plan, fp.horizon)
        sources |= {p.source for p in plan.robots.values()}
    assert "network" in sources


def test_following_allowed_still_no_swap_or_shared_cell(nets):
    shape, rng = (4, 3), random.Random(7)
    fp = FleetPlanner.from_network(nets[8], 8, shape, allow_following=True)
    for _ in range(30):
        poses, targets = instance(rng, shape, rng.randint(2, 4))
        plan = fp.plan(poses, targets)
        if isinstance(plan, GaveUp):
            assert not plan.exhausted or not solvable(shape, poses, targets, fp.horizon, True)
            continue
        check_plan(shape, poses, targets, plan, fp.horizon, allow_following=True)


@pytest.mark.parametrize("joint_limit", [1, 50_000], ids=["cbs-only", "with-joint-search"])
def test_no_plan_claims_agree_with_exhaustive_search(nets, joint_limit):
    """Every "no plan exists" (from the exhausted constraint tree, or from the planner's own joint
    search of a small instance) is checked against this file's exhaustive search, every plan by
    the checker."""
    rng = random.Random(3)
    counts = {"planned": 0, "no plan": 0, "budget": 0}
    for _ in range(40):
        shape = rng.choice([(3, 1), (4, 1), (2, 2), (3, 2), (2, 3), (3, 3)])
        n = rng.randint(2, 3 if shape[0] * shape[1] <= 6 else 2)
        horizon = rng.randint(2, 8)
        fp = FleetPlanner.from_network(nets[8], 8, shape, horizon=horizon, max_nodes=80, joint_limit=joint_limit)
        poses, targets = instance(rng, shape, n)
        plan = fp.plan(poses, targets)
        exact = solvable(shape, poses, targets, horizon)
        if isinstance(plan, FleetPlan):
            check_plan(shape, poses, targets, plan, horizon)
            counts["planned"] += 1
        elif plan.exhausted:
            assert not exact, f"claimed no plan for a solvable instance {poses} -> {targets} within {horizon}: {plan}"
            assert set(plan.robots) <= set(poses)
            counts["no plan"] += 1
        else:
            counts["budget"] += 1
        assert exact or not isinstance(plan, FleetPlan)
    assert counts["planned"] >= 10 and counts["no plan"] >= 10, counts
    assert counts["budget"] <= (6 if joint_limit == 1 else 0), counts


def test_the_joint_search_plans_what_the_tree_budget_does_not_reach(nets):
    shape = (3, 2)
    fp = FleetPlanner.from_network(nets[8], 8, shape, max_nodes=1)
    poses, targets = {1: (0, 0, 0), 2: (2, 0, 2)}, {1: (2, 0), 2: (0, 0)}
    plan = fp.plan(poses, targets)
    check_plan(shape, poses, targets, plan, fp.horizon)
    assert {p.source for p in plan.robots.values()} == {"joint"}


# ----------------------------------------------------------------------------- the network's path
def test_network_path_is_kept_where_no_robot_is_in_the_way(nets):
    shape, rng = ROOMS[16], random.Random(11)
    fp = FleetPlanner.from_network(nets[16], 16, shape)
    room, q = fp.room, fp.q
    kept = 0
    for _ in range(40):
        poses, targets = instance(rng, shape, rng.randint(2, 4))
        single = {}
        for r in poses:
            if poses[r][:2] == targets[r]:
                single[r] = ()
                continue
            m = planner.zones.to_virtual(16, poses[r][:2], poses[r][2], targets[r])
            single[r] = tuple(planner.plan_from(room, q, m["state"], m["k"], targets[r], shape).actions)
        alone = FleetPlan({r: RobotPlan(r, walk(poses[r], a, shape), a, "network") for r, a in single.items()},
                          targets, 60)
        try:
            check_plan(shape, poses, targets, alone, 60)
        except AssertionError:
            continue                               # the single-robot paths conflict: not this test's case
        plan = fp.plan(poses, targets)
        assert {r: p.actions for r, p in plan.robots.items()} == single
        assert plan.nodes == 1 and {p.source for p in plan.robots.values()} <= {"network", "repair", "arrived"}
        kept += 1
    assert kept >= 15


def walk(pose, actions, shape):
    states = [tuple(pose)]
    for a in actions:
        states.append(move(states[-1], a, shape))
    return tuple(states)


def test_ranking_is_the_networks_q_order(nets):
    fp = FleetPlanner.from_network(nets[16], 16, (7, 5))
    for pose, target in [((0, 0, 0), (6, 4)), ((6, 4, 3), (0, 0)), ((3, 2, 1), (3, 0)), ((5, 0, 2), (1, 3))]:
        m = planner.zones.to_virtual(16, pose[:2], pose[2], target)
        qs = fp.q[fp.room.index(m["state"])]
        rank = fp.ranking(pose, target)
        assert sorted(rank) == [0, 1, 2] and [qs[a] for a in rank] == sorted(qs, reverse=True)


# ----------------------------------------------------------------------------- conflicts resolved, deadlocks
def test_head_on_in_a_two_lane_corridor_is_resolved(nets):
    shape = (5, 2)
    fp = FleetPlanner.from_network(nets[8], 8, shape)
    poses, targets = {1: (0, 0, 0), 2: (4, 0, 2)}, {1: (4, 0), 2: (0, 0)}
    plan = fp.plan(poses, targets)
    check_plan(shape, poses, targets, plan, fp.horizon)
    assert plan.nodes > 1 and "search" in {p.source for p in plan.robots.values()}
    lanes = {r: {s[1] for s in p.states} for r, p in plan.robots.items()}
    assert any(1 in lane for lane in lanes.values()), "one robot leaves the shared lane"


def test_four_robots_crowded_on_the_arenas_grid(nets):
    """Four robots on a 7 x 5 grid (the arena's plots) whose network paths cross many times: hundreds
    of constraint-tree nodes (more than an earlier budget of 500), within the default budget."""
    shape = (7, 5)
    fp = FleetPlanner.from_network(nets[16], 16, shape)
    poses = {1: (0, 0, 0), 2: (6, 0, 3), 3: (0, 1, 2), 4: (3, 1, 0)}
    targets = {1: (6, 4), 2: (1, 0), 3: (4, 1), 4: (1, 1)}
    plan = fp.plan(poses, targets)
    check_plan(shape, poses, targets, plan, fp.horizon)
    assert 1 < plan.nodes <= fp.max_nodes


def test_crossing_paths_are_resolved_by_waiting_or_a_detour(nets):
    shape = (5, 5)
    fp = FleetPlanner.from_network(nets[8], 8, shape)
    poses, targets = {1: (0, 2, 0), 2: (2, 0, 1)}, {1: (4, 2), 2: (2, 4)}
    plan = fp.plan(poses, targets)
    check_plan(shape, poses, targets, plan, fp.horizon)
    assert plan.nodes > 1
    gave_way = [p for p in plan.robots.values() if p.source == "search"]
    assert len(gave_way) == 1 and WAIT in gave_way[0].actions      # it waits, it does not turn to and fro
    assert [a for a in gave_way[0].actions if a != WAIT] == [2, 2, 2, 2]


def test_head_on_in_a_one_lane_corridor_gives_up_naming_both(nets):
    fp = FleetPlanner.from_network(nets[8], 8, (3, 1), horizon=12, max_nodes=200)
    res = fp.plan({1: (0, 0, 0), 2: (2, 0, 2)}, {1: (2, 0), 2: (0, 0)})
    assert isinstance(res, GaveUp) and res.exhausted and set(res.robots) == {1, 2}
    assert "no conflict-free plan exists" in str(res) and "robots 1, 2" in str(res)


def test_a_robot_parked_on_its_target_blocks_the_corridor(nets):
    fp = FleetPlanner.from_network(nets[8], 8, (4, 1), horizon=20)
    res = fp.plan({1: (0, 0, 0), 7: (2, 0, 1)}, {1: (3, 0), 7: (2, 0)})
    assert isinstance(res, GaveUp) and res.exhausted and res.robots == (1,)
    assert "robot 1" in res.reason and "block" in res.reason


def test_budget_spent_is_not_reported_as_a_proof(nets):
    fp = FleetPlanner.from_network(nets[8], 8, (3, 1), horizon=30, max_nodes=5, joint_limit=1)
    res = fp.plan({1: (0, 0, 0), 2: (2, 0, 2)}, {1: (2, 0), 2: (0, 0)})
    assert isinstance(res, GaveUp) and not res.exhausted and res.nodes == 5 and "budget" in res.reason


def test_an_arrived_robot_stays_and_others_go_round(nets):
    shape = (5, 3)
    fp = FleetPlanner.from_network(nets[8], 8, shape)
    poses, targets = {1: (0, 1, 0), 2: (2, 1, 3)}, {1: (4, 1), 2: (2, 1)}
    plan = fp.plan(poses, targets)
    check_plan(shape, poses, targets, plan, fp.horizon)
    assert plan.robots[2].actions == () and plan.robots[2].source == "arrived"
    assert all(s[:2] != (2, 1) for s in plan.robots[1].states)


# ----------------------------------------------------------------------------- replanning
def test_replan_keeps_the_plan_when_poses_agree_and_plans_again_when_not(nets):
    shape = (6, 6)
    fp = FleetPlanner.from_network(nets[8], 8, shape)
    poses, targets = {1: (0, 0, 0), 2: (5, 0, 2), 3: (0, 5, 3)}, {1: (5, 5), 2: (0, 5), 3: (5, 0)}
    plan = fp.plan(poses, targets)
    check_plan(shape, poses, targets, plan, fp.horizon)
    t = 2
    fresh = {r: plan.at(r, t) for r in poses}
    rest = fp.replan(fresh, targets, plan, t)
    assert rest == plan.after(t)
    check_plan(shape, fresh, targets, rest, fp.horizon)
    moved = dict(fresh)
    x, y, d = moved[1]
    moved[1] = (x, y, (d + 1) % 4)                 # the camera sees robot 1 turned
    again = fp.replan(moved, targets, plan, t)
    check_plan(shape, moved, targets, again, fp.horizon)
    assert again != plan.after(t)
    late = {r: plan.at(r, plan.makespan) for r in poses}
    done = fp.replan(late, targets)
    assert isinstance(done, FleetPlan) and done.makespan == 0


def test_lockstep_run_with_missed_moves_replans_and_never_collides(nets):
    """The executor's contract on a simulated floor: steps in lockstep, a robot that fails to move
    stays where it was (without following, nobody enters a cell held the step before, so staying is
    safe), the fresh poses are replanned from, and the executed tracks are conflict-free."""
    shape, rng = (6, 6), random.Random(5)
    fp = FleetPlanner.from_network(nets[8], 8, shape)
    replans = 0
    for _ in range(8):
        poses, targets = instance(rng, shape, rng.randint(2, 4))
        plan, t, now = fp.plan(poses, targets), 0, dict(poses)
        history = [now]
        while not all(now[r][:2] == targets[r] for r in now):
            assert isinstance(plan, FleetPlan) and len(history) < 200
            nxt = {}
            for r, a in plan.step(t).items():
                nxt[r] = now[r] if a != WAIT and rng.random() < 0.2 else move(now[r], a, shape)   # a missed move
            history.append(nxt)
            now, t = nxt, t + 1
            if any(now[r] != plan.at(r, t) for r in now):
                plan, t, replans = fp.replan(now, targets, plan, t), 0, replans + 1
        cells = [{r: p[:2] for r, p in h.items()} for h in history]
        for before, after in zip(cells, cells[1:]):
            assert len(set(after.values())) == len(after)
            for r, o in itertools.permutations(after, 2):
                assert not (after[r] == before[o] and after[r] != before[r]), "a robot entered a cell held the step before"
    assert replans >= 5


# ----------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("poses,targets,words", [
    ({1: (0, 0, 0), 2: (0, 0, 1)}, {1: (3, 3), 2: (4, 4)}, "robots 1 and 2 both start on cell (0, 0)"),
    ({1: (0, 0, 0), 2: (1, 0, 1)}, {1: (3, 3), 2: (3, 3)}, "robots 1 and 2 have the same target cell (3, 3)"),
    ({1: (0, 0, 0), 2: (1, 0, 1)}, {1: (3, 3), 2: (6, 0)}, "robot 2: target cell (6, 0) is outside the 6x6 grid"),
    ({1: (0, 0, 0), 2: (1, 9, 1)}, {1: (3, 3), 2: (2, 2)}, "robot 2: pose cell (1, 9) is outside"),
    ({1: (0, 0, 4)}, {1: (3, 3)}, "robot 1: pose direction 4 out of range"),
    ({1: (0, 0)}, {1: (3, 3)}, "robot 1: pose (0, 0) is not (x, y, direction)"),
    ({1: (0, 0, 0), 2: (1, 0, 0)}, {1: (3, 3)}, "robot(s) [2] have a pose but no target"),
    ({1: (0, 0.5, 0)}, {1: (3, 3)}, "robot 1: pose y 0.5 is not an integer"),
    ({}, {}, "no robots"),
])
def test_bad_input_is_one_clear_error(nets, poses, targets, words):
    fp = FleetPlanner.from_network(nets[8], 8, (6, 6))
    with pytest.raises(ValueError, match=words.replace("(", r"\(").replace(")", r"\)").replace("[", r"\[").replace("]", r"\]")):
        fp.plan(poses, targets)


def test_a_grid_larger_than_the_networks_room_is_refused(nets):
    with pytest.raises(ValueError, match=r"grid shape \(7, 6\) does not fit the network's 8x8 room"):
        FleetPlanner.from_network(nets[8], 8, (7, 6))
