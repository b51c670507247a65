"""Outcome rates in the rooms with obstacles: known rates for trivial policies, minigrid as the referee."""
import dataclasses

import numpy as np
import pytest
from minigrid.envs import DynamicObstaclesEnv

from hsp_lib.rl import room_evaluation as ev
from hsp_lib.rl import rooms as R

BFS8 = ev.static_bfs_policy("dynamic-8x8")


def test_next_to_the_goal_always_succeeds():
    """Facing the goal from the next cell: one forward step, whatever the balls do (none can enter the goal)."""
    res = ev.evaluate_dynamic(BFS8, "dynamic-8x8", obstacle_seeds=20, starts=[[5, 6, 0], [6, 5, 1]])
    r = res.rates()
    assert (r["success_rate"], r["collision_rate"], r["timeout_rate"], r["episodes"]) == (1.0, 0.0, 0.0, 40.0)
    assert r["path_over_optimum"] == 1.0
    assert [row["episodes"] for row in res.per_start()] == [20, 20]


def test_trivial_policies_give_known_rates():
    turn = ev.evaluate_dynamic(lambda obs: 0, "dynamic-8x8", obstacle_seeds=3, starts=[[1, 1, 0], [3, 3, 2]])
    assert turn.rates()["timeout_rate"] == 1.0 and (turn.steps == 50).all()
    assert np.isnan(turn.rates()["path_over_optimum"])
    bump = ev.evaluate_dynamic(lambda obs: 2, "dynamic-8x8", obstacle_seeds=5, starts=[[1, 1, 2], [1, 1, 3]])
    assert bump.rates()["collision_rate"] == 1.0 and (bump.steps == 1).all()  # forward into the wall: -1


def test_without_balls_the_bfs_policy_is_optimal_from_every_start():
    free = dataclasses.replace(R.get_room("dynamic-8x8"), n_obstacles=0)
    res = ev.evaluate_dynamic(BFS8, free, obstacle_seeds=1)
    assert res.rates()["success_rate"] == 1.0 and len(res.outcome) == 140
    np.testing.assert_array_equal(res.steps, res.optimal)


def test_rates_match_plain_minigrid():
    """The rates from every start under 3 obstacle seeds, replayed episode by episode in plain minigrid."""
    res = ev.evaluate_dynamic(BFS8, "dynamic-8x8", obstacle_seeds=3)
    r = res.rates()
    assert r["success_rate"] + r["collision_rate"] + r["timeout_rate"] == pytest.approx(1.0)
    assert 0.3 < r["success_rate"] < 1.0 and r["collision_rate"] > 0  # blind to the balls: it collides sometimes
    rng = np.random.default_rng(0)
    for i in rng.choice(len(res.outcome), 12, replace=False):
        x, y, d = res.starts[i]
        env = DynamicObstaclesEnv(size=8, n_obstacles=4, agent_start_pos=(int(x), int(y)), agent_start_dir=int(d),
                                  max_steps=50)
        env.reset(seed=int(res.seeds[i]))
        kit = R.HSPDynamicObstaclesEnv("dynamic-8x8")
        obs, _ = kit.reset(seed=int(res.seeds[i]), options={"start_state": (x, y, d)})
        steps = 0
        while True:
            steps += 1
            _, rew, term, trunc, _ = env.step(BFS8(obs))
            obs = R.encode(kit.layout, (*env.agent_pos, env.agent_dir),
                           [tuple(b.cur_pos) for b in env.obstacles])
            if term or trunc:
                break
        outcome = 0 if term and rew > 0 else 1 if term else 2
        assert (outcome, steps) == (res.outcome[i], res.steps[i])
    per = res.per_start()
    assert len(per) == 140 and all(row["episodes"] == 3 for row in per)
    assert np.mean([row["success_rate"] for row in per]) == pytest.approx(r["success_rate"])


def test_crossing_held_out_layouts():
    bfs = ev.static_bfs_policy("crossing-s9n1")
    res = ev.evaluate_crossing(bfs, "crossing-s9n1", starts="corner")
    assert len(res.outcome) == 8 and set(res.seeds.tolist()) == {lay.seed for lay in R.eval_layouts("crossing-s9n1")}
    assert res.rates()["success_rate"] == 1.0 and res.rates()["path_over_optimum"] == 1.0
    one = ev.evaluate_crossing(bfs, "crossing-s9n1", layouts=R.eval_layouts("crossing-s9n1")[:1])
    np.testing.assert_array_equal(one.steps, one.optimal)
    assert one.rates()["collision_rate"] == 0.0
    assert {row["layout_seed"] for row in one.per_start()} == {R.eval_layouts("crossing-s9n1")[0].seed}
    stuck = ev.evaluate_crossing(lambda obs: 1, "crossing-s9n1", starts="corner")
    assert stuck.rates()["timeout_rate"] == 1.0


def test_decode_reads_walls_and_agent():
    env = R.HSPCrossingEnv("crossing-s11n5")
    obs, _ = env.reset(seed=3)
    lay, state = ev.decode(obs, "crossing-s11n5")
    assert state == env.state
    np.testing.assert_array_equal(lay.walls, env.layout.walls)


def test_bad_evaluation_input():
    with pytest.raises(ValueError, match="has no moving obstacles"):
        ev.evaluate_dynamic(BFS8, "crossing-s9n1")
    with pytest.raises(ValueError, match="not a crossing room"):
        ev.evaluate_crossing(BFS8, "dynamic-8x8")
    with pytest.raises(ValueError, match="starts 'middle'"):
        ev.evaluate_crossing(BFS8, "crossing-s9n1", starts="middle")
    with pytest.raises(ValueError, match="number of obstacle seeds 0"):
        ev.evaluate_dynamic(BFS8, "dynamic-8x8", obstacle_seeds=0)
    with pytest.raises(ValueError, match="is the goal"):
        ev.evaluate_dynamic(BFS8, "dynamic-8x8", starts=[[6, 6, 0]])
    with pytest.raises(ValueError, match="shape"):
        ev.evaluate_dynamic(BFS8, "dynamic-8x8", starts=[1, 2, 3])
    with pytest.raises(ValueError, match="action 7"):
        ev.evaluate_dynamic(lambda obs: 7, "dynamic-8x8", obstacle_seeds=1, starts=[[1, 1, 0]])
