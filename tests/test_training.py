"""Training loop: determinism, resuming, checkpoints and their bad inputs."""
import json
import shutil

import pandas as pd
import pytest
import torch

from hsp_lib.rl.agent import DQNConfig
from hsp_lib.rl.training import Trainer, load_model, load_torch_file

SHORT = dict(size=8, n_episodes=24, checkpoint_every=8, memory=300, learning_starts=64)


def log_without_time(path):
    return pd.read_csv(path).drop(columns=["wall_s"])


@pytest.mark.parametrize("algorithm", ["dqn", "hsp-dqn"])
@pytest.mark.slow
def test_same_seed_gives_bit_identical_logs(tmp_path, algorithm):
    cfg = DQNConfig(algorithm=algorithm, seed=3, **SHORT)
    Trainer(cfg, tmp_path / "a").train(progress=False)
    Trainer(cfg, tmp_path / "b").train(progress=False)
    pd.testing.assert_frame_equal(log_without_time(tmp_path / "a" / "log.csv"), log_without_time(tmp_path / "b" / "log.csv"))
    sa = torch.load(tmp_path / "a" / "model.pt", weights_only=True)
    sb = torch.load(tmp_path / "b" / "model.pt", weights_only=True)
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    assert (tmp_path / "a" / "log.csv").read_text().count("\n") == 25
    other = DQNConfig(algorithm=algorithm, seed=4, **SHORT)
    Trainer(other, tmp_path / "c").train(progress=False)
    assert not log_without_time(tmp_path / "c" / "log.csv").equals(log_without_time(tmp_path / "a" / "log.csv"))


@pytest.mark.slow
def test_killed_run_resumes_to_the_same_result(tmp_path):
    cfg = DQNConfig(algorithm="hsp-gated", gate_window=5, gate_threshold=0.2, seed=1, **SHORT)
    Trainer(cfg, tmp_path / "full").train(progress=False)
    # a run "killed" after 13 episodes: its last checkpoint is at episode 8, the log has 13 rows
    Trainer(cfg, tmp_path / "killed").train(progress=False, stop_after=13)
    assert len(pd.read_csv(tmp_path / "killed" / "log.csv")) == 13
    assert not (tmp_path / "killed" / "model.pt").exists()
    state = load_torch_file(tmp_path / "killed" / "checkpoint.pt")
    assert state["episode"] == 8
    Trainer(cfg, tmp_path / "killed").train(progress=False)  # resumes from episode 8
    pd.testing.assert_frame_equal(log_without_time(tmp_path / "killed" / "log.csv"), log_without_time(tmp_path / "full" / "log.csv"))
    a = torch.load(tmp_path / "full" / "model.pt", weights_only=True)
    b = torch.load(tmp_path / "killed" / "model.pt", weights_only=True)
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_resume_refuses_a_different_config(tmp_path):
    cfg = DQNConfig(algorithm="dqn", **SHORT)
    Trainer(cfg, tmp_path).train(progress=False, stop_after=8)
    with pytest.raises(ValueError, match=r"different config \{'gamma'"):
        Trainer(DQNConfig(algorithm="dqn", gamma=0.5, **SHORT), tmp_path).train(progress=False)


@pytest.fixture(scope="module")
def trained8(tmp_path_factory):
    d = tmp_path_factory.mktemp("run8")
    Trainer(DQNConfig(algorithm="dqn", **SHORT), d).train(progress=False)
    return d


def test_load_model_round_trip(trained8):
    net, cfg = load_model(trained8, size=8)
    assert cfg.size == 8 and net.net[0].in_features == 108


