"""Greedy-failure analysis (hsp_lib.rl.evaluation.greedy_rollouts and friends) on policies built for the purpose."""
import json

import matplotlib

matplotlib.use("Agg")
import numpy as np
import pytest
import torch

from hsp_lib.rl import evaluation as ev
from hsp_lib.rl import gridworld as gw
from hsp_lib.rl.agent import QNetwork


def bfs_table(size):
    nxt, goal = gw.transition_table(size)
    pad = np.append(gw.optimal_steps(size), 0)
    return np.argmin(np.where(goal, 0, pad[nxt]), axis=1)


def two_state_loop(size):
    """Turn between facing right (0) and down (1) for ever: right at 0 and 3, left at 1 and 2."""
    d = gw.start_states(size)[:, 2]
    return np.where((d == 0) | (d == 3), 1, 0).astype(np.int64)


def test_optimal_policy_reaches_from_everywhere_in_the_optimum():
    r = ev.greedy_rollouts(bfs_table(16), 16)
    assert (r.outcome == "reached").all() and (r.eventual == "reached").all()
    np.testing.assert_array_equal(r.steps, gw.optimal_steps(16))
    assert (r.cycle_length == 0).all() and (r.cycle_id == -1).all() and (r.cycle_entry == -1).all()
    assert ev.failure_overview(r)["reached"] == 780 and ev.failure_overview(r)["distinct_cycles"] == 0


def test_two_state_loop_and_its_cycle():
    r = ev.greedy_rollouts(two_state_loop(8), 8)
    assert (r.outcome == "loop").all() and (r.cycle_length == 2).all() and (r.steps == gw.MAX_STEPS).all()
    # every cell has its own cycle {(x, y, 0), (x, y, 1)}; dirs 0 and 1 start on it, 2 and 3 one turn before
    row = r[(r.x == 3) & (r.y == 2) & (r.dir == 2)].iloc[0]
    assert row.cycle == ((3, 2, 0), (3, 2, 1)) and row.cycle_entry == 1
    assert r[(r.x == 3) & (r.y == 2) & (r.dir == 1)].iloc[0].cycle_entry == 0
    assert r.cycle_id.nunique() == 35  # one per non-goal cell of the 6x6 interior
    assert ev.failure_overview(r)["loop_starts_by_cycle_length"] == {2: 140}


def test_hand_set_network_that_always_turns_left_spins_in_four_states():
    net = QNetwork(8)
    with torch.no_grad():
        for p in net.parameters():
            p.zero_()
        net.net[-1].bias.copy_(torch.tensor([1.0, 0.0, 0.0]))
    r = ev.greedy_rollouts(net, 8)
    assert (r.outcome == "loop").all() and (r.cycle_length == 4).all() and (r.cycle_entry == 0).all()
    assert r.iloc[0].cycle == ((1, 1, 0), (1, 1, 3), (1, 1, 2), (1, 1, 1))  # from its first state, in order


def test_forward_only_bumps_walls_or_reaches():
    size = 8
    r = ev.greedy_rollouts(np.full(140, 2, np.int64), size)
    # facing right in the goal's row, or down in its column: straight in; everything else ends at a wall
    straight_in = ((r.y == 6) & (r.dir == 0)) | ((r.x == 6) & (r.dir == 1))
    np.testing.assert_array_equal(r.outcome == "reached", straight_in)
    assert (r.steps[straight_in] == r.distance[straight_in]).all()
    wall = r[(r.x == 1) & (r.y == 1) & (r.dir == 2)].iloc[0]  # facing the left wall already
    assert wall.outcome == "loop" and wall.cycle == ((1, 1, 2),) and wall.cycle_entry == 0
    up = r[(r.x == 3) & (r.y == 4) & (r.dir == 3)].iloc[0]
    assert up.cycle == ((3, 1, 3),) and up.cycle_entry == 3


def test_timeout_without_loop_and_what_happens_later():
    r = ev.greedy_rollouts(bfs_table(16), 16, max_steps=5)
    far = r.optimal > 5
    assert (r.outcome[far] == "timeout").all() and (r.outcome[~far] == "reached").all()
    assert (r.eventual == "reached").all() and (r.steps[far] == 5).all()
    assert ev.failure_overview(r)["timeout_reaches_later"] == int(far.sum())
    # a loop closed only after the limit is a timeout too (its cycle is still reported)
    late = ev.greedy_rollouts(np.full(140, 2, np.int64), 8, max_steps=2)
    row = late[(late.x == 3) & (late.y == 4) & (late.dir == 3)].iloc[0]
    assert row.outcome == "timeout" and row.eventual == "loop" and row.cycle_length == 1


