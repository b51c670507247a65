"""The numpy twin must equal the minigrid env: observations, transitions, rewards, flags."""
import numpy as np
import pytest
from test_gridworld import ref_obs, reference_env

from hsp_lib.rl import gridworld as gw
from hsp_lib.rl.fastgrid import BatchedGrid, rollout


@pytest.mark.parametrize("size", [8, pytest.param(16, marks=pytest.mark.slow)])
def test_twin_equals_minigrid_on_every_start_and_random_actions(size):
    starts = gw.start_states(size)
    n = len(starts)
    rng = np.random.default_rng(size)
    # 55 > max_steps, biased to forward so many episodes reach the goal before the timeout.
    actions = rng.choice(3, size=(n, 55), p=[0.2, 0.2, 0.6])
    twin = BatchedGrid(size, n)
    tobs = twin.reset(starts)
    n_goal = n_timeout = 0
    for i, s in enumerate(starts):
        ref = reference_env(size, s)
        robs, _ = ref.reset(seed=0)
        np.testing.assert_array_equal(tobs[i], ref_obs(robs))
    # step the minigrid envs one by one, the twin as a batch, and compare at every step
    refs = [reference_env(size, s) for s in starts]
    for r in refs:
        r.reset(seed=0)
    ended = np.zeros(n, bool)
    for t in range(55):
        tobs, trew, tterm, ttrunc = twin.step(actions[:, t])
        for i in np.flatnonzero(~ended):
            robs, rrew, rterm, rtrunc, _ = refs[i].step(int(actions[i, t]))
            np.testing.assert_array_equal(tobs[i], ref_obs(robs), err_msg=f"start {starts[i]} step {t}")
            assert trew[i] == rrew, (starts[i], t)
            assert (tterm[i], ttrunc[i]) == (rterm, rtrunc), (starts[i], t)
            u = refs[i].unwrapped
            assert tuple(twin.states[i]) == (*u.agent_pos, u.agent_dir)
            if rterm or rtrunc:
                ended[i] = True
                n_goal += rterm
                n_timeout += rtrunc and not rterm
        assert (twin.done == ended).all()
    assert ended.all()
    assert n_goal > 0.05 * n and n_timeout > 0  # both endings were exercised


def test_twin_is_frozen_after_done():
    g = BatchedGrid(8, 1)
    g.reset([[5, 6, 0]])
    _, r, term, _ = g.step(np.array([2]))
    assert term[0] and r[0] > 0
    obs_before = g.observe()
    _, r, term, trunc = g.step(np.array([2]))
    assert r[0] == 0 and not term[0] and not trunc[0]
    np.testing.assert_array_equal(obs_before, g.observe())


def test_twin_bad_input():
    g = BatchedGrid(16, 2)
    with pytest.raises(ValueError, match=r"start cell \(14, 14\) is the goal"):
        g.reset([[1, 1, 0], [14, 14, 1]])
    with pytest.raises(ValueError, match="2 start states"):
        BatchedGrid(16, 3).reset([[1, 1, 0], [1, 2, 0]])
    g.reset([[1, 1, 0], [1, 2, 0]])
    with pytest.raises(ValueError, match="action 3 out of range"):
        g.step(np.array([0, 3]))
    with pytest.raises(ValueError, match="shape"):
        g.step(np.array([0]))
    with pytest.raises(ValueError, match="unsupported grid size 12"):
        BatchedGrid(12, 1)


@pytest.mark.parametrize("size", [8, 16])
def test_bfs_policy_reaches_goal_in_optimal_steps(size):
    """A policy that follows the BFS distances gives exactly the optimum on the twin."""
    nxt, goal = gw.transition_table(size)
    dist = gw.optimal_steps(size)
    starts = gw.start_states(size)
    pad = np.append(dist, 0)  # index -1 (the goal) has distance 0

    def policy(obs):
        # decode (x, y, dir) from the observation's agent cell
        n = size - 2
        img = obs.reshape(len(obs), n, n, 3)
        idx = np.argmax(img[..., 0].reshape(len(obs), -1) == 10, axis=1)
        x, y = idx // n + 1, idx % n + 1
        d = img.reshape(len(obs), -1, 3)[np.arange(len(obs)), idx, 2]
        k = gw.state_index(size, np.stack([x, y, d], 1))
        return np.argmin(pad[nxt[k]] + np.where(goal[k], -1, 0), axis=1)

    out = rollout(size, starts, policy)
    assert out["success"].all()
    np.testing.assert_array_equal(out["steps"], dist)
    np.testing.assert_allclose(out["reward"], gw.success_reward(dist))
