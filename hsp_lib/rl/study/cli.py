"""The study's command line: ``python -m hsp_lib.rl.study <stage>`` trains (or resumes) one stage."""
from __future__ import annotations

import argparse
import sys
from typing import Any

import pandas as pd

from ..rundir import split_runs
from .analysis import choose_readings_16, collect, distance_table, seeds_needed_16, status_table, status_totals
from .plan import (
    CHOICES_STAGE,
    PROFILE_READING,
    SCREEN_STAGE,
    STAGES,
    VARIANT_READING,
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


def runs_of_stage(plan: StudyPlan, stage: str, root: str, say=print) -> dict:
    """The runs a stage trains today: the 16x16 readings chosen from the 8x8 results (unless the plan fixes
    them) with the seeds their intervals ask for; the 16x16 choices with the template variants the finished
    8x8 screen carries (before it finishes: the floor and the initialisation only)."""
    readings = None
    seeds = None
    if stage == "16x16":
        readings = list(plan.readings_16) if plan.readings_16 else None
        if readings is None:
            eight = {**stage_runs(plan, "8x8"), **stage_runs(plan, "8x8-short")}
            df = collect(eight, root)
            readings, _ = choose_readings_16(distance_table(df), plan, per_seed=df)
        sixteen = stage_runs(plan, "16x16", readings)
        seeds = seeds_needed_16(collect(sixteen, root), plan)
    if stage == CHOICES_STAGE:
        screen = variant_runs(plan, SCREEN_STAGE)
        table = template_screen(collect({**screen, **screen_reference_runs(plan)}, root), plan)
        screened = bool(len(table)) and bool(table.screened.all())
        carried = list(table.loc[table.carried, "variant"].unique()) if screened else []
        if not screened:
            say(f"16x16 choices: the 8x8 screen ({SCREEN_STAGE}) is not finished; its cells for now are those that do "
                "not depend on it (the epsilon floor and the initialisation)")
        return variant_runs(plan, CHOICES_STAGE, carried)
    return stage_runs(plan, stage, readings, seeds)


def _reference(plan: StudyPlan, stage: str) -> dict | None:
    """Runs whose cost stands in for a variant stage's cells that have no finished run yet."""
    if stage not in VARIANT_STAGES:
        return None
    if stage == SCREEN_STAGE:
        return screen_reference_runs(plan)
    return dict(stage_runs(plan, "16x16", [VARIANT_READING.get(stage, PROFILE_READING)]))


def only_algorithm(runs: dict, algorithm: str) -> dict:
    """The runs of ``algorithm``; a :class:`StudyError` naming the stage's algorithms when it has none."""
    kept = {name: cfg for name, cfg in runs.items() if cfg.algorithm == algorithm}
    if not kept:
        have = sorted({cfg.algorithm for cfg in runs.values()})
        raise StudyError(f"--algorithm {algorithm!r}: this stage has no such runs (its algorithms: {', '.join(have)})")
    return kept


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m hsp_lib.rl.study",
                                 description="Train (or resume) one stage of the open-choice study; notebook 08 analyses it.")
    ap.add_argument("stage", choices=(*STAGES, *VARIANT_STAGES, "all"),
                    help="the stage to train; 'all' with --status: every stage's status and the study's total")
    ap.add_argument("--root", default="results/study/runs", help="study run folders (default: %(default)s)")
    ap.add_argument("--workers", type=int, default=1, help="CPUs of the local Ray, or the cap on a cluster (default: %(default)s)")
    ap.add_argument("--address", default=None, help="a Ray cluster (host:port); default: a local Ray")
    ap.add_argument("--population", type=int, default=None,
                    help="runs per task (default: 1 on a CPU, where larger populations pay for their longest member's "
                         "tail; with --device cuda one population per GPU)")
    ap.add_argument("--device", default="cpu", help="cpu, or cuda: a population per task on a GPU of its own")
    ap.add_argument("--max-runs", type=int, default=None, help="train at most this many open runs, then stop")
    ap.add_argument("--algorithm", default=None,
                    help="train only this algorithm's open runs of the stage (dqn, hsp-dqn, ...); --status still "
                         "shows the whole stage")
    ap.add_argument("--longest-first", action="store_true",
                    help="one sweep over all open runs, longest first (default: seed by seed across the cells, so a "
                         "study stopped half way has balanced cells)")
    ap.add_argument("--readings-16", nargs="+", default=None, help="16x16 readings (default: chosen from the 8x8 results)")
    ap.add_argument("--status", action="store_true",
                    help="print the stage's finished and open runs per reading and algorithm, with the projected compute, and exit")
    for name in ("seeds_8", "literal_seeds", "literal_episodes", "seeds_16", "episodes_8", "episodes_16", "factorial_seeds"):
        ap.add_argument("--" + name.replace("_", "-"), type=int, default=None)
    args = ap.parse_args(argv)
    try:
        plan = plan_from_args(args)
        if args.stage == "all":
            if not args.status:
                raise StudyError("'all' is for --status only: train one stage at a time (they depend on each other's results)")
            tables = []
            for stage in (*STAGES, *VARIANT_STAGES):
                try:
                    stage_of = runs_of_stage(plan, stage, args.root, say=lambda m: None)
                except StudyError as exc:  # a stage whose runs depend on results not there yet
                    print(f"{stage}: not planned yet ({exc})")
                    continue
                t = status_table(stage_of, args.root, _reference(plan, stage))
                print(f"{stage}: {status_totals(t).splitlines()[0].removeprefix('total: ')}")
                tables.append(t)
            print(status_totals(pd.concat(tables, ignore_index=True)))
            return 0
        runs = runs_of_stage(plan, args.stage, args.root, say=lambda m: print(m, flush=True))
        finished, todo = split_runs(runs, args.root)
        print(f"stage {args.stage}: {len(runs)} runs, {len(finished)} finished, {len(todo)} to train", flush=True)
        if args.status:
            table = status_table(runs, args.root, _reference(plan, args.stage))
            print(table.to_string(index=False))
            print(status_totals(table))
            return 0
        population = args.population if args.population is not None or args.device != "cpu" else 1
        if args.algorithm is not None:
            runs = only_algorithm(runs, args.algorithm)
        trained = train(runs, args.root, args.workers, args.address, population, max_runs=args.max_runs,
                        balanced=not args.longest_first, device=args.device)
        print(f"trained {len(trained)} runs", flush=True)
    except (StudyError, ValueError, ConnectionError) as exc:
        print(f"study: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # Ctrl-C or SIGTERM: the sweep saved the runs under way and said where
        print("study: stopped; the same command resumes from the saved checkpoints", file=sys.stderr)
        return 130
    return 0
