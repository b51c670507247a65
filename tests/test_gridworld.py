"""The grid world: the paper's setup on top of the real minigrid EmptyEnv."""
import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from minigrid.envs.empty import EmptyEnv
from minigrid.wrappers import FullyObsWrapper

from hsp_lib.rl import gridworld as gw


def reference_env(size, start):
    """Plain minigrid (no kit code): fixed start, max_steps=50, fully observed."""
    x, y, d = (int(v) for v in start)
    return FullyObsWrapper(EmptyEnv(size=size, agent_start_pos=(x, y), agent_start_dir=d, max_steps=50))


def ref_obs(obs):
    return obs["image"][1:-1, 1:-1].reshape(-1)


@pytest.mark.parametrize("size,n_states,n_obs", [(8, 140, 108), (16, 780, 588)])
def test_sizes_counts(size, n_states, n_obs):
    s = gw.start_states(size)
    assert s.shape == (n_states, 3)
    assert len({tuple(r) for r in s}) == n_states
    assert gw.obs_size(size) == n_obs
    env = gw.HSPEmptyEnv(size=size)
    assert env.observation_space.shape == (n_obs,)
    assert env.action_space.n == 3
    assert env.max_steps == 50


def test_table7_region_counts():
    counts = [len(gw.region_start_states(16, side)) for side in (3, 5, 7, 9, 11, 13, 14)]
    assert counts == [32, 96, 192, 320, 480, 672, 780]
    # regions are nested and anchored at the goal corner
    r3 = gw.region_start_states(16, 3)
    assert r3[:, :2].min() == 12 and r3[:, :2].max() == 14
    assert {tuple(r) for r in r3} <= {tuple(r) for r in gw.region_start_states(16, 5)}


@pytest.mark.parametrize("size", [8, 16])
def test_state_index_matches_enumeration(size):
    s = gw.start_states(size)
    np.testing.assert_array_equal(gw.state_index(size, s), np.arange(len(s)))


@pytest.mark.parametrize("size", [8, 16])
def test_check_env(size):
    check_env(gw.HSPEmptyEnv(size=size), skip_render_check=True)
    check_env(gym.make(gw.ENV_IDS[size]).unwrapped, skip_render_check=True)


@pytest.mark.parametrize("size", [8, 16])
def test_two_envs_one_seed_step_identically(size):
    a, b = gw.HSPEmptyEnv(size=size), gw.HSPEmptyEnv(size=size)
    rng = np.random.default_rng(0)
    for episode in range(5):
        oa, _ = a.reset(seed=100 + episode)
        ob, _ = b.reset(seed=100 + episode)
        np.testing.assert_array_equal(oa, ob)
        for act in rng.integers(0, 3, 60):
            ra, rb = a.step(int(act)), b.step(int(act))
            np.testing.assert_array_equal(ra[0], rb[0])
            assert ra[1:4] == rb[1:4]
            if ra[2] or ra[3]:
                break
    # a different seed gives a different start sequence
    starts = {gw.HSPEmptyEnv(size=size).reset(seed=s)[0].tobytes() for s in range(20)}
    assert len(starts) > 5


def test_random_start_is_uniform_over_all_states():
    env = gw.HSPEmptyEnv(size=8)
    env.reset(seed=0)
    seen = {}
    for _ in range(4000):
        env.reset()
        seen[env.state] = seen.get(env.state, 0) + 1
    assert len(seen) == 140
    assert set(seen) == {tuple(int(v) for v in r) for r in gw.start_states(8)}
    assert max(seen.values()) < 3 * 4000 / 140


def test_start_state_control():
    env = gw.HSPEmptyEnv(size=16, start_state=(3, 4, 2))
    env.reset(seed=1)
    assert env.state == (3, 4, 2)
    env.reset(options={"start_state": (5, 6, 1)})
    assert env.state == (5, 6, 1)
    pool = gw.region_start_states(16, 3)
    got = set()
    for i in range(200):
        env.reset(seed=i, options={"start_states": pool})
        got.add(env.state)
    assert got == {tuple(int(v) for v in r) for r in pool}
    env2 = gw.HSPEmptyEnv(size=16, start_states=pool)
    for i in range(50):
        env2.reset(seed=i)
        assert env2.state in got
    # the gymnasium.make route takes the same arguments
    env3 = gym.make(gw.ENV_IDS[8], start_state=(1, 1, 0))
    env3.reset(seed=0)
    assert env3.unwrapped.state == (1, 1, 0)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"size": 10}, "unsupported grid size 10"),
        ({"size": 16, "start_state": (0, 3, 0)}, r"start cell \(0, 3\) is on the wall"),
        ({"size": 16, "start_state": (14, 14, 0)}, r"start cell \(14, 14\) is the goal"),
        ({"size": 8, "start_state": (1, 1, 4)}, "start direction 4 out of range"),
        ({"size": 8, "start_state": (1, 7, 0)}, r"start cell \(1, 7\) is on the wall"),
        ({"size": 8, "start_states": [[6, 6, 0]]}, r"start cell \(6, 6\) is the goal"),
        ({"size": 8, "max_steps": 0}, "max_steps 0"),
    ],
)
def test_bad_constructor_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gw.HSPEmptyEnv(**kwargs)


