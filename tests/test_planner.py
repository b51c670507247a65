"""The live run's planner (hsp_lib.robot.planner) on Q-tables built for the purpose, not on a committed model.

``optimal_q``: Q = minus the BFS distance after each action, so argmax Q is a shortest path.
``looping_q``: the same with a two-state loop planted at every ``every``-th state: there argmax Q turns
left, and at the state it turns into argmax Q turns right, back again, for ever.
"""
from __future__ import annotations

import numpy as np
import pytest
import torch

from hsp_lib.rl import gridworld as gw
from hsp_lib.rl import zones
from hsp_lib.robot import planner
from hsp_lib.robot.live import LiveConfig
from hsp_lib.robot.planner import Room
from hsp_lib.vision.gridplot import plot_grid

ROOM = Room.of(16)
LEFT, RIGHT, FORWARD = 0, 1, 2


def optimal_q(room: Room = ROOM) -> np.ndarray:
    dist = gw.optimal_steps(room.size)
    after = np.where(room.goal, 0, dist[np.maximum(room.nxt, 0)])
    return -after.astype(np.float64) - 1.0


def looping_q(room: Room = ROOM, every: int = 5) -> tuple[np.ndarray, list[int]]:
    q = optimal_q(room)
    planted = []
    for s in range(0, len(room.states), every):
        s2 = int(room.nxt[s, LEFT])
        if s in planted or s2 in planted:
            continue
        q[s, LEFT], q[s2, RIGHT] = 10.0, 10.0
        planted += [s, s2]
    return q, planted


def walk_ok(room, s0, actions, inside=None) -> bool:
    """The plan enters the goal with its last action, visits no state twice, stays inside."""
    states = planner.path_states(room, s0, actions[:-1])
    return (bool(actions) and bool(room.goal[states[-1], actions[-1]]) and len(set(states)) == len(states)
            and (inside is None or bool(inside[states[1:]].all())))


def test_optimal_q_gives_shortest_greedy_plans():
    q, dist = optimal_q(), gw.optimal_steps(16)
    for s in range(0, len(ROOM.states), 11):
        plan, reached = planner.greedy_plan(ROOM, q, s)
        assert reached and len(plan) == dist[s]


def test_repair_equals_greedy_where_greedy_works_and_fixes_the_loops():
    q, planted = looping_q()
    everywhere = np.ones(len(ROOM.states), bool)
    greedy_failed = 0
    for s in range(len(ROOM.states)):
        g = planner.search(ROOM, q, s, everywhere, "greedy")
        r = planner.search(ROOM, q, s, everywhere, "repair")
        assert r.reached and walk_ok(ROOM, s, r.actions)
        if g.greedy_valid:
            assert not r.repaired and r.actions == g.actions
        else:
            assert r.repaired
        greedy_failed += not g.reached
    assert all(not planner.greedy_plan(ROOM, q, s)[1] for s in planted)    # the planted loops do loop
    assert greedy_failed >= len(planted)


def test_planner_keeps_the_plan_on_the_real_grid():
    """A regression of the reliability bench: robot on the top row facing up, target two rows down;
    a greedy plan that starts with 'forward' leaves the arena into its wall (the virtual room is larger)."""
    d, c = 60.64, (377.4, 72.6)
    grid = plot_grid((c[0] - d / 2, c[1] - d / 2, c[0] + d / 2, c[1] + d / 2), c, (150, 300))
    assert grid.shape == (7, 5) and grid.target_cell == (1, 2) and grid.robot_cell == (3, 0)
    m = zones.to_virtual(16, (3, 0), 3, grid.target_cell)
    s0 = ROOM.index(m["state"])
    inside = planner.inside_mask(ROOM, m["k"], grid.target_cell, grid.shape)
    assert not inside[int(ROOM.nxt[s0, FORWARD])]           # forward from here leaves the real grid
    q = optimal_q()
    q[s0, FORWARD] = 10.0                                   # a network that likes that forward
    g = planner.search(ROOM, q, s0, inside, "greedy")
    assert g.reached and not g.greedy_valid and g.actions[0] == FORWARD
    r = planner.plan_from(ROOM, q, m["state"], m["k"], grid.target_cell, grid.shape, "repair")
    assert r.reached and r.repaired and walk_ok(ROOM, s0, r.actions, inside)
    for s in planner.path_states(ROOM, s0, r.actions)[1:]:  # every step on a real plot
        x, y, _ = zones.to_real(16, ROOM.state(s), m["k"], grid.target_cell)
        assert 0 <= x < 7 and 0 <= y < 5


def test_coverage_counts_every_situation_and_the_greedy_failures():
    q, _ = looping_q()
    cov = planner.coverage(ROOM, q, (7, 5))
    assert cov["situations"] == 35 * 34 * 4
    assert cov["repair_reaches"] == cov["situations"] and cov["greedy_valid"] < cov["situations"]
    # shortest paths stay in the rectangle spanned by robot and target, so on the real grid too
    assert planner.coverage(ROOM, optimal_q(), (7, 5))["greedy_valid"] == cov["situations"]


def test_expected_after_follows_the_zone_rotation():
    tc = (3, 2)
    for rc, d in (((5, 4), 0), ((0, 0), 3), ((6, 1), 2)):
        m = zones.to_virtual(16, rc, d, tc)
        for a in (LEFT, RIGHT, FORWARD):
            x, y, d2 = planner.expected_after(ROOM, m["state"], a, m["k"], tc)
            if a == LEFT:
                assert (x, y, d2) == (*rc, (d - 1) % 4)
            elif a == RIGHT:
                assert (x, y, d2) == (*rc, (d + 1) % 4)
            else:
                dx, dy = gw.DIR_TO_VEC[d]
                moved = (rc[0] + dx, rc[1] + dy)
                assert (x, y, d2) == (*moved, d) or (x, y) == rc      # a step, or a bump into the virtual wall


def test_q_values_is_one_forward_pass_of_the_network():
    from hsp_lib.rl.agent import QNetwork
    torch.manual_seed(0)
    net = QNetwork(16)
    q = planner.q_values(net, ROOM)
    assert q.shape == (780, 3)
    with torch.no_grad():
        assert np.allclose(q[5], net.q_states(torch.from_numpy(ROOM.states[5:6])).numpy()[0])


def test_unknown_planner_is_refused():
    with pytest.raises(ValueError, match="planner"):
        LiveConfig(planner="astar")
    with pytest.raises(ValueError, match="planner"):
        planner.search(ROOM, optimal_q(), 0, np.ones(780, bool), "astar")