def test_checkpoint_from_the_other_grid_size(trained8, tmp_path):
    with pytest.raises(ValueError, match=r"trained on the 8x8 grid, not 16x16"):
        load_model(trained8, size=16)
    # weights of 8x8 under a config claiming 16x16: named tensor shapes, not a raw mismatch traceback
    bad = tmp_path / "bad"
    shutil.copytree(trained8, bad)
    cfg = json.loads((bad / "config.json").read_text())
    cfg["size"] = 16
    (bad / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(ValueError, match=r"model.pt: tensor net.0.weight has shape \(512, 108\).*input 108.*16x16"):
        load_model(bad)


@pytest.mark.parametrize("corruption", ["truncated", "foreign", "text"])
def test_corrupt_model_file(trained8, tmp_path, corruption):
    bad = tmp_path / corruption
    shutil.copytree(trained8, bad)
    p = bad / "model.pt"
    if corruption == "truncated":
        p.write_bytes(p.read_bytes()[:1000])
    elif corruption == "foreign":
        torch.save({"something": torch.zeros(3)}, p)
    else:
        p.write_text("hello")
    with pytest.raises(ValueError, match=str(p)):
        load_model(bad)


def test_config_file_errors(trained8, tmp_path):
    bad = tmp_path / "cfg"
    shutil.copytree(trained8, bad)
    cfg = json.loads((bad / "config.json").read_text())
    (bad / "config.json").write_text(json.dumps(cfg | {"n_episodes": -3}))
    with pytest.raises(ValueError, match="'n_episodes' = -3"):
        load_model(bad)
    (bad / "config.json").write_text(json.dumps(cfg | {"learning_rate": 0.1}))
    with pytest.raises(ValueError, match=r"config.json: unknown DQNConfig field\(s\) \['learning_rate'\]"):
        load_model(bad)
    (bad / "config.json").write_text("{not json")
    with pytest.raises(ValueError, match="config.json: not valid JSON"):
        load_model(bad)
    with pytest.raises(FileNotFoundError, match="config.json: missing"):
        load_model(tmp_path / "nowhere")


@pytest.mark.slow
def test_epsilon_schedule_in_log(tmp_path):
    cfg = DQNConfig(algorithm="hsp-dqn", size=8, n_episodes=505, checkpoint_every=505, memory=200,
                    learning_starts=10 ** 9)  # no updates: this test is about epsilon and levels only
    Trainer(cfg, tmp_path).train(progress=False)
    log = pd.read_csv(tmp_path / "log.csv")
    assert log.epsilon.iloc[0] == 1.0
    assert log.epsilon.iloc[499] == pytest.approx(0.9995 ** 499, rel=1e-5)
    assert log.epsilon.iloc[500] == 0.8  # raised when level 2 opens (episode 501)
    assert log.level.iloc[499] == 1 and log.level.iloc[500] == 2


@pytest.mark.slow
def test_epsilon_decays_per_update_when_asked(tmp_path):
    """``eps_decay_per="update"`` (reading (f)): epsilon is multiplied once per gradient update, so each
    episode starts at 0.9995 ** (updates so far); no update, no decay (unlike the per-episode schedule)."""
    cfg = DQNConfig(algorithm="dqn", size=8, n_episodes=40, checkpoint_every=40, memory=200, batch_size=16,
                    learning_starts=100, hidden=(16,), eps_decay_per="update")
    Trainer(cfg, tmp_path).train(progress=False)
    log = pd.read_csv(tmp_path / "log.csv")
    steps_before = log.steps.cumsum().shift(fill_value=0)
    updates_before = (steps_before - 100 + 1).clip(lower=0)  # the first update comes at the 100th transition
    expected = [max(0.001, 0.9995 ** int(u)) for u in updates_before]
    assert log.epsilon.tolist() == pytest.approx(expected, rel=1e-5)
    assert log.epsilon.iloc[0] == 1.0 and log.epsilon.iloc[-1] < 0.9995 ** 40  # faster than per episode here
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["final_epsilon"] == pytest.approx(max(0.001, 0.9995 ** summary["updates"]), rel=1e-9)
    with pytest.raises(ValueError, match="eps_decay_per"):
        DQNConfig(eps_decay_per="step")


@pytest.mark.parametrize("content,problem", [
    ([], "must be a JSON object of DQNConfig fields, got list"),
    (None, "must be a JSON object of DQNConfig fields, got NoneType"),
    ({"lr": "fast"}, "field 'lr' = 'fast' must be a number"),
    ({"lr": float("nan")}, "field 'lr' = nan must be finite"),
    ({"size": "16"}, "field 'size' = '16' must be an integer"),
    ({"hidden": [512, "x"]}, "field 'hidden' = \\[512, 'x'\\] must be a non-empty list of positive integers"),
    ({"hidden": []}, "field 'hidden' = \\[\\] must be a non-empty list"),
    ({"bootstrap_timeout": 1}, "field 'bootstrap_timeout' = 1 must be true or false"),
    ({"algorithm": "a2c"}, "config.json: DQNConfig field 'algorithm' = 'a2c': must be 'dqn'"),
])
def test_bad_config_values_name_the_file_and_the_field(trained8, tmp_path, content, problem):
    bad = tmp_path / "cfg"
    shutil.copytree(trained8, bad)
    cfg = json.loads((bad / "config.json").read_text())
    (bad / "config.json").write_text(json.dumps(cfg | content if isinstance(content, dict) else content))
    with pytest.raises(ValueError, match=f"{bad / 'config.json'}: .*{problem}" if "config.json:" not in problem
                       else problem):
        load_model(bad)


@pytest.mark.parametrize("kind", ["non_tensor", "integer", "nan", "inf"])
def test_bad_weights_name_the_file_and_the_tensor(trained8, tmp_path, kind):
    bad = tmp_path / kind
    shutil.copytree(trained8, bad)
    state = torch.load(bad / "model.pt", weights_only=True)
    k = "net.0.weight"
    state[k] = {"non_tensor": lambda t: t.tolist(), "integer": lambda t: t.long(),
                "nan": lambda t: torch.full_like(t, float("nan")), "inf": lambda t: t.index_fill(0, torch.tensor([3]), float("inf"))}[kind](state[k])
    torch.save(state, bad / "model.pt")
    want = {"non_tensor": "entry 'net.0.weight' is a list, not a tensor", "integer": "dtype torch.int64, not floating",
            "nan": "holds 55296 NaN or infinite value", "inf": "holds 108 NaN or infinite value"}[kind]
    with pytest.raises(ValueError, match=f"{bad / 'model.pt'}: .*{want}"):
        load_model(bad)


def test_training_leaves_the_callers_torch_settings_as_they_were(tmp_path):
    """A Lab kernel that trains keeps its own thread count and denormal handling (training sets its own)."""
    from hsp_lib.kit.machine import flush_denormal_enabled

    before = torch.get_num_threads()
    torch.set_num_threads(2)
    torch.set_flush_denormal(False)
    try:
        tiny = DQNConfig(size=8, algorithm="dqn", n_episodes=3, checkpoint_every=3)
        tr = Trainer(tiny, tmp_path)
        assert torch.get_num_threads() == 2 and not flush_denormal_enabled()  # constructing changes nothing
        summary = tr.train(progress=False)
        assert summary["machine"]["threads"] == 1  # it trained on one thread...
        assert torch.get_num_threads() == 2 and not flush_denormal_enabled()  # ...and restored the caller's
        torch.set_flush_denormal(True)
        Trainer(tiny, tmp_path / "b").train(progress=False)
        assert flush_denormal_enabled()
    finally:
        torch.set_num_threads(before)
        torch.set_flush_denormal(False)


@pytest.mark.parametrize("algorithm,resets,raised", [
    ("dqn", "schedule", True), pytest.param("dqn", "levels", False, marks=pytest.mark.slow),
    pytest.param("hsp-dqn", "levels", True, marks=pytest.mark.slow), ("hsp-dqn", "none", False)])
def test_epsilon_resets_follow_eps_resets_not_the_starts(tmp_path, monkeypatch, algorithm, resets, raised):
    """The factorial's two new cells: DQN with HSP's resets, HSP-DQN without them (a short schedule here)."""
    from hsp_lib.rl import curriculum
    from hsp_lib.rl.curriculum import Level

    monkeypatch.setitem(curriculum.PAPER_SCHEDULES, 8, (Level(1, 3), Level(4, 5), Level(7, 6)))
    cfg = DQNConfig(size=8, algorithm=algorithm, n_episodes=8, eps_start=0.5, eps_resets=resets, checkpoint_every=8)
    Trainer(cfg, tmp_path).train(progress=False)
    log = pd.read_csv(tmp_path / "log.csv")
    at = log.set_index("episode").epsilon
    assert (at[[2, 3]] <= 0.5).all()
    assert (at[[4, 7]] >= 0.8).all() if raised else (at <= 0.5).all()
    if algorithm == "hsp-dqn":  # the curriculum opens its levels either way
        assert log.level.tolist() == [1, 1, 1, 2, 2, 2, 3, 3]


def test_epsilon_reset_rule():
    from hsp_lib.rl.training import epsilon_reset_due

    assert [e for e in range(1, 3001) if epsilon_reset_due(DQNConfig(size=8, eps_resets="schedule"), e, False)] == [501, 1001]
    assert [e for e in range(1, 8001) if epsilon_reset_due(DQNConfig(size=16, eps_resets="schedule"), e, False)] == [
        501, 1001, 2001, 3001, 4001, 5001]
    assert epsilon_reset_due(DQNConfig(eps_resets="levels"), 7, True) and not epsilon_reset_due(DQNConfig(eps_resets="none"), 501, True)
    with pytest.raises(ValueError, match="eps_resets"):
        DQNConfig(eps_resets="sometimes")


def test_keras_init_is_glorot_uniform_with_zero_biases_and_the_default_is_torchs():
    from hsp_lib.rl.agent import QNetwork
    from hsp_lib.rl.popnet import initial_state

    torch.manual_seed(3)
    assert all(torch.equal(a, b) for a, b in zip(QNetwork(8).state_dict().values(), initial_state(8, (512, 256, 64), 3).values()))
    keras = initial_state(8, (512, 256, 64), 3, "keras")
    assert keras.keys() == initial_state(8, (512, 256, 64), 3).keys()
    for name, t in keras.items():
        if name.endswith("bias"):
            assert not t.any(), name
        else:
            fan_out, fan_in = t.shape
            limit = (6 / (fan_in + fan_out)) ** 0.5
            assert t.abs().max() <= limit and t.abs().max() > 0.95 * limit, name  # uniform on the full range
            assert abs(float(t.std()) - limit / 3 ** 0.5) < 0.05 * limit, name
    assert torch.equal(keras["net.0.weight"], initial_state(8, (512, 256, 64), 3, "keras")["net.0.weight"])  # seeded
    with pytest.raises(ValueError, match="'init'"):
        DQNConfig(init="glorot")


def test_rmsprop_epsilon_inside_the_square_root():
    """One step of the population's RMSprop against the two formulas written out: torch's
    ``g / (sqrt(v) + eps)`` by default, Keras 3's ``g / sqrt(v + eps)`` with ``eps_in_sqrt``."""
    from hsp_lib.rl.popnet import PopulationNet

    for inside in (False, True):
        net = PopulationNet(8, (8,), 1)
        net.init_member(0, 0)
        before = [t.clone() for t in net.W + net.b]
        grads = ([torch.zeros_like(a) for a in net.A], [torch.full_like(w, 0.3) for w in net.W],
                 [torch.full_like(b, -0.2) for b in net.b])
        net.rmsprop(grads, lr=0.1, rho=0.95, eps=0.01, eps_in_sqrt=inside)
        for p0, p1, g in zip(before, net.W + net.b, grads[1] + grads[2]):
            v = 0.05 * g * g
            step = g / ((v + 0.01).sqrt() if inside else v.sqrt() + 0.01)
            assert torch.allclose(p1, p0 - 0.1 * step, rtol=0, atol=1e-6)
    assert abs(0.3 / ((0.05 * 0.09 + 0.01) ** 0.5) - 0.3 / ((0.05 * 0.09) ** 0.5 + 0.01)) > 1  # the readings differ


@pytest.mark.parametrize("last", [True, False])
def test_no_update_on_the_step_that_ends_an_episode(tmp_path, last):
    """``update_on_last_step=False`` (the Keras template's ``if done: break`` before ``replay()``): an episode
    of n steps makes n - 1 updates once learning has started, and per-update epsilon decays with them."""
    cfg = DQNConfig(algorithm="dqn", size=8, n_episodes=6, checkpoint_every=6, memory=200, batch_size=16,
                    learning_starts=16, hidden=(16,), eps_decay_per="update", update_on_last_step=last)
    summary = Trainer(cfg, tmp_path).train(progress=False)
    log = pd.read_csv(tmp_path / "log.csv")
    ends = set(log.steps.cumsum())  # global step index of each episode's last step
    due = [k for k in range(1, int(log.steps.sum()) + 1) if k >= 16 and (last or k not in ends)]
    assert summary["updates"] == len(due)
    assert summary["final_epsilon"] == pytest.approx(0.9995 ** len(due), rel=1e-9)


class StopAfterTicks:
    """A stop request that becomes true after ``n`` checks (the trainer checks once per step)."""

    def __init__(self, n):
        self.n = n

    def is_set(self):
        self.n -= 1
        return self.n < 0


def test_stop_request_saves_where_the_run_is_and_resume_is_bit_exact(tmp_path):
    """Ctrl-C as the trainer sees it: the episode under way ends, the checkpoint is saved at that episode
    (not the last multiple of checkpoint_every), and the resumed run equals the uninterrupted one."""
    from hsp_lib.kit.interrupts import Interrupted

    cfg = DQNConfig(algorithm="hsp-dqn", seed=1, size=8, n_episodes=12, checkpoint_every=8, memory=300, learning_starts=64)
    Trainer(cfg, tmp_path / "full").train(progress=False)
    with pytest.raises(Interrupted, match="at episode 4"):  # 17 + 15 + 6 steps end episodes 1-3; step 40 is in episode 4
        Trainer(cfg, tmp_path / "cut").train(progress=False, stop=StopAfterTicks(40))
    assert load_torch_file(tmp_path / "cut" / "checkpoint.pt")["episode"] == 4
    assert len(pd.read_csv(tmp_path / "cut" / "log.csv")) == 4 and not (tmp_path / "cut" / "model.pt").exists()
    Trainer(cfg, tmp_path / "cut").train(progress=False)
    pd.testing.assert_frame_equal(log_without_time(tmp_path / "cut" / "log.csv"), log_without_time(tmp_path / "full" / "log.csv"))
    a = torch.load(tmp_path / "full" / "model.pt", weights_only=True)
    b = torch.load(tmp_path / "cut" / "model.pt", weights_only=True)
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_stop_on_signals_turns_the_first_signal_into_a_flag_and_restores_the_handler():
    import os
    import signal

    from hsp_lib.kit.interrupts import stop_on_signals

    before = signal.getsignal(signal.SIGTERM)
    with stop_on_signals() as stop:
        assert not stop.is_set()
        os.kill(os.getpid(), signal.SIGTERM)
        assert stop.is_set()  # no exception: the loop decides when to stop
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)  # the second one stops at once
    assert signal.getsignal(signal.SIGTERM) is before


def test_interrupt_on_signals_raises_even_where_sigint_was_inherited_ignored():
    """A shell without job control starts background commands with SIGINT ignored: a command line that
    saves on Ctrl-C must still see it, and SIGTERM alike; the inherited handlers come back after."""
    import os
    import signal

    from hsp_lib.kit.interrupts import interrupt_on_signals

    before_int, before_term = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        for signum in (signal.SIGINT, signal.SIGTERM):
            with pytest.raises(KeyboardInterrupt, match=signal.Signals(signum).name):
                with interrupt_on_signals():
                    os.kill(os.getpid(), signum)
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
        assert signal.getsignal(signal.SIGTERM) is before_term
    finally:
        signal.signal(signal.SIGINT, before_int)
