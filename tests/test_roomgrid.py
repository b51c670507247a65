"""The batched numpy twin of the obstacle rooms equals the kit's minigrid envs, step by step."""
import time

import numpy as np
import pytest

from hsp_lib.rl import room_evaluation as ev
from hsp_lib.rl import rooms as R
from hsp_lib.rl.roomgrid import BatchedRoomGrid, rollout


def random_starts(room, seeds, rng):
    out = []
    for seed in seeds:
        pool = R.start_states(R.layout(room, seed))
        out.append(pool[rng.integers(len(pool))])
    return np.array(out)


@pytest.mark.parametrize("room", ["dynamic-8x8", "dynamic-16x16", "crossing-s9n1", "crossing-s11n5"])
def test_twin_steps_like_the_env(room):
    rng = np.random.default_rng(0)
    seeds = list(range(100, 124))
    starts = random_starts(room, seeds, rng)
    g = BatchedRoomGrid(room, n=len(seeds))
    envs = [R.make_env(room) for _ in seeds]
    obs = g.reset(starts, seeds)
    for i, (env, s, seed) in enumerate(zip(envs, starts, seeds)):
        o, _ = env.reset(seed=seed, options={"start_state": s})
        np.testing.assert_array_equal(obs[i], o)
    ends = {"goal": 0, "collision": 0, "timeout": 0}
    for _ in range(50):
        actions = rng.choice(3, len(seeds), p=[0.2, 0.2, 0.6])
        live = ~g.done
        obs, r, term, trunc = g.step(actions)
        for i in np.flatnonzero(live):
            o, rr, t, tr, _ = envs[i].step(int(actions[i]))
            np.testing.assert_array_equal(obs[i], o, err_msg=f"episode {i}")
            assert (r[i], term[i], trunc[i]) == pytest.approx((rr, t, tr)), f"episode {i}"
            if t or tr:
                ends["collision" if rr < 0 else "goal" if rr > 0 else "timeout"] += 1
        if g.done.all():
            break
    if room.startswith("dynamic"):
        assert ends["collision"] > 0
    assert sum(ends.values()) > 0


def test_twin_evaluation_equals_the_envs():
    bfs = ev.static_bfs_policy("dynamic-8x8")
    ref = ev.evaluate_dynamic(bfs, "dynamic-8x8", obstacle_seeds=2)
    got = rollout("dynamic-8x8", ref.starts, ref.seeds, lambda obs: [bfs(o) for o in obs])
    np.testing.assert_array_equal(got["outcome"], ref.outcome)
    np.testing.assert_array_equal(got["steps"], ref.steps)
    fast = ev.evaluate_dynamic(bfs, "dynamic-8x8", obstacle_seeds=2, batched_policy=lambda obs: [bfs(o) for o in obs])
    np.testing.assert_array_equal(fast.outcome, ref.outcome)
    assert fast.rates() == ref.rates()
    bfs9 = ev.static_bfs_policy("crossing-s9n1")
    lays = R.eval_layouts("crossing-s9n1")[:2]
    a = ev.evaluate_crossing(bfs9, "crossing-s9n1", layouts=lays)
    b = ev.evaluate_crossing(bfs9, "crossing-s9n1", layouts=lays, batched_policy=lambda obs: [bfs9(o) for o in obs])
    np.testing.assert_array_equal(a.steps, b.steps)
    np.testing.assert_array_equal(a.outcome, b.outcome)


def test_twin_is_faster():
    rng = np.random.default_rng(1)
    seeds = list(range(40))
    starts = random_starts("dynamic-16x16", seeds, rng)
    actions = rng.integers(0, 2, (30, len(seeds)))  # turns only: the episodes last
    env = R.make_env("dynamic-16x16")
    t = time.perf_counter()
    for s, seed in zip(starts[:10], seeds[:10]):
        env.reset(seed=seed, options={"start_state": s})
        for a in actions[:, 0]:
            env.step(int(a))
    per_env = (time.perf_counter() - t) / (10 * 30)
    g = BatchedRoomGrid("dynamic-16x16", n=len(seeds))
    g.reset(starts, seeds)
    t = time.perf_counter()
    for a in actions:
        g.step(a)
    per_twin = (time.perf_counter() - t) / (len(seeds) * 30)
    assert per_twin < per_env / 2, (per_twin, per_env)


def test_bad_twin_input():
    with pytest.raises(ValueError, match="has no obstacles"):
        BatchedRoomGrid("empty-8x8")
    g = BatchedRoomGrid("dynamic-8x8", n=2)
    with pytest.raises(ValueError, match="2 start states and 1 seeds"):
        g.reset([[1, 1, 0], [2, 2, 0]], [0])
    with pytest.raises(ValueError, match="is the goal"):
        g.reset([[1, 1, 0], [6, 6, 0]], [0, 1])
    g.reset([[1, 1, 0], [2, 2, 0]], [0, 1])
    with pytest.raises(ValueError, match="action 3 out of range"):
        g.step(np.array([3, 0]))
    with pytest.raises(ValueError, match="shape"):
        g.step(np.array([0]))