def test_agrees_with_the_evaluation():
    torch.manual_seed(7)
    net = QNetwork(16)
    with torch.no_grad():
        net.net[-1].bias += torch.tensor([0.0, 0.0, 0.05])
    r, e = ev.greedy_rollouts(net, 16), ev.evaluate(net, 16)
    np.testing.assert_array_equal(r.outcome == "reached", e.success)
    np.testing.assert_array_equal(r.steps, e.steps)
    assert set(r.outcome) >= {"reached", "loop"}


def test_levels_and_summaries():
    levels = ev.start_levels(16)
    assert np.bincount(levels)[1:].tolist() == [32, 64, 96, 128, 160, 192, 108]  # ring sizes of Table 7
    table = np.where(levels == 1, bfs_table(16), two_state_loop(16))
    r = ev.greedy_rollouts(table, 16)
    by = ev.failure_summary(r, "level")
    assert by.level.tolist() == list(range(1, 8)) and by.starts.tolist() == [32, 64, 96, 128, 160, 192, 108]
    assert by.reached.tolist() == [32] + [0] * 6 and by.loop.sum() == 748 and (by.timeout == 0).all()
    assert by.success_pct.tolist() == [100.0] + [0.0] * 6 and by.reached.dtype.kind == "i"
    d = ev.failure_summary(r, "dir")
    assert d.starts.tolist() == [195] * 4 and d.reached.tolist() == [8] * 4
    assert ev.failure_summary(r, "distance").starts.sum() == 780
    with pytest.raises(ValueError, match="no column 'ring'"):
        ev.failure_summary(r, "ring")


def test_bad_policies_are_named():
    with pytest.raises(ValueError, match=r"shape \(140,\) for the 8x8 grid.*got shape \(780,\)"):
        ev.greedy_rollouts(np.zeros(780, np.int64), 8)
    with pytest.raises(ValueError, match="values must be 0..2"):
        ev.greedy_rollouts(np.full(140, 3, np.int64), 8)
    with pytest.raises(ValueError, match="NaN"):
        ev.greedy_rollouts(np.full((140, 3), np.nan), 8)
    with pytest.raises(ValueError, match="max_steps"):
        ev.greedy_rollouts(bfs_table(8), 8, max_steps=0)


def test_figure(tmp_path):
    r = ev.greedy_rollouts(np.where(ev.start_levels(8) == 1, bfs_table(8), two_state_loop(8)), 8)
    fig = ev.plot_greedy_failures(r, 8, n_cycles=2)
    ax = fig.axes[0]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels[:3] == ["reached (32)", "loop (108)", "timeout (0)"]
    assert sum(lab.startswith("cycle: 2 states at (") and lab.endswith("; 4 starts") for lab in labels) == 2
    assert ax.get_xlabel() == "x (cell)" and ax.get_ylabel() == "y (cell)"
    assert len(ax.collections[0].get_paths()) == 140  # one triangle per start state
    fig.savefig(tmp_path / "failures.png")
    assert (tmp_path / "failures.png").stat().st_size > 0
    with pytest.raises(ValueError, match="140 rows, the 16x16 grid has 780"):
        ev.plot_greedy_failures(r, 16)


def test_paper_block_curve_matches_the_kit_blocks():
    c = ev.paper_block_curve(16, "hsp-dqn")
    assert list(c.index) == [f"{a}-{b}" for a, b in ev.paper_blocks(8000)]
    paper = json.loads(ev.PAPER_RESULTS.read_text())
    assert c.tolist() == paper["table2_16x16"]["hsp-dqn"]["success_rate_pct"]
    assert list(ev.paper_block_curve(8, "dqn", paper).index) == [f"{a}-{b}" for a, b in ev.paper_blocks(3000)]
    with pytest.raises(ValueError, match=r"no table1_8x8\['hsp-gated'\]"):
        ev.paper_block_curve(8, "hsp-gated")
