"""The obstacle rooms' trainer and study: runs train and resume bit for bit, run folders are judged as room
runs, the plan is the documented one, and the analysis decides only what the data decide."""
import gzip
import json

import numpy as np
import pandas as pd
import pytest
import torch

from hsp_lib.rl import obstacle_analysis as oa
from hsp_lib.rl import obstacle_study as ost
from hsp_lib.rl import rooms as R
from hsp_lib.rl import rundir
from hsp_lib.rl.agent import DQNConfig
from hsp_lib.rl.room_config import RoomConfig, room_config
from hsp_lib.rl.room_training import RoomTrainer, make_trainer, read_evaluation, room_network
from hsp_lib.rl.study.plan import PROFILE_READING, READINGS

TINY = dict(n_episodes=4, checkpoint_every=2, memory=200, batch_size=16, learning_starts=16, max_steps=20,
            hidden=(16, 8), eval_obstacle_seeds=1)
PROFILE = dict(READINGS[PROFILE_READING].fields)


def _log(path):
    return pd.read_csv(path).drop(columns=["wall_s"])


@pytest.mark.parametrize("room,algorithm,extra", [("dynamic-8x8", "hsp-dqn", {}), ("dynamic-16x16", "dqn", {}),
                                                  ("crossing-s9n1", "reverse", {"target_update": 3}),
                                                  ("dynamic-8x8", "hsp-gated", {"loss_reduction": "mean"})])
def test_room_run_trains_and_resumes_bit_for_bit(tmp_path, room, algorithm, extra):
    cfg = room_config(room, algorithm=algorithm, seed=3, **{**PROFILE, **TINY, **extra})
    full = RoomTrainer(cfg, tmp_path / "full").train()
    # cut after 3 episodes: the checkpoint is of episode 2, the log has a third row to be redone
    assert RoomTrainer(cfg, tmp_path / "cut").train(stop_after=3)["episodes"] == 3
    assert rundir.run_state(tmp_path / "cut", cfg) == "open"
    cut = RoomTrainer(cfg, tmp_path / "cut").train()  # resumes from episode 2 and redoes episode 3
    a, b = _log(tmp_path / "full" / "log.csv"), _log(tmp_path / "cut" / "log.csv")
    pd.testing.assert_frame_equal(a, b)
    assert len(a) == 4 and full["updates"] > 0 and full["updates"] == cut["updates"]
    wa, wb = (torch.load(tmp_path / k / "model.pt") for k in ("full", "cut"))
    assert all(torch.equal(wa[k], wb[k]) for k in wa)
    ea, eb = (read_evaluation(tmp_path / k, cfg) for k in ("full", "cut"))
    assert np.array_equal(ea.outcome, eb.outcome) and np.array_equal(ea.steps, eb.steps)
    assert rundir.run_state(tmp_path / "cut", cfg) == "finished"
    assert isinstance(rundir.read_config(tmp_path / "cut"), RoomConfig)
    # the episodes ran in the room: its start states, its reset seeds below the evaluation seeds
    lay_starts = {tuple(s) for s in R.start_states(R.empty_layout(room)).tolist()} if room.startswith("dynamic") else None
    assert (a.reset_seed < R.EVAL_SEED_BASE).all()
    if lay_starts:
        assert all(tuple(r) in lay_starts for r in a[["start_x", "start_y", "start_dir"]].to_numpy().tolist())
    else:
        for seed, x, y in a[["reset_seed", "start_x", "start_y"]].to_numpy():
            assert R.cell_distance(R.layout(room, int(seed)))[x, y] > 0
    n_starts = len(R.start_states(R.empty_layout(room))) if room.startswith("dynamic") else None
    if n_starts:
        assert len(ea.outcome) == n_starts  # one obstacle seed, every start


@pytest.mark.parametrize("room,reduction", [("dynamic-8x8", "keras_batched"), ("dynamic-8x8", "sum"),
                                            ("dynamic-8x8", "mean"), ("dynamic-16x16", "keras_batched")])
