"""The paper's network, its fast path, and the config."""
import numpy as np
import pytest
import torch

from hsp_lib.rl import gridworld as gw
from hsp_lib.rl.agent import DQNConfig, QNetwork, fields_doc, states_to_obs


def test_parameter_count_table5():
    assert QNetwork(16).n_params() == 449_539
    layers = [m for m in QNetwork(16).net if isinstance(m, torch.nn.Linear)]
    assert [(l.in_features, l.out_features) for l in layers] == [(588, 512), (512, 256), (256, 64), (64, 3)]
    assert [l.weight.numel() + l.bias.numel() for l in layers] == [301_568, 131_328, 16_448, 195]
    assert QNetwork(8).net[0].in_features == 108


def test_states_to_obs_matches_env():
    env = gw.HSPEmptyEnv(size=16)
    s = gw.start_states(16)
    obs = states_to_obs(16, s)
    for i in range(0, len(s), 37):
        o, _ = env.reset(options={"start_state": s[i]})
        np.testing.assert_array_equal(obs[i], o)


@pytest.mark.parametrize("size", [8, 16])
def test_fast_path_equals_dense_network(size):
    torch.manual_seed(size)
    net = QNetwork(size)
    s = gw.start_states(size)
    # include a state with the agent on the goal cell (the last transition of a successful episode)
    gx, gy = gw.goal_cell(size)
    states = np.concatenate([s, [[gx, gy, 1]]])
    obs = states_to_obs(size, states)
    dense = net(torch.from_numpy(obs))
    fast = net.q_states(torch.from_numpy(states))
    torch.testing.assert_close(fast, dense, rtol=1e-5, atol=1e-6)
    # gradients of a DQN-style loss are equal too
    idx = np.random.default_rng(0).integers(0, len(states), 64)
    a = torch.randint(0, 3, (64,))
    y = torch.rand(64)
    g_dense = torch.autograd.grad(((net(torch.from_numpy(obs[idx])).gather(1, a[:, None]).squeeze(1) - y) ** 2).mean(), list(net.parameters()))
    g_fast = torch.autograd.grad(((net.q_states(torch.from_numpy(states[idx])).gather(1, a[:, None]).squeeze(1) - y) ** 2).mean(), list(net.parameters()))
    for gd, gf in zip(g_dense, g_fast):
        torch.testing.assert_close(gf, gd, rtol=1e-4, atol=1e-7)


def test_config_defaults_are_the_papers():
    c = DQNConfig()
    assert (c.lr, c.rms_rho, c.rms_eps, c.memory, c.batch_size) == (0.00025, 0.95, 0.01, 2000, 64)
    assert (c.eps_start, c.eps_decay, c.eps_min, c.max_steps, c.n_episodes, c.hidden) == (1.0, 0.9995, 0.001, 50, 8000, (512, 256, 64))
    doc = fields_doc()
    assert set(doc) == set(c.to_dict()) and all(doc.values())
    assert DQNConfig.from_dict(c.to_dict()) == c


@pytest.mark.parametrize("field,value,match", [
    ("n_episodes", -5, "'n_episodes' = -5"),
    ("memory", 0, "'memory' = 0"),
    ("gamma", 1.5, "'gamma' = 1.5"),
    ("algorithm", "ppo", "'algorithm' = 'ppo'"),
    ("size", 12, "unsupported grid size 12"),
    ("batch_size", 5000, "must not exceed memory"),
    ("target_update", -1, "'target_update' = -1"),
])
def test_config_rejects_bad_values(field, value, match):
    with pytest.raises(ValueError, match=match):
        DQNConfig(**{field: value})


def test_config_rejects_unknown_field():
    with pytest.raises(ValueError, match=r"my.json: unknown DQNConfig field\(s\) \['gama'\]"):
        DQNConfig.from_dict({"gama": 0.9}, source="my.json")
