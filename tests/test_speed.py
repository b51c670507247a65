"""The fast update against its readable reference, the arithmetic key, the replay memory's device path and
the GPU plumbing of the sweep and the study (run on a CPU; the CUDA run itself skips without CUDA)."""
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch

from hsp_lib.rl import golden, rmsprop_kernel, rundir, sweep
from hsp_lib.rl.agent import DQNConfig
from hsp_lib.rl.gridworld import start_states
from hsp_lib.rl.popnet import PopulationNet
from hsp_lib.rl.replay import ReplayMemory
from hsp_lib.rl.study import cli as study_cli
from hsp_lib.rl.training import PopulationTrainer, Trainer, load_torch_file

SHORT = dict(size=8, n_episodes=12, checkpoint_every=6, memory=300, learning_starts=64)
NO_CUDA = "no CUDA device here (torch.cuda.is_available() is false): the GPU run is checked where one is"


def _states(size, n, seed):
    pool = start_states(size)
    return torch.from_numpy(pool[np.random.default_rng(seed).integers(0, len(pool), n)])


def _stepped_pair(kernel_on, monkeypatch):
    """Two copies of a population of 3 (16x16), one stepped by ``rmsprop``, one by ``rmsprop_reference``."""
    if not kernel_on:
        monkeypatch.setattr(rmsprop_kernel, "kernel", lambda: None)
    nets = [PopulationNet(16, (32, 16), 3) for _ in range(2)]
    for net in nets:
        for m in range(3):
            net.init_member(m, seed=m)
    for step in range(5):
        s = torch.stack([_states(16, 64, 10 * step + m) for m in range(3)])
        s[0, :6] = torch.tensor([14, 14, 1])  # repeats of the cell next to the goal
        gq = torch.randn(3, 64, 3, generator=torch.Generator().manual_seed(step))
        frozen = [1] if step == 2 else None
        for net, fn in zip(nets, ("rmsprop", "rmsprop_reference")):
            q, cache = net.forward(s, keep=True)
            getattr(net, fn)(net.backward(gq, cache), 0.01, 0.95, 0.01, frozen)
    return nets


@pytest.mark.parametrize("kernel_on", [True, False], ids=["one-pass kernel", "foreach"])
def test_the_fast_rmsprop_agrees_with_the_reference_step(kernel_on, monkeypatch):
    fast, ref = _stepped_pair(kernel_on, monkeypatch)
    for name in ("A", "W", "b", "vA", "vW", "vb"):
        for a, b in zip(getattr(fast, name), getattr(ref, name)):
            # the root's last bit apart in a few weights: within 5e-6 of one step (lr 0.01) after five steps
            torch.testing.assert_close(a, b, rtol=1e-6, atol=5e-8)


def test_the_one_pass_kernel_and_its_torch_fallback_give_the_same_bits(monkeypatch):
    kernel = rmsprop_kernel.kernel()
    if kernel is None:
        pytest.skip("the one-pass RMSprop kernel could not be built here (no C++ compiler or ninja): "
                    "training uses the torch fallback")
    with_kernel, _ = _stepped_pair(True, monkeypatch)
    fallback, _ = _stepped_pair(False, monkeypatch)
    for name in ("A", "W", "b", "vA", "vW", "vb"):
        assert all(torch.equal(a, b) for a, b in zip(getattr(with_kernel, name), getattr(fallback, name))), name
    gen = torch.Generator().manual_seed(0)  # and on values across the whole range, exact zeros included
    v = torch.rand(4096, generator=gen) ** 8 * (torch.rand(4096, generator=gen) > 0.2)
    g = torch.randn(4096, generator=gen) * torch.logspace(-8, 1, 4096)
    p = torch.randn(4096, generator=gen)
    pk, vk = p.clone(), v.clone()
    kernel.rmsprop_(pk, vk, g, 2.5e-4, 0.95, 0.01, 0.95)
    vt = v.clone().mul_(0.95).addcmul_(g, g, value=0.05)
    pt = p.clone().addcdiv_(g, PopulationNet._denominators([vt], 0.01)[0], value=-2.5e-4)
    assert torch.equal(vk, vt) and torch.equal(pk, pt)


def _kernel_or_skip():
    kernel = rmsprop_kernel.kernel()
    if kernel is None:
        pytest.skip("the C++ loops could not be built here (no C++ compiler or ninja): the torch operations run")
    return kernel


