"""The population trainer: batched maths equal to the plain network, members independent of each other
(bit-identical alone and inside a population), per-member resume, the Keras per-sample reading against
a reference loop written the obvious way, and old model files."""
import copy

import numpy as np
import pandas as pd
import pytest
import torch
import torch.nn.functional as F

from hsp_lib.rl.agent import DQNConfig, QNetwork
from hsp_lib.rl.gridworld import start_states
from hsp_lib.rl.popnet import PopulationNet, dense_first_grad
from hsp_lib.rl.training import PopulationTrainer, Trainer, load_model, load_torch_file, train_population

SHORT = dict(size=8, n_episodes=30, checkpoint_every=10, memory=300, learning_starts=64)


def log_of(path):
    return pd.read_csv(path / "log.csv").drop(columns=["wall_s"])


def weights_equal(a, b):
    sa, sb = torch.load(a / "model.pt", weights_only=True), torch.load(b / "model.pt", weights_only=True)
    return set(sa) == set(sb) and all(torch.equal(sa[k], sb[k]) for k in sa)


def random_states(size, n, seed):
    pool = start_states(size)
    return torch.from_numpy(pool[np.random.default_rng(seed).integers(0, len(pool), n)])


@pytest.mark.parametrize("size", [8, 16])
def test_batched_forward_and_gradients_equal_the_plain_network(size):
    """PopulationNet's hand-written pass equals QNetwork (dense forward on observations) and autograd."""
    pop = PopulationNet(size, (512, 256, 64), 3)
    nets = []
    for m in range(3):
        pop.init_member(m, seed=10 + m)
        torch.manual_seed(10 + m)
        nets.append(QNetwork(size))
    s = torch.stack([random_states(size, 64, m) for m in range(3)])
    a = torch.from_numpy(np.random.default_rng(0).integers(0, 3, (3, 64)))
    y = torch.randn(3, 64)
    q_pop, cache = pop.forward(s, keep=True)
    q = q_pop.gather(2, a.unsqueeze(2)).squeeze(2)
    gq = torch.zeros_like(q_pop).scatter_(2, a.unsqueeze(2), (2 * (q - y)).unsqueeze(2))
    gA, gW, gb = pop.backward(gq, cache)
    gW = [dense_first_grad(pop, gA)] + gW
    from hsp_lib.rl.agent import states_to_obs
    for m, net in enumerate(nets):
        obs = torch.from_numpy(states_to_obs(size, s[m].numpy()))
        q_ref = net(obs)
        torch.testing.assert_close(q_pop[m], q_ref, rtol=1e-5, atol=1e-6)
        loss = F.mse_loss(q_ref.gather(1, a[m, :, None]).squeeze(1), y[m], reduction="sum")
        net.zero_grad()
        loss.backward()
        for i, layer in enumerate([net.net[0], net.net[2], net.net[4], net.net[6]]):
            torch.testing.assert_close(gW[i][m], layer.weight.grad, rtol=1e-4, atol=1e-5)
            torch.testing.assert_close(gb[i][m], layer.bias.grad, rtol=1e-4, atol=1e-5)


def test_rmsprop_step_equals_torch_rmsprop():
    """The fused step (dense layers and the structured first layer) against torch.optim.RMSprop driven by
    the dense gradients; a frozen member stays bit-for-bit as it was."""
    size = 8
    pop = PopulationNet(size, (16, 8), 2)
    for m in range(2):
        pop.init_member(m, seed=0)
    torch.manual_seed(0)
    net = QNetwork(size, (16, 8))
    opt = torch.optim.RMSprop(net.parameters(), lr=0.01, alpha=0.95, eps=0.01, foreach=False)
    for step in range(4):
        s = torch.stack([random_states(size, 64, step), random_states(size, 64, 100 + step)])
        s[0, :4] = torch.tensor([6, 6, 1])  # repeats of one cell, and the cell next to the goal
        q, cache = pop.forward(s, keep=True)
        gq = torch.randn_like(q)
        grads = pop.backward(gq, cache)
        gA, gW, gb = grads
        dense = [dense_first_grad(pop, gA)[0], gb[0][0]] + [t for w, b in zip(gW, gb[1:]) for t in (w[0], b[0])]
        for p, g in zip(net.parameters(), dense):
            p.grad = g.clone()
        opt.step()
        pop.rmsprop(grads, 0.01, 0.95, 0.01, frozen=[1] if step == 1 else None)
        for k, v in net.state_dict().items():
            torch.testing.assert_close(pop.member_state(0)[k], v, rtol=1e-6, atol=1e-7)
    before = pop.member_state(1)
    grads = pop.backward(torch.randn_like(q), cache)
    pop.rmsprop(grads, 0.01, 0.95, 0.01, frozen=[1])
    assert all(torch.equal(before[k], v) for k, v in pop.member_state(1).items())