def test_the_fused_room_step_is_the_reference_step_up_to_rounding(tmp_path, room, reduction):
    """Both steps from one state: the same loss and weights within float32 rounding (a summed loss's
    gradient is 64 times a mean's, so each reduction is checked; dynamic-16x16's first layer is the sparse
    one), and the optimiser state they leave has one format (a checkpoint of either resumes the other)."""
    cfg = room_config(room, algorithm="dqn", seed=1, **{**PROFILE, **TINY, "loss_reduction": reduction,
                                                       "hidden": (32, 16)})
    fused, ref = RoomTrainer(cfg, tmp_path / "f"), RoomTrainer(cfg, tmp_path / "r", reference=True)
    assert fused.fast and not ref.fast and fused.sparse == (room == "dynamic-16x16") and not ref.sparse
    rng = np.random.default_rng(0)
    for _ in range(40):  # a memory of random observations, transitions and rewards
        s, s2 = (rng.integers(0, 11, fused.n_inputs).astype(np.uint8) for _ in range(2))
        a, r, done = int(rng.integers(3)), float(rng.choice([0.0, 0.7, -1.0])), bool(rng.random() < 0.2)
        fused.memory.push(s, a, r, s2, done)
        ref.memory.push(s, a, r, s2, done)
    for _ in range(5):
        lf, lr_ = fused.update(), ref.update()
        assert lf == pytest.approx(lr_, rel=1e-4, abs=1e-7)
    for pf, pr in zip(fused.net.parameters(), ref.net.parameters()):
        assert torch.allclose(pf, pr, rtol=1e-4, atol=1e-6)
        assert pf.grad is None  # the fused step never touches autograd
    sf, sr = fused.opt.state_dict()["state"], ref.opt.state_dict()["state"]
    assert sf.keys() == sr.keys() and all(sf[k].keys() == sr[k].keys() for k in sf)
    assert all(float(sf[k]["step"]) == float(sr[k]["step"]) == 5 for k in sf)
    assert all(torch.allclose(sf[k]["square_avg"], sr[k]["square_avg"], rtol=1e-4, atol=1e-10) for k in sf)
    moved = [not torch.equal(p, q) for p, q in zip(fused.net.parameters(), room_network(fused.n_inputs, (32, 16), 1).parameters())]
    assert all(moved)  # every tensor stepped


@pytest.mark.parametrize("room", ["crossing-s9n1", "dynamic-16x16"])
def test_the_fused_room_step_gives_the_same_bits_with_and_without_the_kernel(tmp_path, monkeypatch, room):
    from hsp_lib.rl import rmsprop_kernel

    if rmsprop_kernel.kernel() is None:
        pytest.skip("the one-pass RMSprop kernel could not be built here: the torch operations run")
    cfg = room_config(room, algorithm="dqn", seed=2, **{**PROFILE, **TINY})
    with_kernel = RoomTrainer(cfg, tmp_path / "k").train()
    monkeypatch.setattr(rmsprop_kernel, "kernel", lambda: None)
    fallback = RoomTrainer(cfg, tmp_path / "t").train()
    assert with_kernel["updates"] == fallback["updates"] > 0
    pd.testing.assert_frame_equal(_log(tmp_path / "k" / "log.csv"), _log(tmp_path / "t" / "log.csv"))
    wa, wb = (torch.load(tmp_path / k / "model.pt") for k in ("k", "t"))
    assert all(torch.equal(wa[k], wb[k]) for k in wa)


class _KernelWithout:
    """The kernel module without some of its functions, counting the calls of the others that return a result."""

    def __init__(self, module, *names):
        self.module, self.names, self.calls = module, names, {}

    def __getattr__(self, attr):
        if attr in self.names:
            raise AttributeError(attr)
        f = getattr(self.module, attr)

        def counted(*args):
            out = f(*args)
            self.calls[attr] = self.calls.get(attr, 0) + (out is not None and out is not False)
            return out
        return counted


