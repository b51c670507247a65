"""The fused update and the acting pass as one C++ call each: the same bits as the fused step op by op from Python."""
import json

import numpy as np
import pytest
import torch

from hsp_lib.rl import rmsprop_kernel
from hsp_lib.rl.agent import DQNConfig
from hsp_lib.rl.gridworld import start_states
from hsp_lib.rl.popnet import PopulationNet
from hsp_lib.rl.training import PopulationTrainer


def _kernel_or_skip():
    kernel = rmsprop_kernel.kernel()
    if kernel is None:
        pytest.skip("the C++ loops could not be built here (no C++ compiler or ninja): the torch operations run")
    return kernel


def _states(size, n, seed):
    pool = start_states(size)
    return torch.from_numpy(pool[np.random.default_rng(seed).integers(0, len(pool), n)])


def _train(tmp_path, one_call, monkeypatch, calls, eps_in_sqrt):
    """A population of three (DQN and HSP-DQN, 'sum' and 'keras_batched' losses, no target networks) trained
    with the one-call step on or off; the number of one-call updates and acting passes go to ``calls``."""
    net_step, net_q = PopulationNet.dqn_step, PopulationNet.q_values

    def counted_step(self, *args, **kwargs):
        out = net_step(self, *args, **kwargs)
        calls["step"] += out is not None
        return out

    def counted_q(self, *args, **kwargs):
        out = net_q(self, *args, **kwargs)
        calls["q"] += out is not None
        return out

    monkeypatch.setattr(PopulationNet, "dqn_step", counted_step)
    monkeypatch.setattr(PopulationNet, "q_values", counted_q)
    short = dict(size=8, n_episodes=10, checkpoint_every=5, memory=300, learning_starts=64, eps_decay=0.99,
                 rms_eps_in_sqrt=eps_in_sqrt)
    cfgs = [DQNConfig(algorithm="dqn", seed=0, loss_reduction="sum", **short),
            DQNConfig(algorithm="hsp-dqn", seed=1, loss_reduction="keras_batched", eps_decay_per="update", **short),
            DQNConfig(algorithm="dqn", seed=2, loss_reduction="keras_batched", eps_decay_per="update", **short)]
    dirs = [tmp_path / f"{'on' if one_call else 'off'}{i}" for i in range(3)]
    tr = PopulationTrainer(cfgs, dirs)
    tr.one_call = one_call
    tr.train(progress=False)
    logs = [[line.rsplit(",", 1)[0] for line in (d / "log.csv").read_text().splitlines()] for d in dirs]  # less wall_s
    weights = [t.clone() for t in tr.net.A + tr.net.W + tr.net.b + tr.net.vA + tr.net.vW + tr.net.vb]
    return logs, weights, [json.loads((d / "summary.json").read_text())["arithmetic"] for d in dirs]


@pytest.mark.parametrize("eps_in_sqrt", [False, True], ids=["sqrt(v) + eps", "sqrt(v + eps)"])
def test_a_population_trained_with_the_one_call_step_has_the_bits_of_the_step_op_by_op(tmp_path, monkeypatch,
                                                                                       eps_in_sqrt):
    _kernel_or_skip()
    calls = {"step": 0, "q": 0}
    logs_on, w_on, arith_on = _train(tmp_path, True, monkeypatch, calls, eps_in_sqrt)
    used = dict(calls)
    logs_off, w_off, arith_off = _train(tmp_path, False, monkeypatch, calls, eps_in_sqrt)
    assert used["step"] > 100 and used["q"] > 100  # the one-call path really trained the first population
    assert calls == used  # and not the second
    assert logs_on == logs_off and arith_on == arith_off
    assert all(torch.equal(a, b) for a, b in zip(w_on, w_off))


def _net(size=16, n=3, hidden=(48, 16)):
    net = PopulationNet(size, hidden, n)
    for m in range(n):
        net.init_member(m, seed=m)
    return net


def test_the_acting_pass_gives_the_room_and_q_values_of_room_and_forward():
    _kernel_or_skip()
    net = _net()
    s = torch.stack([_states(16, 5, m) for m in range(3)])
    s[0, :2] = torch.tensor([14, 14, 1])  # the cell beside the goal
    room, q = net.q_values(s)
    assert torch.equal(room, net.room(net.A, net.b[0])) and torch.equal(q, net.forward(s))
    one = s[:, :1].contiguous()  # the greedy action's batch of one
    assert torch.equal(net.q_values(one)[1], net.forward(one))


