"""Training throughput of the population trainer against Stable-Baselines3 DQN, side by side in one run.

    .venv/bin/pip install -r bench/requirements.txt      # SB3 is a benchmark-only dependency
    .venv/bin/python bench/train_throughput.py [--steps 3000] [--repeats 2] [--pop 8] [--real-episodes 1000]
    .venv/bin/python bench/train_throughput.py --device cuda --pop 64   # on a machine with a GPU

Rows (all on one torch thread, interleaved so that machine load hits every row alike):
- SB3: env steps per second with one update per step, 16x16 paper network.
- kit N=1: the same for a population of one (the ordinary run); ratio to SB3.
- kit N=8: agent-steps per second of a population of 8 (seeds 0-7; all members together) against SB3's
  steps per second: how much more training one core does per second as a population.
- real training: the paper profile's 16x16 runs (DQN and HSP-DQN under the profile's reading, seed 0)
  trained by ``Trainer.train`` for their first ``--real-episodes`` episodes (log, checkpoints and all),
  alone, in ms per env step (wall, and this process's CPU time, which a loaded machine inflates less),
  beside SB3's ms per step of this run.
- (``bench/real_vs_commit.py`` times the same real runs under this checkout and another commit side by
  side in one process, with a check that both train the same bits.)
- the physical limit: the FLOPs of one update divided by a single-core matmul peak measured here.
- the literal Keras reading (``keras_per_sample``): ms per environment step on 8x8 and 16x16.
- ``--device cuda``: the kit rows on the GPU (SB3 stays on the CPU); ``--pop 64`` gives the agent-steps per
  second of a population of 64 on one GPU. Without CUDA the bench refuses at once.

Both trainers: MLP 588-512-256-64-3 (ReLU), RMSprop (lr 0.00025, alpha 0.95, eps 0.01), replay 2000,
minibatch 64, gamma 0.95, target network every 500 updates, one update per step after 64 transitions,
the same registered env (HSP-Empty-16x16-v0). SB3's Huber loss and gradient clipping cannot be
configured away (clipping is set huge). Exploration is fixed at epsilon 1.0 so episodes are alike.

FLOPs and bytes of one update, worked out (16x16, B = 64, widths D=588, 512, 256, 64, 3; P = 449,539 weights):
- dense forward of one sample: 2 (588*512 + 512*256 + 256*64 + 64*3) = 897,408; a dense update (target forward,
  forward, backward at twice the forward) is 4 * 64 * 897,408 = 229.7 MFLOP, plus RMSprop's ~6 P = 2.7 MFLOP.
- the kit's first layer never multiplies the constant room: ``W1 @ base`` once per update (2 * 512 * 588 =
  0.6 MFLOP) plus the agent cell's 3 columns per sample (64 * 2 * 3 * 512 = 0.2 MFLOP); its weight gradient is
  ``outer(sum_b g_b, base)`` (0.3 M) plus 3 columns per sample. Layers 2-4 stay dense: 2 * 64 * 147,648 = 18.9 MFLOP
  per pass; target forward + forward + weight gradients + input gradients = 4 passes = 75.6 MFLOP, + 1.6 first-layer
  + 2.7 RMSprop = ~80 MFLOP per update (2.9x less than dense). Bytes: RMSprop reads weights, squares and gradients
  and writes two of them: 5 * 4 P = 9 MB per update, which at this size costs about as much as the FLOPs.
- Of the first layer's 301,056 weights, 2/3 (channels 1 and 2 of empty cells, where the room is 0) get an exactly
  zero gradient unless the agent stands there; a lazy RMSprop could skip them (v decays by rho^k when next touched),
  but not bit-exactly against the eager update (rho^k vs k multiplications), so the kit does not.
"""
import argparse
import os
import tempfile
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
import torch  # noqa: E402

torch.set_num_threads(1)
torch.set_flush_denormal(True)  # as PopulationTrainer.train() does (this bench calls tick() directly)

from hsp_lib.kit.machine import keep_freed_memory  # noqa: E402
from hsp_lib.rl.agent import DQNConfig  # noqa: E402
from hsp_lib.rl.training import PopulationTrainer  # noqa: E402

keep_freed_memory()

FLOPS_PER_UPDATE_16 = 4 * 2 * 64 * (512 * 256 + 256 * 64 + 64 * 3) + 2 * 512 * 588 + 4 * 64 * 2 * 3 * 512 + 512 * 588 + 6 * 449_539
DENSE_FLOPS_PER_UPDATE_16 = 4 * 64 * 897_408 + 6 * 449_539


def bench_config(seed: int, **kw) -> DQNConfig:
    base = dict(size=16, algorithm="dqn", n_episodes=10 ** 6, eps_decay=1.0, eps_min=1.0, seed=seed,
                target_update=500, loss_reduction="mean")  # as SB3: a target network, mean loss
    return DQNConfig(**(base | kw))


