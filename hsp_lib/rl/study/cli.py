"""The study's command line: ``python -m hsp_lib.rl.study <stage>`` trains (or resumes) one stage."""
from __future__ import annotations

import argparse
import sys
from typing import Any

from ..rundir import split_runs
from .analysis import choose_readings_16, collect, distance_table, seeds_needed_16, status_table, status_totals
from .plan import FACTORIAL_STAGE, STAGES, StudyError, StudyPlan, stage_runs, train


# ----------------------------------------------------------------------------- command line
def plan_from_args(args: argparse.Namespace) -> StudyPlan:
    kw: dict[str, Any] = {}
    for name in ("seeds_8", "literal_seeds", "literal_episodes", "seeds_16", "episodes_8", "episodes_16", "factorial_seeds"):
        v = getattr(args, name)
        if v is not None:
            kw[name] = v
    if args.readings_16:
        kw["readings_16"] = tuple(args.readings_16)
    return StudyPlan(**kw)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m hsp_lib.rl.study",
                                 description="Train (or resume) one stage of the open-choice study; notebook 08 analyses it.")
    ap.add_argument("stage", choices=(*STAGES, FACTORIAL_STAGE))
    ap.add_argument("--root", default="results/study/runs", help="study run folders (default: %(default)s)")
    ap.add_argument("--workers", type=int, default=1, help="CPUs of the local Ray, or the cap on a cluster (default: %(default)s)")
    ap.add_argument("--address", default=None, help="a Ray cluster (host:port); default: a local Ray")
    ap.add_argument("--population", type=int, default=None,
                    help="runs per task (default: 1 on a CPU, where larger populations pay for their longest member's "
                         "tail; with --device cuda one population per GPU)")
    ap.add_argument("--device", default="cpu", help="cpu, or cuda: a population per task on a GPU of its own")
    ap.add_argument("--max-runs", type=int, default=None, help="train at most this many open runs, then stop")
    ap.add_argument("--readings-16", nargs="+", default=None, help="16x16 readings (default: chosen from the 8x8 results)")
    ap.add_argument("--status", action="store_true",
                    help="print the stage's finished and open runs per reading and algorithm, with the projected compute, and exit")
    for name in ("seeds_8", "literal_seeds", "literal_episodes", "seeds_16", "episodes_8", "episodes_16", "factorial_seeds"):
        ap.add_argument("--" + name.replace("_", "-"), type=int, default=None)
    args = ap.parse_args(argv)
    try:
        plan = plan_from_args(args)
        readings = None
        seeds = None
        if args.stage == "16x16":
            readings = list(plan.readings_16) if plan.readings_16 else None
            if readings is None:
                eight = {**stage_runs(plan, "8x8"), **stage_runs(plan, "8x8-short")}
                df = collect(eight, args.root)
                readings, _ = choose_readings_16(distance_table(df), plan, per_seed=df)
            sixteen = stage_runs(plan, "16x16", readings)
            seeds = seeds_needed_16(collect(sixteen, args.root), plan)
        runs = stage_runs(plan, args.stage, readings, seeds)
        finished, todo = split_runs(runs, args.root)
        print(f"stage {args.stage}: {len(runs)} runs, {len(finished)} finished, {len(todo)} to train", flush=True)
        if args.status:
            table = status_table(runs, args.root)
            print(table.to_string(index=False))
            print(status_totals(table))
            return 0
        population = args.population if args.population is not None or args.device != "cpu" else 1
        trained = train(runs, args.root, args.workers, args.address, population, max_runs=args.max_runs,
                        device=args.device)
        print(f"trained {len(trained)} runs", flush=True)
    except (StudyError, ValueError, ConnectionError) as exc:
        print(f"study: {exc}", file=sys.stderr)
        return 2
    return 0