MIXED = [
    DQNConfig(algorithm="dqn", seed=1, **SHORT),
    DQNConfig(algorithm="hsp-dqn", seed=2, gamma=0.99, init="keras", **SHORT),
    DQNConfig(algorithm="hsp-gated", seed=3, loss_reduction="mean", target_update=50, **SHORT),
    DQNConfig(algorithm="dqn", seed=4, loss_reduction="keras_batched", eps_decay=0.99, **{**SHORT, "learning_starts": 100}),
    DQNConfig(algorithm="hsp-dqn", seed=5, loss_reduction="keras_per_sample", **{**SHORT, "n_episodes": 8}),
    DQNConfig(algorithm="dqn", seed=6, train_every=2, bootstrap_timeout=True, batch_size=32, update_on_last_step=False, **SHORT),
    DQNConfig(algorithm="dqn", seed=1, **{**SHORT, "n_episodes": 20}),
    DQNConfig(algorithm="hsp-dqn", seed=8, **{**SHORT, "memory": 500}),
]


@pytest.fixture(scope="module")
def population_runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("pop")
    train_population(MIXED, [root / f"m{i}" for i in range(len(MIXED))], progress=False)
    return root


@pytest.mark.parametrize("i", range(len(MIXED)))
@pytest.mark.slow
def test_member_alone_equals_member_in_a_population_of_8(population_runs, tmp_path, i):
    """Each member's log and final weights: bit-identical trained alone and among 7 others with other configs."""
    Trainer(MIXED[i], tmp_path).train(progress=False)
    pd.testing.assert_frame_equal(log_of(tmp_path), log_of(population_runs / f"m{i}"))
    assert weights_equal(tmp_path, population_runs / f"m{i}")
    assert len(log_of(tmp_path)) == MIXED[i].n_episodes


@pytest.mark.slow
def test_members_with_different_seeds_differ(population_runs):
    assert not log_of(population_runs / "m0").equals(log_of(population_runs / "m5"))


@pytest.mark.slow
def test_killed_population_resumes_to_the_same_result(population_runs, tmp_path):
    cfgs, dirs = MIXED[:3] + MIXED[6:7], [tmp_path / f"m{i}" for i in (0, 1, 2, 6)]
    PopulationTrainer(cfgs, dirs).train(progress=False, stop_after=13)  # "killed" after 13 episodes
    assert load_torch_file(dirs[0] / "checkpoint.pt")["episode"] == 10
    assert not (dirs[0] / "model.pt").exists()
    # resume in another grouping: member 6 alone first (it finishes), then the other three together
    Trainer(cfgs[3], dirs[3]).train(progress=False)
    PopulationTrainer(cfgs[:3], dirs[:3]).train(progress=False)
    for i, d in zip((0, 1, 2, 6), dirs):
        pd.testing.assert_frame_equal(log_of(d), log_of(population_runs / f"m{i}"))
        assert weights_equal(d, population_runs / f"m{i}")


@pytest.mark.slow
def test_population_stopped_on_request_resumes_to_the_same_result(population_runs, tmp_path):
    """A stop request (Ctrl-C) mid-episode: every member ends its episode, its checkpoint is saved there
    (whatever checkpoint_every says), and the resumed population equals the uninterrupted one."""
    from hsp_lib.kit.interrupts import Interrupted

    class StopAfter:  # true after n checks: the trainer checks once per step of the population
        def __init__(self, n):
            self.n = n

        def is_set(self):
            self.n -= 1
            return self.n < 0

    members = (0, 1, 2, 6)
    cfgs, dirs = [MIXED[i] for i in members], [tmp_path / f"m{i}" for i in members]
    with pytest.raises(Interrupted):
        PopulationTrainer(cfgs, dirs).train(progress=False, stop=StopAfter(300))
    episodes = [load_torch_file(d / "checkpoint.pt")["episode"] for d in dirs]
    assert all(e == len(log_of(d)) for e, d in zip(episodes, dirs)) and any(e % 10 for e in episodes), episodes
    PopulationTrainer(cfgs, dirs).train(progress=False)
    for i, d in zip(members, dirs):
        pd.testing.assert_frame_equal(log_of(d), log_of(population_runs / f"m{i}"))
        assert weights_equal(d, population_runs / f"m{i}")


@pytest.mark.slow
def test_same_population_twice_is_bit_identical(population_runs, tmp_path):
    train_population(MIXED[:2], [tmp_path / "a", tmp_path / "b"], progress=False)
    assert weights_equal(tmp_path / "a", population_runs / "m0") and weights_equal(tmp_path / "b", population_runs / "m1")