@pytest.mark.parametrize("room", ["dynamic-16x16", "dynamic-8x8"])
def test_the_one_call_room_step_gives_the_bits_of_the_step_composed_in_python(tmp_path, monkeypatch, room):
    """``room_step_`` and ``room_act_`` against ``_fused_step_torch`` with the same kernel loops and the network's
    forward pass from Python (dynamic-16x16: the sparse first layer; dynamic-8x8: the dense one): the same log and
    weights, the one call took every update and the acting call every greedy action."""
    from hsp_lib.rl import rmsprop_kernel

    kernel = rmsprop_kernel.kernel()
    if kernel is None:
        pytest.skip("the C++ kernel could not be built here: the torch operations run")
    cfg = room_config(room, algorithm="dqn", seed=4, **{**PROFILE, **TINY, "hidden": (32, 16), "eps_start": 0.3})
    runs = {}
    for name, without in (("one", ()), ("py", ("room_step_", "room_act_"))):
        k = _KernelWithout(kernel, *without)
        monkeypatch.setattr(rmsprop_kernel, "kernel", lambda k=k: k)
        runs[name] = (RoomTrainer(cfg, tmp_path / name).train(), k.calls)
    (one, calls_one), (py, calls_py) = runs["one"], runs["py"]
    assert calls_one.get("room_step_") == one["updates"] == py["updates"] > 0 and "room_step_" not in calls_py
    greedy = int((1 - pd.read_csv(tmp_path / "one" / "log.csv")["epsilon"]).sum() > 0)
    assert greedy and calls_one.get("room_act_", 0) > 0 and "room_act_" not in calls_py
    assert calls_py.get("rmsprop_all_") == py["updates"]  # the composed step ran its loops from Python
    pd.testing.assert_frame_equal(_log(tmp_path / "one" / "log.csv"), _log(tmp_path / "py" / "log.csv"))
    wa, wb = (torch.load(tmp_path / k / "model.pt") for k in ("one", "py"))
    assert all(torch.equal(wa[k], wb[k]) for k in wa)


def test_the_one_call_room_step_refuses_what_does_not_suit_it_and_touches_nothing(tmp_path):
    from hsp_lib.rl import rmsprop_kernel

    kernel = rmsprop_kernel.kernel()
    if kernel is None:
        pytest.skip("the C++ kernel could not be built here")
    tr = RoomTrainer(room_config("dynamic-8x8", algorithm="dqn", seed=0, **{**PROFILE, **TINY}), tmp_path)
    params = [p.detach() for layer in tr.layers for p in (layer.weight, layer.bias)]
    squares = [torch.zeros_like(p) for p in params]
    before = [p.clone() for p in params]
    both = torch.rand(2 * 8, tr.n_inputs)
    a, r, done = torch.zeros(8, dtype=torch.int64), torch.zeros(8), torch.zeros(8)

    steps = [torch.tensor(0.0) for _ in params]

    def call(both=both, a=a, r=r, sq=squares, steps=steps):
        return kernel.room_step_(params[0::2], params[1::2], sq[0::2], sq[1::2], steps, both, a, r, done, tr.base,
                                 0.9, 1.0, 1e-3, 0.9, 1e-7, False)

    assert call(a=torch.full((8,), 3, dtype=torch.int64)) is None  # no fourth action
    assert call(both=both[:15]) is None  # not [s; s2]
    assert call(r=torch.zeros(8, dtype=torch.float64)) is None
    assert call(sq=[s.t().contiguous().t() if s.dim() == 2 else s for s in squares]) is None  # other strides
    assert call(steps=steps[:-1]) is None  # a step count missing
    assert all(torch.equal(p, q) for p, q in zip(params, before)) and not any(s.any() for s in squares)
    assert not any(float(t) for t in steps)
    assert call() is not None and not all(torch.equal(p, q) for p, q in zip(params, before))  # and it steps
    assert all(float(t) == 1 for t in steps)
    x = torch.rand(1, tr.n_inputs)
    assert kernel.room_act_(params[0::2], params[1::2], torch.rand(2, tr.n_inputs)) == -1  # one observation only
    assert kernel.room_act_(params[0::2], params[1::2], x.double()) == -1
    assert kernel.room_act_(params[0::2], params[1::2], x) == int(tr.net(x)[0].argmax())