def test_the_first_layers_loop_gives_the_bits_of_its_torch_operations(monkeypatch):
    _kernel_or_skip()
    net = PopulationNet(16, (48, 16), 3)
    for m in range(3):
        net.init_member(m, seed=m)
    s = torch.stack([_states(16, 40, m) for m in range(3)])
    s[1, :5] = torch.tensor([14, 14, 1])  # repeats, beside the goal
    fast = net.forward(s, keep=True)
    monkeypatch.setattr(rmsprop_kernel, "kernel", lambda: None)
    slow = net.forward(s, keep=True)
    assert torch.equal(fast[0], slow[0]) and all(torch.equal(a, b) for a, b in zip(fast[1][2], slow[1][2]))
    one = s[:, :1].contiguous()  # the greedy action's batch of one
    assert torch.equal(net.forward(one), PopulationNet.forward(net, one))


def test_the_dense_gradients_loop_gives_the_bits_of_its_torch_operations(monkeypatch):
    kernel = _kernel_or_skip()
    net = PopulationNet(16, (48, 16), 3)
    for m in range(3):
        net.init_member(m, seed=m)
    s = torch.stack([_states(16, 40, m) for m in range(3)])
    s[2, :7] = torch.tensor([3, 5, 2])  # repeats: several row adds into one cell
    _, cache = net.forward(torch.cat([s, s], 1), keep=True)
    cache = net.head(cache, 40)  # strided cells and deltas, as the fused update passes them
    gq = torch.randn(3, 40, 3, generator=torch.Generator().manual_seed(1))
    fast = net.backward(gq, cache, fused=True)
    assert kernel.dense_grad(net.base[0], torch.zeros(3, 48), torch.zeros(3, 40, 48), cache[0], cache[1][0]) is not None
    monkeypatch.setattr(rmsprop_kernel, "kernel", lambda: None)
    slow = net.backward(gq, cache, fused=True)
    assert torch.equal(fast[0][0], slow[0][0]) and net.dense[0]
    assert all(torch.equal(a, b) for a, b in zip(fast[1] + fast[2], slow[1] + slow[2]))


def test_the_cells_of_states_in_numpy_are_those_of_the_torch_reference():
    net = PopulationNet(16, (8,), 3)
    s = torch.stack([_states(16, 50, m) for m in range(3)])
    for a, b in zip(net.cells_of(s), net.cells_of_reference(s)):
        assert a.dtype == b.dtype and torch.equal(a, b)


def test_the_loops_refuse_tensors_that_do_not_suit_them_and_touch_nothing():
    kernel = _kernel_or_skip()
    w, v, g = torch.randn(6, 4), torch.rand(6, 4), torch.randn(2, 4)
    w0, v0 = w.clone(), v.clone()
    assert not kernel.rmsprop_all_([w, w.t()], [v, v], [w, w], 1e-3, 0.95, 0.01, 0.95)
    assert not kernel.rmsprop_rows_(w, v, torch.tensor([1, 6]), g, 1e-3, 0.95, 0.01)  # a row past the end
    assert not kernel.rmsprop_rows_(w, v, torch.tensor([1, 2], dtype=torch.int32), g, 1e-3, 0.95, 0.01)
    assert torch.equal(w, w0) and torch.equal(v, v0)
    assert kernel.first_layer(torch.zeros(1, 4), w, w, w.double(), torch.tensor([0]), torch.zeros(1, 3), 1) is None
    assert kernel.rmsprop_rows_(w, v, torch.tensor([1, 3, 1]), torch.randn(3, 4), 1e-3, 0.95, 0.01)
    assert torch.equal(v[0], v0[0] * 0.95) and torch.equal(w[0], w0[0]) and not torch.equal(w[1], w0[1])


def test_a_step_without_observations_moves_the_episodes_alike():
    from hsp_lib.rl.fastgrid import BatchedGrid

    grids = [BatchedGrid(8, 5) for _ in range(2)]
    starts = start_states(8)[:5]
    for grid in grids:
        grid.reset(starts)
    rng = np.random.default_rng(0)
    for _ in range(12):
        a = rng.integers(3, size=5)
        obs, *rest = grids[0].step(a)
        none, *same = grids[1].step(a, observe=False)
        assert none is None and obs.shape == (5, 108)
        assert all(np.array_equal(x, y) for x, y in zip(rest, same))
        assert np.array_equal(grids[0].states, grids[1].states)