def test_population_input_errors(tmp_path):
    with pytest.raises(ValueError, match=r"share lr \(the fused optimiser step\)"):
        PopulationTrainer([DQNConfig(size=8), DQNConfig(size=8, lr=0.1)], [tmp_path / "a", tmp_path / "b"])
    with pytest.raises(ValueError, match=r"share rms_eps_in_sqrt"):
        PopulationTrainer([DQNConfig(size=8), DQNConfig(size=8, rms_eps_in_sqrt=True)], [tmp_path / "a", tmp_path / "b"])
    with pytest.raises(ValueError, match="share size"):
        PopulationTrainer([DQNConfig(size=8), DQNConfig(size=16)], [tmp_path / "a", tmp_path / "b"])
    with pytest.raises(ValueError, match="2 configs but 1 folders"):
        PopulationTrainer([DQNConfig(size=8), DQNConfig(size=8)], [tmp_path / "a"])
    with pytest.raises(ValueError, match="share one folder"):
        PopulationTrainer([DQNConfig(size=8), DQNConfig(size=8, seed=1)], [tmp_path / "a", tmp_path / "a"])
    with pytest.raises(ValueError, match="no configs"):
        PopulationTrainer([], [])
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="device 'cuda' is not available"):
            PopulationTrainer([DQNConfig(size=8)], [tmp_path / "a"], device="cuda")
    with pytest.raises(ValueError, match="loss_reduction"):
        DQNConfig(loss_reduction="median")


def test_old_single_run_checkpoint_is_refused_clearly(tmp_path):
    torch.save({"format": "hsp-kit-checkpoint-v1", "config": DQNConfig(size=8, **{k: v for k, v in SHORT.items() if k != "size"}).to_dict()},
               tmp_path / "checkpoint.pt")
    with pytest.raises(ValueError, match=r"checkpoint.pt: a checkpoint of the earlier single-run trainer"):
        Trainer(DQNConfig(**SHORT), tmp_path).train(progress=False)


def test_committed_models_of_the_earlier_trainer_load():
    """The model.pt files in results/ (written by the single-run trainer) load and run unchanged."""
    net, cfg = load_model("results/runs/16x16/hsp-dqn/seed0", size=16)
    pop = PopulationNet(16, cfg.hidden, 1)
    pop.set_member(0, net.state_dict())
    s = random_states(16, 50, 0)
    with torch.no_grad():
        torch.testing.assert_close(pop.forward(s.unsqueeze(0))[0], net.q_states(s), rtol=1e-5, atol=1e-6)


def keras_reference(net, opt, batch, gamma):
    """The Keras DQN template's replay(), written the obvious way: one fit per sample."""
    for s, a, r, s2, done in batch:
        with torch.no_grad():
            target = r if done else r + gamma * net.q_states(s2[None]).max().item()
            target_f = net.q_states(s[None]).clone()
        target_f[0, a] = target
        loss = F.mse_loss(net.q_states(s[None]), target_f)  # Keras 'mse': the mean over the 3 outputs
        opt.zero_grad()
        loss.backward()
        opt.step()


@pytest.mark.parametrize("size", [8, 16])
def test_keras_per_sample_equals_the_reference_loop(size, tmp_path):
    cfg = DQNConfig(size=size, loss_reduction="keras_per_sample", memory=200, batch_size=16, seed=3, lr=0.001)
    tr = PopulationTrainer([cfg], [tmp_path])
    rng = np.random.default_rng(0)
    pool = start_states(size)
    for _ in range(200):  # a replay memory of random transitions, some terminal
        s, s2 = pool[rng.integers(len(pool))], pool[rng.integers(len(pool))]
        a, r, d = np.array([rng.integers(3)]), np.array([rng.random()]), np.array([rng.random() < 0.2])
        tr.memory.push([0], s[None], a, r, s2[None], d)
    torch.manual_seed(cfg.seed)
    net = QNetwork(size)
    opt = torch.optim.RMSprop(net.parameters(), lr=cfg.lr, alpha=cfg.rms_rho, eps=cfg.rms_eps)
    for _ in range(3):  # three environment steps' worth of updates
        idx = copy.deepcopy(tr.members[0].rng).integers(0, tr.mem_len(0), cfg.batch_size)
        mem = tr.memory
        batch = [(mem.s[0, i], int(mem.a[0, i]), float(mem.r[0, i]), mem.s2[0, i], bool(mem.done[0, i])) for i in idx]
        keras_reference(net, opt, batch, cfg.gamma)
        tr.update([0])
    for k, v in net.state_dict().items():
        torch.testing.assert_close(tr.net.member_state(0)[k], v, rtol=1e-5, atol=1e-6)