def _sparse_first_layer_case(seed: int):
    """The kernel (or a skip), dynamic-16x16's empty-room observation, a generator seeded ``seed`` and two batches
    of 40 observations: nine balls a sample, and every entry changed."""
    from hsp_lib.rl import rmsprop_kernel
    from hsp_lib.rl.room_first_layer import base_observation

    kernel = rmsprop_kernel.kernel()
    if kernel is None:
        pytest.skip("the C++ loops could not be built here: the torch operations run")
    base = base_observation("dynamic-16x16")
    gen = torch.Generator().manual_seed(seed)
    few = base.repeat(40, 1)
    cells = torch.randint(0, base.numel() // 3, (40, 9), generator=gen)
    few.scatter_(1, cells * 3, 6.0).scatter_(1, cells * 3 + 1, 2.0)  # nine balls a sample
    every = torch.randint(0, 11, (40, base.numel()), generator=gen).float()  # every entry changed
    return kernel, base, gen, few, every


def test_the_sparse_first_layer_is_the_dense_product_up_to_rounding_and_its_loops_give_the_torch_bits():
    from hsp_lib.rl.room_first_layer import first_layer, first_layer_grad_t

    kernel, base, gen, few, every = _sparse_first_layer_case(0)
    w = torch.randn(24, base.numel(), generator=gen) * 0.1
    b, g = torch.randn(24, generator=gen), torch.randn(40, 24, generator=gen)
    w1t = w.t().contiguous()
    zb = torch.addmv(b, w, base)
    for x in (few, every):
        z = first_layer(zb, w1t, x, base, kernel)
        gt = first_layer_grad_t(base, g.sum(0), g, x, kernel)
        assert torch.equal(z, first_layer(zb, w1t, x, base, None))  # the loops and the torch operations agree
        assert torch.equal(gt, first_layer_grad_t(base, g.sum(0), g, x, None))
        torch.testing.assert_close(z, torch.addmm(b, x, w.t()), rtol=1e-5, atol=1e-4)
        torch.testing.assert_close(gt.t(), g.t().mm(x), rtol=1e-5, atol=1e-3)
    assert kernel.sparse_first_(zb, w1t, few.double(), base) is None  # a tensor that does not suit: refused
    assert kernel.sparse_first_grad_(base, g.sum(0), g[:3], few) is None


def test_the_first_layers_step_in_one_pass_is_the_stored_gradients_step_bit_for_bit():
    from hsp_lib.rl.popnet import rmsprop_dense_
    from hsp_lib.rl.room_first_layer import first_layer_grad_t, first_layer_step_

    kernel, base, gen, few, every = _sparse_first_layer_case(1)  # few: most state entries untouched
    g = torch.randn(40, 24, generator=gen)
    for x in (few, every):
        w1t = torch.randn(base.numel(), 24, generator=gen) * 0.1
        v1t = torch.rand(base.numel(), 24, generator=gen) * 1e-3
        v1t[::7] = 0.0  # squares never fed yet
        ws, vs = w1t.clone(), v1t.clone()
        for _ in range(3):
            first_layer_step_(w1t, v1t, base, g.sum(0), g, x, 2.5e-4, 0.9, 1e-7, kernel)
            rmsprop_dense_([ws], [vs], [first_layer_grad_t(base, g.sum(0), g, x, None)], 2.5e-4, 0.9, 1e-7, None)
        assert torch.equal(w1t, ws) and torch.equal(v1t, vs)
    untouched = (few != base).sum(0) == 0
    assert bool((untouched & (base == 0)).any())  # the case where the step only decays the squares was taken
    bad = torch.zeros(base.numel(), 24, dtype=torch.float64)
    assert not kernel.sparse_first_rmsprop_(bad, v1t, base, g.sum(0), g, few, 1e-3, 0.9, 1e-7)  # refused, untouched
    assert not kernel.sparse_first_rmsprop_(w1t, v1t, base, g.sum(0), g[:3], few, 1e-3, 0.9, 1e-7)


def test_the_sparse_rooms_first_layer_is_held_transposed_and_reads_as_before(tmp_path):
    cfg = room_config("dynamic-16x16", algorithm="dqn", seed=4, **{**PROFILE, **TINY})
    tr = RoomTrainer(cfg, tmp_path / "run")
    fresh = room_network(tr.n_inputs, cfg.hidden, cfg.seed)
    w = tr.layers[0].weight
    assert w.t().is_contiguous() and torch.equal(w, fresh.net[0].weight)  # the same values, stored (in, out)
    tr.train(stop_after=2)
    again = RoomTrainer(cfg, tmp_path / "run")
    again.load_checkpoint(tmp_path / "run" / "checkpoint.pt")
    w2 = again.layers[0].weight
    assert w2.t().is_contiguous() and again.opt.state[w2]["square_avg"].t().is_contiguous()
    assert torch.equal(w2, w) and tr.updates > 0
    plain = room_network(tr.n_inputs, cfg.hidden, 0)
    plain.load_state_dict(tr.net.state_dict())  # a reader's network takes the state_dict as it is
    assert torch.equal(plain.net[0].weight, w)


def test_another_config_in_a_run_folder_is_refused(tmp_path):
    cfg = room_config("crossing-s9n1", algorithm="dqn", **{**PROFILE, **TINY})
    RoomTrainer(cfg, tmp_path).train(stop_after=2)
    other = room_config("crossing-s9n1", algorithm="dqn", **{**PROFILE, **TINY, "seed": 1})
    with pytest.raises(rundir.RunFolderError, match="'seed': \\(0, 1\\)"):
        RoomTrainer(other, tmp_path).train()


def test_room_config_names_the_bad_field():
    with pytest.raises(ValueError, match="'size' = 16: must be 9, the grid size of room 'crossing-s9n1'"):
        RoomConfig(room="crossing-s9n1", size=16)
    with pytest.raises(ValueError, match="'room' = 'empty-8x8': must be one of"):
        RoomConfig(room="empty-8x8", size=8)
    with pytest.raises(ValueError, match="'loss_reduction' = 'keras_per_sample': not implemented"):
        room_config("dynamic-8x8", loss_reduction="keras_per_sample")
    with pytest.raises(ValueError, match="'algorithm' = 'hsp-distance'"):
        room_config("dynamic-8x8", algorithm="hsp-distance")
    with pytest.raises(ValueError, match="RoomConfig field 'gamma' = 0"):
        room_config("dynamic-8x8", gamma=0)
    with pytest.raises(ValueError, match="unknown DQNConfig field"):
        RoomConfig.from_dict({"room": "dynamic-8x8", "size": 8, "rooms": 1})
    cfg = room_config("crossing-s11n5", seed=4)
    assert RoomConfig.from_dict(json.loads(cfg.to_json())) == cfg and cfg != DQNConfig()
    assert rundir.config_run_name(cfg) == "crossing-s11n5/hsp-dqn/seed4"
    with pytest.raises(ValueError, match="needs a RoomConfig with room='dynamic-8x8'"):
        make_trainer("dynamic-8x8", [cfg], ["/nonexistent"])


def test_the_plan_is_the_documented_one():
    plan = ost.ObstaclePlan()
    runs = ost.study_runs(plan)
    assert len(runs) == 4 * 4 * 5
    cells = {(c.room, c.algorithm) for c in runs.values()}
    assert cells == {(r, a) for r in ost.ROOMS for a in ("dqn", "hsp-dqn", "hsp-gated", "reverse")}
    for name, c in runs.items():
        assert name == f"{c.room}/{c.algorithm}/seed{c.seed}" and 0 <= c.seed < 5
        assert c.n_episodes == {"dynamic-8x8": 3000, "dynamic-16x16": 8000, "crossing-s9n1": 3000,
                                "crossing-s11n5": 8000}[c.room]
        assert all(getattr(c, k) == v for k, v in PROFILE.items()) and c.eval_obstacle_seeds == 10
    assert ost.EPISODES["dynamic-16x16"] == 8000  # the paper's budget on its grid
    with pytest.raises(ValueError, match="rooms \\['dynamic-9x9'\\]"):
        ost.ObstaclePlan(rooms=("dynamic-9x9",))
    # a cell whose interval over 5 seeds is wider than +-10 points asks for 10
    df = pd.DataFrame({"room": "dynamic-8x8", "algorithm": ["dqn"] * 5 + ["reverse"] * 5, "seed": list(range(5)) * 2,
                       "success_pct": [0, 90, 10, 80, 40] + [50, 51, 50, 52, 50]})
    assert oa.seeds_needed(df, plan) == {("dynamic-8x8", "dqn"): 10}
    assert len(ost.study_runs(plan, oa.seeds_needed(df, plan))) == 80 + 5


def test_the_analysis_decides_only_what_the_data_decide():
    rng = np.random.default_rng(0)
    rows = []
    for room, shift in (("dynamic-8x8", 30.0), ("crossing-s9n1", 0.0)):
        for alg in ("dqn", "hsp-dqn"):
            for seed in range(5):
                rows.append({"room": room, "algorithm": alg, "seed": seed,
                             "success_pct": 40 + (shift if alg == "hsp-dqn" else 0) + rng.normal(0, 3)})
    d = oa.differences(pd.DataFrame(rows), n_boot=500)
    got = dict(zip(d.room, d.decision))
    assert got["dynamic-8x8"] == "holds" and d.exact.all()
    assert got["crossing-s9n1"] == "not decided"  # no shift: the test does not reject
    lines = oa.verdict(d, 20, 30)
    assert lines[0].startswith("**Status: partial.** 20 of 30") and "10 missing" in lines[0]
    assert "better than DQN in dynamic-8x8" in lines[1] and "not decided in crossing-s9n1" in lines[1]
    assert oa.verdict(d.iloc[0:0], 0, 80)[1].startswith("**Not decided:**")
    curves = pd.DataFrame({"room": "crossing-s11n5", "algorithm": ["dqn", "dqn", "reverse"], "seed": [0, 1, 0],
                           "train_before_pct": [40.0, 50.0, 80.0], "train_last_pct": [50.0, 52.0, 81.0]})
    lim = oa.budget_limited(curves)
    assert list(lim.budget_limited) == [True, False]  # DQN's mean still rises by 6 points, reverse's by 1
    assert "Budget-limited" in oa.verdict(d, 20, 20, lim)[-1] and "crossing-s11n5/dqn" in oa.verdict(d, 20, 20, lim)[-1]


def test_status_projects_the_open_runs(tmp_path):
    plan = ost.ObstaclePlan(rooms=("crossing-s9n1",), algorithms=("dqn",), seeds=2, episodes={"crossing-s9n1": 4})
    runs = ost.study_runs(plan)
    t = ost.status_table(runs, tmp_path)
    assert list(t.state) == ["open", "open"] and set(t.projection) == {"prior"}
    assert t.cpu_h_left.gt(0).all()
    text = ost.status_text(t)
    assert "0 of 2 runs finished" in text and "1: " in text
    assert ost.makespan_h([3.0, 1.0, 1.0, 1.0], 2) == 3.0 and ost.makespan_h([1.0] * 4, 2) == 2.0


def test_bfs_distance_cache_is_per_layout_and_read_only():
    a, b = R.layout("crossing-s11n5", 1), R.layout("crossing-s11n5", 2)
    assert a.fingerprint != b.fingerprint
    da, db = R._distance_of(a), R._distance_of(b)
    assert np.array_equal(da, R.cell_distance(a)) and np.array_equal(db, R.cell_distance(b))
    with pytest.raises(ValueError):
        da[1, 1] = 5


@pytest.mark.slow
def test_the_study_through_the_sweep(ray_local, tmp_path):
    plan = ost.ObstaclePlan(rooms=("dynamic-8x8", "crossing-s9n1"), algorithms=("dqn", "reverse"), seeds=1,
                            max_seeds=1, episodes={"dynamic-8x8": 3, "crossing-s9n1": 3}, eval_obstacle_seeds=1,
                            checkpoint_every=2)
    runs = ost.study_runs(plan)
    res = ost.train(runs, tmp_path / "runs", workers=2, address=ray_local, progress=False)
    assert set(res.trained) == set(runs) and {"collision_pct", "timeout_pct", "room"} <= set(res.table.columns)
    again = ost.train(runs, tmp_path / "runs", workers=2, address=ray_local, progress=False)
    assert again.trained == []  # finished runs are skipped
    a = oa.analyse(runs, tmp_path / "runs", n_boot=200)
    assert a.n_finished == 4 and a.n_missing == 0 and len(a.diffs) == 2
    with gzip.open(tmp_path / "runs" / "dynamic-8x8/dqn/seed0/evaluation.csv.gz", "rt") as fh:
        assert fh.readline().strip() == "x,y,dir,seed,outcome,steps,optimal"


def test_a_sweep_grid_with_rooms():
    from hsp_lib.rl import sweep

    runs = sweep.expand({"room": ["dynamic-8x8", "crossing-s11n5"], "algorithm": ["dqn", "reverse"], "seed": [0, 1],
                         "n_episodes": {"dynamic-8x8": 30, "crossing-s11n5": 80}, "gamma": [0.9, 0.95]})
    assert len(runs) == 16 and all(isinstance(c, RoomConfig) for c in runs.values())
    c = runs["crossing-s11n5/reverse/gamma=0.9/seed1"]
    assert (c.size, c.n_episodes, c.gamma) == (11, 80, 0.9)
    with pytest.raises(ValueError, match="unknown RoomConfig field 'rom' \\(did you mean 'room'\\?\\)"):
        sweep.expand({"room": ["dynamic-8x8"], "rom": 1})
    with pytest.raises(ValueError, match="unknown room 'dynamic-9x9'"):
        sweep.expand({"room": ["dynamic-9x9"]})
    pops = sweep.populations(runs, slots=1, population=None)
    assert all(len(p) == 1 for p in pops) and len(pops) == 16  # a room run trains alone


def test_a_stop_request_saves_where_the_run_is(tmp_path):
    import threading

    from hsp_lib.kit.interrupts import Interrupted

    cfg = room_config("crossing-s9n1", algorithm="hsp-gated", seed=1, **{**PROFILE, **TINY, "checkpoint_every": 10})
    stop = threading.Event()
    stop.set()  # asked at once: the episode under way ends, its checkpoint is written, the run raises
    with pytest.raises(Interrupted, match="at episode 1"):
        RoomTrainer(cfg, tmp_path / "cut").train(stop=stop)
    RoomTrainer(cfg, tmp_path / "cut").train()
    RoomTrainer(cfg, tmp_path / "full").train()
    pd.testing.assert_frame_equal(_log(tmp_path / "full" / "log.csv"), _log(tmp_path / "cut" / "log.csv"))


def test_notebook_parameter_rule_knows_the_room_algorithms():
    """kit.checks may not import rl: its list of the rooms' algorithms is held to room_config's here."""
    from hsp_lib.kit import checks
    from hsp_lib.rl import room_config

    assert checks.ROOM_ALGORITHMS == room_config.ROOM_ALGORITHMS
    with pytest.raises(ValueError, match="room_algorithms"):
        checks.check_values("10_obstacles", {"room_algorithms": ["dqn", "hsp-distance"]})