def kit_agent_steps_per_s(steps: int, pop: int, device: str = "cpu", **kw) -> float:
    """Agent-steps per second (all members together) of a population of ``pop``."""
    root = tempfile.mkdtemp(prefix="bench_kit_")
    tr = PopulationTrainer([bench_config(s, **kw) for s in range(pop)], [f"{root}/{s}" for s in range(pop)], device=device)
    for m in tr.members:  # as train() would, without the log files
        import csv
        m.log_fh = open(os.devnull, "w")
        m.log = csv.DictWriter(m.log_fh, ["episode"], extrasaction="ignore")
        m.last = m.cfg.n_episodes
    active = list(range(pop))
    t0 = time.perf_counter()
    while min(m.env_steps for m in tr.members) < 200:  # warm-up: fill past learning_starts
        tr.tick(active, t0)
    n0, t0 = sum(m.env_steps for m in tr.members), time.perf_counter()
    while min(m.env_steps for m in tr.members) - 200 < steps:
        tr.tick(active, t0)
    return (sum(m.env_steps for m in tr.members) - n0) / (time.perf_counter() - t0)


def keras_gap(size: int, warm_updates: int) -> float:
    """Relative difference of one environment step's weight change, ``keras_batched`` against the literal
    ``keras_per_sample``, from the same network, memory and minibatch: ||d_batched - d_literal|| / ||d_literal||."""
    import copy

    import numpy as np

    from hsp_lib.rl.gridworld import start_states

    cfg = bench_config(0, size=size, loss_reduction="keras_per_sample", target_update=0, memory=2000)
    tr = PopulationTrainer([cfg], [tempfile.mkdtemp(prefix="bench_gap_")])
    rng, pool = np.random.default_rng(1), start_states(size)
    for _ in range(2000):  # a replay memory of random transitions (reward 1 for a few)
        s, s2 = pool[rng.integers(len(pool))], pool[rng.integers(len(pool))]
        tr.memory.push([0], s[None], np.array([rng.integers(3)]), np.array([float(rng.random() < 0.1)]), s2[None],
                 np.array([rng.random() < 0.1]))
    for _ in range(warm_updates):  # train a little, so RMSprop's squares are no longer zero
        tr.update([0])
    start_net, start_rng = copy.deepcopy(tr.net), copy.deepcopy(tr.members[0].rng.bit_generator.state)
    w0 = tr.net.member_state(0)
    tr.update([0])  # the literal reading: 64 single-sample steps
    literal = tr.net.member_state(0)
    tr.net, tr.per_sample = start_net, [False]  # the same start, the batched reading (scale 2/3 of the sum)
    tr.scale = torch.tensor([2.0 / 3.0])
    tr.members[0].rng.bit_generator.state = start_rng
    tr.update([0])
    batched = tr.net.member_state(0)
    num = sum(float(((batched[k] - w0[k]) - (literal[k] - w0[k])).pow(2).sum()) for k in w0)
    den = sum(float((literal[k] - w0[k]).pow(2).sum()) for k in w0)
    return (num / den) ** 0.5


def matmul_peak_flops() -> float:
    """Single-thread float32 matmul rate at the network's own sizes (64x512 @ 512x256), best of 5."""
    a, b = torch.randn(64, 512), torch.randn(512, 256)
    best = 0.0
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(200):
            torch.mm(a, b)
        best = max(best, 200 * 2 * 64 * 512 * 256 / (time.perf_counter() - t0))
    return best


def sb3_steps_per_s(steps: int) -> float:
    import gymnasium as gym
    from stable_baselines3 import DQN

    import hsp_lib.rl.gridworld as gw

    env = gym.make(gw.ENV_IDS[16])
    model = DQN(
        "MlpPolicy", env, learning_rate=0.00025, buffer_size=2000, learning_starts=64, batch_size=64,
        gamma=0.95, train_freq=1, gradient_steps=1, target_update_interval=500, max_grad_norm=1e9,
        exploration_initial_eps=1.0, exploration_final_eps=1.0, device="cpu", seed=0, verbose=0,
        policy_kwargs=dict(net_arch=[512, 256, 64], activation_fn=torch.nn.ReLU,
                           optimizer_class=torch.optim.RMSprop, optimizer_kwargs=dict(alpha=0.95, eps=0.01)),
    )
    assert sum(p.numel() for p in model.q_net.parameters()) == 449_539
    model.learn(total_timesteps=200)  # warm-up
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps, reset_num_timesteps=False)
    return steps / (time.perf_counter() - t0)


