"""Environment steps per second with one gradient update per step, 16x16 paper network:
this kit's trainer versus Stable-Baselines3 DQN configured the same, side by side in one run.

    .venv/bin/pip install -r bench/requirements.txt      # SB3 is a benchmark-only dependency
    .venv/bin/python bench/train_throughput.py [--steps 3000] [--repeats 2]

Both: the MLP 588-512-256-64-3 (ReLU), RMSprop (lr 0.00025, alpha 0.95, eps 0.01), replay 2000,
minibatch 64, gamma 0.95, target network every 500 updates, train_freq 1 / gradient_steps 1,
learning starts at 64 transitions, one torch thread, the same registered env (HSP-Empty-16x16-v0).
Differences SB3 does not let one configure away: its Huber loss (the kit: MSE as the paper) and its
gradient-norm clipping (set to a huge value here). Both run the same number of steps after the same
warm-up; exploration is fixed at epsilon 1.0 so that the episode lengths are alike.
"""
import argparse
import os
import tempfile
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
import torch  # noqa: E402

torch.set_num_threads(1)

from hsp_lib.rl.agent import DQNConfig  # noqa: E402
from hsp_lib.rl.training import Trainer  # noqa: E402


def kit_steps_per_s(steps: int) -> float:
    cfg = DQNConfig(size=16, algorithm="dqn", n_episodes=10 ** 6, eps_decay=1.0, eps_min=1.0, seed=0,
                    target_update=500, loss_reduction="mean")  # as SB3: a target network, mean loss
    tr = Trainer(cfg, tempfile.mkdtemp(prefix="bench_kit_"))
    while tr.env_steps < 200:  # warm-up: fill past learning_starts
        tr.run_episode()
    n0, t0 = tr.env_steps, time.perf_counter()
    while tr.env_steps - n0 < steps:
        tr.run_episode()
    return (tr.env_steps - n0) / (time.perf_counter() - t0)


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


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--repeats", type=int, default=2)
    a = ap.parse_args()
    kit, sb3 = [], []
    for _ in range(a.repeats):  # interleaved so that machine load affects both alike
        kit.append(kit_steps_per_s(a.steps))
        sb3.append(sb3_steps_per_s(a.steps))
    k, s = max(kit), max(sb3)
    print(f"{a.steps} env steps with one update each, 16x16, best of {a.repeats} interleaved runs")
    print(f"hsp-kit Trainer      : {k:7.1f} steps/s   ({1000 / k:.2f} ms/step)  runs {[round(v, 1) for v in kit]}")
    print(f"Stable-Baselines3 DQN: {s:7.1f} steps/s   ({1000 / s:.2f} ms/step)  runs {[round(v, 1) for v in sb3]}")
    print(f"ratio kit / SB3: {k / s:.2f}x")


if __name__ == "__main__":
    main()
