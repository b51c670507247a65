"""The study's command line: ``python -m hsp_lib.rl.study <stage>`` trains (or resumes) one stage."""
from __future__ import annotations

import argparse
import sys
from typing import Any

from ..rundir import split_runs
from .analysis import choose_readings_16, collect, distance_table, seeds_needed_16, status_table, status_totals
from .plan import (
    CHOICES_STAGE,
    PROFILE_READING,
    SCREEN_STAGE,
    STAGES,
    VARIANT_STAGES,
    StudyError,
    StudyPlan,
    stage_runs,
    train,
    variant_runs,
)
from .variants import screen_reference_runs, template_screen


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
    ap.add_argument("stage", choices=(*STAGES, *VARIANT_STAGES))
    ap.add_argument("--root", default="results/study/runs", help="study run folders (default: %(default)s)")
    ap.add_argument("--workers", type=int, default=1, help="CPUs of the local Ray, or the cap on a cluster (default: %(default)s)")
    ap.add_argument("--address", default=None, help="a Ray cluster (host:port); default: a local Ray")
    ap.add_argument("--population", type=int, default=1,
                    help="runs per task (default: %(default)s; larger populations pay for their longest member's tail)")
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
        if args.stage == CHOICES_STAGE:
            screen = variant_runs(plan, SCREEN_STAGE)
            table = template_screen(collect({**screen, **screen_reference_runs(plan)}, args.root), plan)
            screened = bool(len(table)) and bool(table.screened.all())
            carried = list(table.loc[table.carried, "variant"].unique()) if screened else []
            if not screened:
                print(f"16x16 choices: the 8x8 screen ({SCREEN_STAGE}) is not finished; training the cells that do not "
                      "depend on it (the epsilon floor and the initialisation)", flush=True)
            runs = variant_runs(plan, CHOICES_STAGE, carried)
        else:
            runs = stage_runs(plan, args.stage, readings, seeds)
        finished, todo = split_runs(runs, args.root)
        print(f"stage {args.stage}: {len(runs)} runs, {len(finished)} finished, {len(todo)} to train", flush=True)
        if args.status:
            reference = None
            if args.stage in VARIANT_STAGES:  # open cells without a finished run: estimated from their reference cell
                reference = screen_reference_runs(plan) if args.stage == SCREEN_STAGE else \
                    {k: v for k, v in stage_runs(plan, "16x16", [PROFILE_READING]).items()}
            table = status_table(runs, args.root, reference)
            print(table.to_string(index=False))
            print(status_totals(table))
            return 0
        trained = train(runs, args.root, args.workers, args.address, args.population, max_runs=args.max_runs)
        print(f"trained {len(trained)} runs", flush=True)
    except (StudyError, ValueError, ConnectionError) as exc:
        print(f"study: {exc}", file=sys.stderr)
        return 2
    return 0

