"""Population tail: what a population costs when its members finish at different times.

    python bench/population_tail.py [--episodes 120] [--members 4]

A population (``hsp_lib.rl.training.PopulationTrainer``) updates all its members in lockstep, and a
member that has finished keeps its slot in the stacked networks until the last one ends. On a CPU the
per-agent cost of a step is about the same alone or in a population (README), so a population whose
members need very different numbers of steps pays for its full size during the longest member's tail.
In the study this is the rule, not the exception: a 16x16 DQN run that never finds the goal takes
8000 x 50 steps, a successful run 150,000.

The bench trains the same runs twice, side by side in one invocation: one population (one long member,
the others a quarter of its episodes), and each run alone (population of 1, one after the other). It
prints both wall times, their ratio, and the cost per step of the long member in each, and checks that
the long member's log is the same both ways (bit-identical by design).
"""
from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

import pandas as pd
import torch

from hsp_lib.rl.agent import DQNConfig
from hsp_lib.rl.training import train_population


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=120, help="episodes of the long member (the others: a quarter)")
    ap.add_argument("--members", type=int, default=4, help="members of the population")
    ap.add_argument("--size", type=int, default=16, help="grid size")
    args = ap.parse_args()
    if args.members < 2 or args.episodes < 8:
        raise SystemExit("population_tail: --members must be at least 2 and --episodes at least 8")
    torch.set_num_threads(1)
    short = max(args.episodes // 4, 1)
    cfgs = [DQNConfig(size=args.size, algorithm="dqn", seed=k, n_episodes=args.episodes if k == 0 else short,
                      checkpoint_every=args.episodes) for k in range(args.members)]
    print(f"machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f} (other processes share the cores)")
    print(f"{args.members} DQN runs on {args.size}x{args.size}: one of {args.episodes} episodes, "
          f"{args.members - 1} of {short}\n")
    tmp = Path(tempfile.mkdtemp(prefix="population_tail_"))
    try:
        t0 = time.perf_counter()
        train_population(cfgs, [tmp / "pop" / f"m{k}" for k in range(args.members)], progress=False)
        pop_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        for k, cfg in enumerate(cfgs):
            train_population([cfg], [tmp / "alone" / f"m{k}"], progress=False)
        alone_s = time.perf_counter() - t0
        logs = {way: pd.read_csv(tmp / way / "m0" / "log.csv") for way in ("pop", "alone")}
        steps = {way: int(log.steps.sum()) for way, log in logs.items()}
        same = logs["pop"].drop(columns="wall_s").equals(logs["alone"].drop(columns="wall_s"))
        # the long member's tail: the episodes after the short members have finished
        tail = {way: log[log.episode > short] for way, log in logs.items()}
        tail_ms = {way: 1000 * float(t.wall_s.iloc[-1] - logs[way].wall_s[logs[way].episode == short].iloc[0])
                   / max(int(t.steps.sum()), 1) for way, t in tail.items()}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"{'way':<34}{'wall s':>9}")
    print(f"{'one population of ' + str(args.members):<34}{pop_s:>9.1f}")
    print(f"{'each run alone, one after another':<34}{alone_s:>9.1f}")
    print(f"\nalone / population wall time: {alone_s / pop_s:.2f}x (below 1: the runs alone are cheaper)")
    print(f"long member's tail (after episode {short}), ms per step: in the population {tail_ms['pop']:.2f}, "
          f"alone {tail_ms['alone']:.2f} ({tail_ms['pop'] / tail_ms['alone']:.2f}x)")
    print(f"long member's log the same both ways (wall times aside): {same} ({steps['pop']} steps)")


if __name__ == "__main__":
    main()