def test_the_clamp_before_the_root_changes_no_denominator():
    from hsp_lib.rl.popnet import TINY, clamp_is_exact

    assert clamp_is_exact(0.01) and clamp_is_exact(1e-8) and not clamp_is_exact(1e-15)
    v = torch.tensor([0.0, TINY, 1e-30, 1e-20, 0.5])
    for eps in (0.01, 1e-8):
        assert torch.equal(v.clamp_min(TINY).sqrt() + eps, v.sqrt() + eps)


def test_the_kernel_is_used_only_for_contiguous_float32_cpu_tensors():
    t = torch.zeros(4, 4)
    assert rmsprop_kernel.usable([t]) and not rmsprop_kernel.usable([t.t()]) and not rmsprop_kernel.usable([t.double()])


def test_both_arithmetics_train_the_same_semantics_and_record_their_key(tmp_path):
    cfg = DQNConfig(algorithm="dqn", seed=2, loss_reduction="keras_batched", eps_decay_per="update", **SHORT)
    logs = {}
    for arith in rundir.ARITHMETICS:
        out = tmp_path / arith
        Trainer(cfg, out, arithmetic=arith).train(progress=False)
        summary = json.loads((out / "summary.json").read_text())
        assert summary["arithmetic"] == arith and summary["semantics"] == rundir.TRAINING_SEMANTICS
        assert load_torch_file(out / "checkpoint.pt")["arithmetic"] == arith
        assert rundir.run_state(out, cfg) == "finished"
        with open(out / "log.csv") as fh:
            logs[arith] = [{k: row[k] for k in golden.COLUMNS} for row in pd.read_csv(fh, dtype=str, keep_default_na=False)
                           .to_dict("records")]
    assert not golden.compare(logs[rundir.REFERENCE_ARITHMETIC], logs[rundir.TRAINING_ARITHMETIC])


def test_a_run_resumed_under_another_arithmetic_records_mixed(tmp_path):
    cfg = DQNConfig(algorithm="hsp-dqn", seed=1, **SHORT)
    Trainer(cfg, tmp_path, arithmetic=rundir.REFERENCE_ARITHMETIC).train(progress=False, stop_after=6)
    summary = Trainer(cfg, tmp_path).train(progress=False)
    assert summary["arithmetic"] == "mixed" and summary["semantics"] == rundir.TRAINING_SEMANTICS


def test_an_unknown_arithmetic_is_refused(tmp_path):
    with pytest.raises(ValueError, match="arithmetic 'fast-99' is not one of"):
        Trainer(DQNConfig(**SHORT), tmp_path, arithmetic="fast-99")


def test_same_bits_need_the_same_machine_and_the_same_arithmetic():
    here = {"cpu": "X", "isa": "AVX512", "packages": {"torch": "2"}}
    assert rundir.arithmetic_of({}) == rundir.REFERENCE_ARITHMETIC
    assert rundir.same_bits_expected({"machine": here}, here, rundir.REFERENCE_ARITHMETIC)
    assert not rundir.same_bits_expected({"machine": here}, here, rundir.TRAINING_ARITHMETIC)
    assert rundir.same_bits_expected({"machine": here, "arithmetic": rundir.TRAINING_ARITHMETIC}, here,
                                     rundir.TRAINING_ARITHMETIC)
    assert not rundir.same_bits_expected({"machine": {**here, "cpu": "Y"}}, here, rundir.REFERENCE_ARITHMETIC)
    assert not rundir.same_bits_expected({}, here, rundir.REFERENCE_ARITHMETIC)


def test_the_replay_memorys_torch_path_stores_and_returns_what_the_numpy_path_does():
    """The path a GPU memory takes (torch indexing), run on the CPU against the CPU's numpy path."""
    rng = np.random.default_rng(0)
    mems = [ReplayMemory([5, 7, 3]) for _ in range(2)]
    mems[1]._np = None
    pool = start_states(8)
    for _ in range(9):
        rows = sorted(rng.choice(3, size=rng.integers(1, 4), replace=False).tolist())
        s, s2 = pool[rng.integers(len(pool), size=3)], pool[rng.integers(len(pool), size=3)]
        a, r, d = rng.integers(3, size=3), rng.random(3), rng.random(3) < 0.3
        for mem in mems:
            mem.push(rows, s, a, r, s2, d)
    assert [mems[0].length(m) for m in range(3)] == [mems[1].length(m) for m in range(3)]
    assert all(torch.equal(x, y) for x, y in zip(mems[0]._arrays, mems[1]._arrays))
    idx = rng.integers(0, 3, size=(3, 4))
    assert all(torch.equal(x, y) for x, y in zip(mems[0].sample(idx), mems[1].sample(idx)))
    assert mems[0].state(1)["pos"] == mems[1].state(1)["pos"]


