"""Greedy evaluation and the goal-anywhere zone mapping."""
import numpy as np
import pandas as pd
import pytest
import torch

from hsp_lib.rl import evaluation as ev
from hsp_lib.rl import gridworld as gw
from hsp_lib.rl import zones
from hsp_lib.rl.agent import QNetwork


def bfs_table(size):
    nxt, goal = gw.transition_table(size)
    pad = np.append(gw.optimal_steps(size), 0)
    return np.argmin(np.where(goal, 0, pad[nxt]), axis=1)


@pytest.mark.parametrize("size", [8, pytest.param(16, marks=pytest.mark.slow)])
def test_fast_evaluation_equals_minigrid(size):
    torch.manual_seed(7)
    net = QNetwork(size)
    # nudge the random net towards "forward" so that some episodes succeed
    with torch.no_grad():
        net.net[-1].bias += torch.tensor([0.0, 0.0, 0.05])
    fast = ev.evaluate(net, size)
    slow = ev.evaluate_minigrid(net, size)
    np.testing.assert_array_equal(fast["success"].to_numpy(), slow["success"].to_numpy())
    np.testing.assert_array_equal(fast["steps"].to_numpy(), slow["steps"].to_numpy())


def test_tables():
    a = pd.DataFrame({"success": [True, False, True], "steps": [5, 50, 9], "optimal": [5, 7, 8]})
    b = pd.DataFrame({"success": [True, True, True], "steps": [5, 8, 8], "optimal": [5, 7, 8]})
    t = ev.table9({"dqn": a, "hsp": b})
    assert t.succeeded.tolist() == [2, 3] and t.success_rate_pct.tolist() == [66.67, 100.0]
    c = ev.path_comparison(a, b)
    assert c["b_shorter_pct"] == pytest.approx(66.67) and c["equal_pct"] == pytest.approx(33.33)
    assert c["b_over_optimal"] == pytest.approx(21 / 20)
    none = a.assign(success=False)  # a policy that solves no start: its ratio over the optimum is undefined
    assert np.isnan(ev.path_comparison(none, b)["a_over_optimal"])
    assert ev.mean_defined([float("nan"), 1.2, 1.4]) == pytest.approx(1.3) and ev.mean_defined([float("nan")]) is None
    assert ev.paper_blocks(3000) == [(1, 500), (501, 1000), (1001, 2000), (2001, 3000)]
    assert ev.paper_blocks(8000)[-1] == (7001, 8000) and len(ev.paper_blocks(8000)) == 9
    assert ev.mean_ci_str([3]) == "3" and ev.mean_ci_str([2.5]) == "2.50"


def test_block_table():
    log = pd.DataFrame({"episode": range(1, 1001), "epsilon": np.linspace(1, 0.6, 1000),
                        "steps": [10] * 1000, "success": [1] * 400 + [0] * 100 + [1] * 500})
    t = ev.block_table(log)
    assert t.total_steps.tolist() == [5000, 5000]
    assert t.success_rate_pct.tolist() == [80.0, 100.0]


def test_zone_mapping_round_trip_and_quadrants():
    for goal in [(1, 1), (14, 14), (7, 3), (2, 13)]:
        for x in range(1, 15):
            for y in range(1, 15):
                if (x, y) == goal:
                    continue
                for d in range(4):
                    m = zones.to_virtual(16, (x, y), d, goal)
                    vx, vy, vd = m["state"]
                    assert 1 <= vx <= 14 and 1 <= vy <= 14 and (vx, vy) != (14, 14)
                    assert zones.to_real(16, m["state"], m["k"], goal) == (x, y, d)
                    # the virtual agent is left of / above the virtual goal
                    assert vx <= 14 and vy <= 14
    assert zones.to_virtual(16, (5, 5), 0, (3, 3))["zone"] == 3
    assert zones.to_virtual(16, (5, 5), 0, (3, 3))["state"] == (12, 12, 2)  # facing away from the goal


def test_zone_mapping_bad_input():
    with pytest.raises(ValueError, match=r"robot cell \(3, 3\) is the goal"):
        zones.to_virtual(16, (3, 3), 0, (3, 3))
    with pytest.raises(ValueError, match="direction 5"):
        zones.to_virtual(16, (3, 4), 5, (3, 3))
    with pytest.raises(ValueError, match="more than the 6x6 virtual grid"):
        zones.to_virtual(8, (1, 1), 0, (9, 2))


def test_bfs_policy_arrives_from_every_condition_8x8():
    r = zones.verify(8, bfs_table(8))
    assert r["conditions"] == 36 * 140 == r["arrived"]
    assert sum(z["conditions"] for z in r["per_zone"].values()) == r["conditions"]


def test_bfs_policy_arrives_16x16_sample_and_bad_policy_fails():
    goals = [(1, 1), (14, 1), (1, 14), (8, 8), (14, 14)]
    r = zones.verify(16, bfs_table(16), goals)
    assert r["conditions"] == 5 * 780 == r["arrived"]
    always_left = np.zeros(780, np.int64)
    assert zones.verify(16, always_left, goals)["arrived"] == 0