def test_bad_reset_and_action():
    env = gw.HSPEmptyEnv(size=8)
    with pytest.raises(ValueError, match="start direction -1"):
        env.reset(options={"start_state": (2, 2, -1)})
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"start_pos": (2, 2)})
    env.reset(seed=0)
    for bad in (3, -1, 6, 2.5, "2", True):
        with pytest.raises(ValueError, match="action"):
            env.step(bad)
    env.step(np.int64(2))  # numpy integers are fine


def test_every_start_state_matches_plain_minigrid():
    """Observation of every start state equals minigrid's own FullyObsWrapper encoding."""
    for size in gw.SIZES:
        env = gw.HSPEmptyEnv(size=size)
        for s in gw.start_states(size):
            obs, _ = env.reset(options={"start_state": s})
            ref, _ = reference_env(size, s).reset(seed=0)
            np.testing.assert_array_equal(obs, ref_obs(ref))
            np.testing.assert_array_equal(obs, gw.minigrid_full_obs(env))


def test_obs_index_and_channels():
    env = gw.HSPEmptyEnv(size=16)
    obs, _ = env.reset(options={"start_state": (2, 5, 3)})
    i = gw.obs_index(16, 2, 5, 0)
    assert tuple(obs[i : i + 3]) == (10, 0, 3)  # agent, red, direction
    g = gw.obs_index(16, 14, 14, 0)
    assert tuple(obs[g : g + 3]) == (8, 1, 0)  # goal, green
    assert gw.obs_index(16, 14, 14, 2) == 587


def test_reward_formula():
    np.testing.assert_allclose(gw.success_reward(np.array([1, 25, 50])), [0.982, 0.55, 0.1])
    env = gw.HSPEmptyEnv(size=8, start_state=(5, 6, 0))  # one step left of the goal, facing it
    env.reset(seed=0)
    _, r, term, trunc, _ = env.step(2)
    assert term and not trunc and r == pytest.approx(1 - 0.9 / 50)


def test_timeout_gives_zero_and_truncates_at_50():
    env = gw.HSPEmptyEnv(size=16, start_state=(1, 1, 0))
    env.reset(seed=0)
    for t in range(1, 51):
        _, r, term, trunc, _ = env.step(0)
        assert r == 0 and not term
        assert trunc == (t == 50)


@pytest.mark.parametrize("size", [8, 16])
def test_bfs_optimum(size):
    d = gw.optimal_steps(size)
    s = gw.start_states(size)
    gx, gy = gw.goal_cell(size)
    assert d.min() == 1
    # Facing the goal from an adjacent cell: one step.  Agent at (1,1) facing right on 8x8:
    # 5 forward, turn right, 5 forward = 11.
    k = gw.state_index(size, np.array([[1, 1, 0]]))[0]
    assert d[k] == 2 * (size - 3) + 1
    # Lower bound: Manhattan distance; at most Manhattan + 2 turns.
    manhattan = (gx - s[:, 0]) + (gy - s[:, 1])
    assert (d >= manhattan).all() and (d <= manhattan + 2).all()
    # Brute-force check of the BFS against exhaustive search on the real env for a sample.
    env = gw.HSPEmptyEnv(size=size)
    rng = np.random.default_rng(1)
    for idx in rng.choice(len(s), 6, replace=False):
        assert _brute_force_shortest(env, s[idx]) == d[idx]


def _brute_force_shortest(env, start):
    from collections import deque

    env.reset(options={"start_state": start})
    q = deque([(tuple(start), 0)])
    seen = {tuple(start)}
    while q:
        st, k = q.popleft()
        for a in range(3):
            env.reset(options={"start_state": st})
            env.step(a)
            if env.unwrapped.agent_pos == gw.goal_cell(env.size):
                return k + 1
            if env.state not in seen:
                seen.add(env.state)
                q.append((env.state, k + 1))
    raise AssertionError("goal unreachable")