@pytest.mark.parametrize("with_room,eps_in_sqrt", [(False, False), (True, False), (True, True)],
                         ids=["room computed", "room given", "sqrt(v + eps)"])
def test_one_update_in_one_call_gives_the_bits_of_the_fused_step_op_by_op(with_room, eps_in_sqrt):
    _kernel_or_skip()
    nets = [_net(), _net()]
    gen = torch.Generator().manual_seed(3)
    gamma, scale = torch.tensor([0.95, 0.9, 0.99]), torch.tensor([2.0, 2 / 3, 2 / 64])
    for step in range(4):
        s = torch.stack([_states(16, 32, 10 * step + m) for m in range(3)])
        s2 = torch.stack([_states(16, 32, 10 * step + m + 5) for m in range(3)])
        s[1, :4] = torch.tensor([3, 5, 2])  # repeats: several rows of one cell
        a = torch.randint(0, 3, (3, 32), generator=gen)
        r = torch.rand(3, 32, generator=gen) * (torch.rand(3, 32, generator=gen) > 0.8)
        done = (r > 0).float()
        one = nets[0]
        room = one.room(one.A, one.b[0]) if with_room else None
        sq = one.dqn_step(s, a, r, s2, done, gamma, scale, 1e-3, 0.95, 0.01, room, eps_in_sqrt)
        two = nets[1]  # the same ops from Python (Trainer._batched_step's fused branch)
        q_both, cache = two.forward(torch.cat([s, s2], 1), keep=True)
        q_all, cache = q_both[:, :32], two.head(cache, 32)
        y = r + gamma.unsqueeze(1) * q_both[:, 32:].max(2).values * (1 - done)
        err = q_all.gather(2, a.unsqueeze(2)).squeeze(2) - y
        gq = torch.zeros_like(q_all).scatter_(2, a.unsqueeze(2), (scale.unsqueeze(1) * err).unsqueeze(2))
        two.rmsprop(two.backward(gq, cache, fused=True), 1e-3, 0.95, 0.01, eps_in_sqrt=eps_in_sqrt)
        assert sq is not None and torch.equal(sq, (err * err).sum(1))
        for name in ("A", "W", "b", "vA", "vW", "vb"):
            assert all(torch.equal(x, z) for x, z in zip(getattr(one, name), getattr(two, name))), (step, name)


def test_the_one_call_step_refuses_what_it_does_not_compute_and_touches_nothing():
    kernel = _kernel_or_skip()
    net = _net(n=2)
    s, s2 = torch.stack([_states(16, 8, m) for m in range(2)]), torch.stack([_states(16, 8, m + 2) for m in range(2)])
    a, r, done = torch.zeros(2, 8, dtype=torch.long), torch.zeros(2, 8), torch.zeros(2, 8)
    gamma, scale = torch.full((2,), 0.95), torch.full((2,), 2.0)
    before = [t.clone() for t in net.A + net.W + net.b + net.vA + net.vW + net.vb]

    def untouched():
        return all(torch.equal(x, y) for x, y in zip(net.A + net.W + net.b + net.vA + net.vW + net.vb, before))

    assert net.dqn_step(s, a.int(), r, s2, done, gamma, scale, 1e-3, 0.95, 0.01) is None  # int32 actions
    assert net.dqn_step(s, a + 3, r, s2, done, gamma, scale, 1e-3, 0.95, 0.01) is None  # an action past the last
    assert net.dqn_step(s, a, r, s2, done, gamma[:1], scale, 1e-3, 0.95, 0.01) is None  # one discount for two
    assert net.dqn_step(s, a, r, s2, done, gamma, scale, 1e-3, 0.95, 1e-13) is None  # eps where the clamp is not exact
    assert untouched()
    both = torch.cat([s, s2], 1)
    cell, flat, table = net.cells_of(both)
    assert kernel.dqn_step_(net.A, net.W, net.b, net.vA, net.vW, net.vb, net.base, net.nz, net.dense, torch.empty(0),
                            cell, flat + 10_000, table, a, r, done, gamma, scale, net.offsets, 1e-3, 0.95, 0.01,
                            False) is None
    assert kernel.q_values_(net.A, net.W[:0], net.b, net.base, net.nz, net.dense, cell, flat, table) == []
    assert untouched()
    net.enable_targets()  # a target network: the bootstrap is not the online network's
    assert net.dqn_step(s, a, r, s2, done, gamma, scale, 1e-3, 0.95, 0.01) is None and untouched()