def real_ms_per_step(algorithm: str, episodes: int, device: str = "cpu") -> tuple[float, float, int]:
    """A paper-profile 16x16 run's first ``episodes`` episodes, trained as a run is: (wall ms, CPU ms) per
    env step, and the env steps."""
    from hsp_lib.rl.study import PROFILE_READING, make_config
    from hsp_lib.rl.training import Trainer

    cfg = make_config(PROFILE_READING, 16, algorithm, 0, episodes)
    with tempfile.TemporaryDirectory(prefix="bench_real_") as tmp:
        tr = Trainer(cfg, tmp, device=device)
        t0, c0 = time.perf_counter(), time.process_time()
        summary = tr.train(resume=False, progress=False)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    n = summary["env_steps"]
    return 1000 * wall / n, 1000 * cpu / n, n


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--pop", type=int, default=8)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--keras-steps", type=int, default=40)
    ap.add_argument("--real-episodes", type=int, default=1000, help="episodes of the real-training rows (0: none)")
    ap.add_argument("--no-keras", action="store_true", help="leave out the literal Keras rows")
    a = ap.parse_args()
    if a.device != "cpu" and not (a.device.startswith("cuda") and torch.cuda.is_available()):
        raise SystemExit(f"error: --device {a.device}: no CUDA device here (torch {torch.__version__}, "
                         f"torch.cuda.is_available() is {torch.cuda.is_available()}); run it on a machine with a GPU")
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        raise SystemExit("error: Stable-Baselines3 is not installed: .venv/bin/pip install -r bench/requirements.txt") from None
    sb3, k1, kn = [], [], []
    for _ in range(a.repeats):  # interleaved so that machine load affects every row alike
        sb3.append(sb3_steps_per_s(a.steps))
        k1.append(kit_agent_steps_per_s(a.steps, 1, a.device))
        kn.append(kit_agent_steps_per_s(a.steps // 2, a.pop, a.device))
    s, one, many = max(sb3), max(k1), max(kn)
    peak = matmul_peak_flops()
    limit = peak / FLOPS_PER_UPDATE_16
    print(f"{a.steps} env steps with one update each, 16x16, best of {a.repeats} interleaved runs, device {a.device}")
    print(f"Stable-Baselines3 DQN      : {s:7.1f} steps/s   ({1000 / s:.2f} ms/step)  runs {[round(v, 1) for v in sb3]}")
    print(f"kit, population N=1        : {one:7.1f} steps/s   ({1000 / one:.2f} ms/step)  runs {[round(v, 1) for v in k1]}"
          f"   ratio to SB3 {one / s:.2f}x (goal 2.5x)")
    print(f"kit, population N={a.pop:<2}       : {many:7.1f} agent-steps/s ({1000 / many:.2f} ms/agent-step)  runs {[round(v, 1) for v in kn]}"
          f"   ratio to SB3 {many / s:.2f}x (goal 3x)")
    print(f"ratios to SB3 within each interleaved repeat: N=1 {[round(x / y, 2) for x, y in zip(k1, sb3)]}, "
          f"N={a.pop} {[round(x / y, 2) for x, y in zip(kn, sb3)]} (a loaded machine moves the best-of rows apart)")
    for algo in ("dqn", "hsp-dqn") if a.real_episodes else ():
        wall, cpu, n = real_ms_per_step(algo, a.real_episodes, a.device)
        print(f"real training, paper profile 16x16 {algo:7s}: first {a.real_episodes} episodes ({n} env steps) "
              f"{wall:.2f} ms/step wall, {cpu:.2f} ms/step CPU  (SB3 {1000 / s:.2f} ms/step: {1000 / s / wall:.2f}x)")
    print(f"physical limit: {FLOPS_PER_UPDATE_16 / 1e6:.1f} MFLOP per update (dense: {DENSE_FLOPS_PER_UPDATE_16 / 1e6:.1f}), "
          f"matmul peak {peak / 1e9:.1f} GFLOP/s on one thread -> {limit:.0f} updates/s; "
          f"the kit reaches {one / limit:.0%} of it at N=1, {many / limit:.0%} at N={a.pop}")
    for size in (8, 16) if not a.no_keras else ():
        t = kit_agent_steps_per_s(a.keras_steps, 1, a.device, size=size, loss_reduction="keras_per_sample", target_update=0)
        b = kit_agent_steps_per_s(max(a.keras_steps, 300), 1, a.device, size=size, loss_reduction="keras_batched", target_update=0)
        gaps = {w: keras_gap(size, w) for w in (0, 200)}
        print(f"literal Keras reading (keras_per_sample), {size}x{size}: {1000 / t:6.1f} ms per env step "
              f"({b / t:.0f}x the batched keras_batched at {1000 / b:.2f} ms); one step's weight change, "
              f"batched vs literal: relative difference {gaps[0]:.1%} from a fresh network, {gaps[200]:.1%} after 200 updates")


if __name__ == "__main__":
    main()
