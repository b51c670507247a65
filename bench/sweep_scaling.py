"""Sweep scaling: the same small grid through a plain in-process loop and through Ray on 1 and 2 CPUs.

    python bench/sweep_scaling.py [--episodes 25] [--runs 4]

Prints runs per minute for each way, Ray's start-up and its overhead per task (sweep wall time minus
the runs' own training time, over the tasks; it includes each worker's first import of torch; and,
stricter, Ray's wall time minus the loop's, over the tasks), and
both as fractions of one 16x16 paper run, estimated from a measured 16x16 cost per step times the
steps of the committed paper-profile 16x16 DQN run (results/runs/16x16/dqn/seed0/summary.json; 8000
episodes at 50 steps if it is missing). Goals (issue 13): overhead under 5% of a 16x16 run; 2 CPUs at
least 1.6x one CPU where the cores allow it. One task per run (``population=1``), so every run pays
the per-task overhead. All numbers come from this one invocation, side by side.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import time
from pathlib import Path

import pandas as pd

from hsp_lib.rl import sweep
from hsp_lib.rl.agent import DQNConfig
from hsp_lib.rl.training import train_population

REPO = Path(__file__).resolve().parents[1]
PAPER_RUN = REPO / "results" / "runs" / "16x16" / "dqn" / "seed0" / "summary.json"


def step_cost_16(tmp: Path, episodes: int = 12) -> float:
    """Seconds per environment step of a 16x16 DQN run, measured once the replay memory is full enough to learn."""
    cfg = DQNConfig(size=16, algorithm="dqn", n_episodes=episodes, checkpoint_every=episodes, seed=0)
    train_population([cfg], [tmp / "cost16"], progress=False)
    log = pd.read_csv(tmp / "cost16" / "log.csv")
    warm = log[log.steps.cumsum() > cfg.learning_starts + cfg.max_steps]  # updates on every step by then
    return float((warm.wall_s.iloc[-1] - warm.wall_s.iloc[0]) / warm.steps.iloc[1:].sum())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=25, help="episodes per 8x8 run")
    ap.add_argument("--runs", type=int, default=4, help="runs in the grid (seeds x {dqn, hsp-dqn})")
    args = ap.parse_args()
    seeds = list(range((args.runs + 1) // 2))
    grid = {"size": [8], "algorithm": ["dqn", "hsp-dqn"], "seed": seeds, "n_episodes": args.episodes,
            "checkpoint_every": args.episodes}
    runs = sweep.expand(grid)
    n = len(runs)
    print(f"machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f} (other processes share the cores)")
    print(f"grid: {n} runs of 8x8, {args.episodes} episodes each, one task per run\n")
    tmp = Path(tempfile.mkdtemp(prefix="sweep_scaling_"))
    try:
        step_s = step_cost_16(tmp)
        steps16 = json.loads(PAPER_RUN.read_text())["env_steps"] if PAPER_RUN.exists() else 8000 * 50
        run16_s = step_s * steps16

        def loop(tag: str) -> tuple[float, float]:
            t0 = time.perf_counter()
            train_population(list(runs.values()), [tmp / tag / name for name in runs], progress=False)
            wall = time.perf_counter() - t0
            return wall, sum(json.loads((tmp / tag / name / "summary.json").read_text())["wall_s"] for name in runs)

        loops = [loop("loop_before")]

        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
        import ray

        t0 = time.perf_counter()
        ray.init(num_cpus=2, include_dashboard=False, object_store_memory=150 * 2 ** 20, logging_level="ERROR")
        start_s = time.perf_counter() - t0
        ray_s, ray_train = {}, {}
        try:
            for cpus in (1, 2):  # one Ray, the sweep capped at 1 then 2 CPUs
                res = sweep.run(runs, tmp / f"ray{cpus}", cpus=cpus, population=1, progress=False, table_name=None)
                ray_s[cpus] = res.wall_s
                ray_train[cpus] = sum(s["wall_s"] for s in res.summaries.values())
        finally:
            ray.shutdown()
        loops.append(loop("loop_after"))  # the loop before and after Ray: how much the machine's load drifted
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    loop_s, loop_train = (sum(x) / 2 for x in zip(*loops))
    per_task = (ray_s[1] - ray_train[1]) / n
    loop_per_run = (loop_s - loop_train) / n
    print(f"16x16 cost: {1000 * step_s:.2f} ms per step x {steps16} steps "
          f"({'paper-profile run' if PAPER_RUN.exists() else 'upper bound'}) = {run16_s / 60:.1f} min per 16x16 run\n")
    print(f"in-process loop before / after Ray: {loops[0][0]:.1f} s / {loops[1][0]:.1f} s (the table uses the mean)")
    rows = [("in-process loop, 1 CPU", loop_s, loop_train), ("Ray, 1 CPU", ray_s[1], ray_train[1]),
            ("Ray, 2 CPUs", ray_s[2], ray_train[2])]
    print(f"{'way':<24}{'wall s':>9}{'runs/min':>10}{'vs loop':>9}{'train s (sum of runs)':>24}")
    for name, wall, train in rows:
        print(f"{name:<24}{wall:>9.1f}{60 * n / wall:>10.2f}{loop_s / wall:>8.2f}x{train:>24.1f}")
    print()
    print(f"Ray start-up (ray.init, once per sweep): {start_s:.1f} s = {100 * start_s / run16_s:.2f}% of a 16x16 run")
    print(f"Ray overhead per task (1 CPU: wall - training, per task): {per_task:.2f} s "
          f"= {100 * per_task / run16_s:.3f}% of a 16x16 run (goal < 5%); in-process loop's own per run: {loop_per_run:.2f} s")
    vs_loop = (ray_s[1] - loop_s) / n
    print(f"Ray 1 CPU vs the loop, wall difference per task (also counts Ray's own processes slowing training): "
          f"{vs_loop:.2f} s = {100 * vs_loop / run16_s:.3f}% of a 16x16 run")
    print(f"2 CPUs vs 1 CPU through Ray: {ray_s[1] / ray_s[2]:.2f}x runs/min (goal >= 1.6x where the cores allow); "
          f"training time per run {ray_train[2] / ray_train[1]:.2f}x longer side by side")


if __name__ == "__main__":
    main()