def test_a_cuda_device_is_checked_before_a_sweep_starts():
    assert sweep.check_device("cpu") == 0
    assert sweep.check_device("cuda", 0, address="head:6379") == 1  # a cluster's workers may have the GPUs
    assert sweep.check_device("cuda", 0.5, address="head:6379") == 0.5
    with pytest.raises(ValueError, match="use 'cpu' or 'cuda'"):
        sweep.check_device("tpu")
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="no CUDA device on this machine"):
            sweep.check_device("cuda")
        with pytest.raises(ValueError, match="not available"):
            PopulationTrainer([DQNConfig(**SHORT)], ["unused"], device="cuda")


def test_the_sweep_and_study_command_lines_pass_the_device_to_each_task(monkeypatch, tmp_path):
    seen = {}

    def fake_run(runs, root, **kw):
        seen.update(kw)
        raise sweep.SweepError("stop here")

    monkeypatch.setattr(sweep, "run", fake_run)
    assert sweep.main(["--root", str(tmp_path), "--size", "8", "--seeds", "0", "--device", "cuda"]) == 2
    assert seen["device"] == "cuda" and seen["gpus_per_task"] == 0  # run() makes it 1 for cuda
    got = {}
    monkeypatch.setattr(study_cli, "train", lambda runs, root, workers, address, population, **kw: got.update(
        population=population, **kw) or [])
    assert study_cli.main(["8x8", "--root", str(tmp_path), "--seeds-8", "1", "--device", "cuda"]) == 0
    assert got["device"] == "cuda" and got["population"] is None  # a population per GPU slot
    assert study_cli.main(["8x8", "--root", str(tmp_path), "--seeds-8", "1"]) == 0
    assert got["device"] == "cpu" and got["population"] == 1


def test_a_sweep_task_trains_its_population_on_the_device_it_is_given(tmp_path):
    marker = "a" * 32
    (tmp_path / sweep.MARKER.format(marker)).write_text("test\n")
    cfgs = [DQNConfig(algorithm="dqn", seed=s, **{**SHORT, "n_episodes": 3}) for s in range(2)]
    out = sweep._train_task(["8x8/dqn/seed0", "8x8/dqn/seed1"], [c.to_dict() for c in cfgs], str(tmp_path), marker,
                            "cpu", 5)
    assert all(r["trained"] for r in out)
    assert json.loads((tmp_path / "8x8/dqn/seed1/summary.json").read_text())["population"] == 2


@pytest.mark.skipif(not torch.cuda.is_available(), reason=NO_CUDA)
def test_a_population_on_cuda_trains_what_it_trains_on_the_cpu(tmp_path):
    cfgs = [DQNConfig(algorithm=a, seed=s, **SHORT) for a, s in (("dqn", 0), ("hsp-dqn", 1), ("dqn", 2))]
    logs = {}
    for device in ("cpu", "cuda"):
        dirs = [tmp_path / device / str(i) for i in range(len(cfgs))]
        PopulationTrainer(cfgs, dirs, device=device).train(progress=False)
        logs[device] = [[{k: str(v) for k, v in row.items() if k in golden.COLUMNS}
                         for row in pd.read_csv(d / "log.csv", dtype=str, keep_default_na=False).to_dict("records")]
                        for d in dirs]
    for a, b in zip(logs["cpu"], logs["cuda"]):
        assert not golden.compare(a, b)


def test_a_notebooks_bit_promise_needs_the_machine_its_arithmetic_is_part_of_its_code():
    """check-results promises bits on the recorded CPU only; a change of the training arithmetic changes
    ``hsp_lib.rl.rundir``'s code, which makes a notebook that imported it stale (no bits promised)."""
    from hsp_lib.kit import provenance
    from hsp_lib.kit.machine import machine_record

    here = {"machine": machine_record(), "code": {"modules": {"hsp_lib.rl.training": "0" * 16}}}
    assert "same bits expected here" in provenance.bits_promise(here)
    other = {**here, "machine": {**machine_record(), "isa": "another"}}
    assert "bits reproduce on" in provenance.bits_promise(other)
    assert rundir.BIT_KEYS == provenance.BIT_KEYS and "TRAINING_ARITHMETIC = " in (Path(rundir.__file__).read_text())