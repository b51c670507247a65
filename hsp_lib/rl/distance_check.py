"""Do the distance levels change the empty room's result? The obstacle study's levels on Empty-16x16.

    python -m hsp_lib.rl.distance_check --root results/obstacles/runs --status     # finished, open
    python -m hsp_lib.rl.distance_check --root results/obstacles/runs --workers 1  # train / resume

The obstacle study replaces the paper's square regions with levels by shortest-path distance to the goal
(:mod:`~hsp_lib.rl.distance_curriculum`). On the empty room the two level functions share about 70% of
each level's cells (``docs/obstacles.md``), so they are not the same curriculum. This module trains HSP-DQN
with the distance levels (``algorithm="hsp-distance"``) on the empty 16x16 room: the paper schedule's
episodes, epsilon reset at each level opening, and every other field as the main study's 16x16 HSP-DQN
cell of the paper profile's reading (:func:`distance_runs`; :func:`check_same_but_levels` proves that
the level function is the only difference). Its seeds are then compared with two committed cells of the
main study (:func:`reference_runs`, read from the main study's run folders and never retrained):

- *distance minus squares*: HSP-DQN with distance levels against HSP-DQN with the paper's squares;
- *distance minus DQN*: the paper's claim (HSP-DQN succeeds from more starts than DQN), re-asked with the
  distance levels.

Each comparison is the difference in mean greedy success over the 780 starts (points) with its 95%
bootstrap interval and the two-sided permutation test over the seeds' splits (exact where they can be
enumerated, as for 10 against 10 seeds; 10 against 20 is drawn by seeded Monte Carlo), decided at the
study's alpha (:func:`hsp_lib.rl.study.report.decide`), with the per-seed values beside it; below :data:`MIN_SEEDS` finished seeds a cell it says "not answered yet" and quotes no
interval. Runs are named ``empty-distance/<reading>/16x16/hsp-distance/seed<k>``; they go through
:func:`hsp_lib.rl.sweep.run`, so a stopped run resumes from its checkpoint.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import pandas as pd

from ..kit import stats
from .agent import DQNConfig
from .rundir import config_diff, config_run_name, split_runs
from .study.plan import PROFILE_READING, READINGS, StudyPlan, make_config, stage_runs
from .study.report import ALPHA, MIN_FACTORIAL_SEEDS, decide

STAGE = "empty-distance"
"""The first part of every run's name."""
SIZE = 16
ALGORITHM = "hsp-distance"
SEEDS = 10
"""Seeds of the distance cell: as many as the main study's HSP-DQN cell of the profile's reading."""
MIN_SEEDS = MIN_FACTORIAL_SEEDS
"""Finished seeds each cell of a comparison needs before an interval and a test are quoted."""
REFERENCE_STAGE = "16x16"
COMPARISONS = (("distance minus squares", "hsp-dqn"), ("distance minus DQN", "dqn"))
"""Each comparison's name and the main study's algorithm it is made against."""
COLUMNS = ["comparison", "reading", "n", "difference", "ci_lo", "ci_hi", "p", "exact", "claim", "distance_values",
           "reference_values"]


def distance_runs(seeds: int = SEEDS, reading: str = PROFILE_READING, plan: StudyPlan | None = None) -> dict[str, DQNConfig]:
    """``name -> DQNConfig`` of the distance cell: the main study's 16x16 run of ``reading`` (its plan's
    base and episodes) with ``algorithm="hsp-distance"``, seeds ``0 .. seeds - 1``."""
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise ValueError(f"distance check: seeds = {seeds!r} must be a positive integer")
    if reading not in READINGS:
        raise ValueError(f"distance check: reading {reading!r} is not one of {', '.join(READINGS)}")
    plan = plan or StudyPlan()
    runs = {}
    for seed in range(seeds):
        cfg = make_config(reading, SIZE, ALGORITHM, seed, plan.episodes_16, plan.base)
        runs[config_run_name(cfg, prefix=f"{STAGE}/{reading}")] = cfg
    return runs


def reference_runs(reading: str = PROFILE_READING, plan: StudyPlan | None = None) -> dict[str, DQNConfig]:
    """The main study's 16x16 runs of ``reading`` that the distance cell is compared with: HSP-DQN (the
    squares) and DQN, as many seeds as the study plans for each (``profile_seeds_16`` for the profile's
    reading, else ``seeds_16_max``)."""
    plan = plan or StudyPlan()
    n = max(plan.seeds_16, plan.seeds_16_max)
    want = {algo: dict(plan.profile_seeds_16).get(algo, n) if reading == PROFILE_READING else n
            for _, algo in COMPARISONS}
    runs = stage_runs(plan, REFERENCE_STAGE, [reading], seeds={(reading, a): k for a, k in want.items()})
    return {k: v for k, v in runs.items() if v.algorithm in want}


def check_same_but_levels(distance: DQNConfig, squares: DQNConfig) -> None:
    """Raise ``ValueError`` unless ``distance`` and ``squares`` differ in ``algorithm`` alone (seeds aside)."""
    diff = {k: v for k, v in config_diff(squares, distance).items() if k not in ("algorithm", "seed")}
    if diff:
        raise ValueError(f"distance check: the distance cell differs from the squares cell in {sorted(diff)}, "
                         "not in the level function alone")


def status(root: str | Path, seeds: int = SEEDS, reading: str = PROFILE_READING) -> dict[str, Any]:
    """Finished and open runs of the distance cell under ``root``."""
    done, todo = split_runs(distance_runs(seeds, reading), root)
    return {"finished": len(done), "open": len(todo), "runs": len(done) + len(todo)}


def compare(distance: pd.DataFrame, reference: pd.DataFrame, reading: str = PROFILE_READING,
            n_boot: int = stats.N_BOOT, min_seeds: int = MIN_SEEDS) -> pd.DataFrame:
    """One row per comparison (:data:`COMPARISONS`) from per-run frames with columns ``algorithm``, ``seed``
    and ``success_pct`` (:func:`hsp_lib.rl.study.analysis.collect` of the distance cell's and the reference
    cells' finished runs): seeds ``n`` as ``distance/reference``, the difference in mean greedy success with
    its bootstrap interval, the permutation test's ``p`` and the claim; below ``min_seeds`` in either cell
    the interval, ``p`` and ``exact`` are empty and the claim is "not answered yet"."""
    x = distance[distance.algorithm == ALGORITHM].sort_values("seed").success_pct.to_numpy(float)
    rows = []
    for name, algo in COMPARISONS:
        y = reference[reference.algorithm == algo].sort_values("seed").success_pct.to_numpy(float)
        row: dict[str, Any] = {"comparison": name, "reading": reading, "n": f"{len(x)}/{len(y)}",
                               "difference": float("nan"), "ci_lo": float("nan"), "ci_hi": float("nan"),
                               "p": float("nan"), "exact": None, "claim": "not answered yet",
                               "distance_values": " ".join(f"{v:.1f}" for v in x),
                               "reference_values": " ".join(f"{v:.1f}" for v in y)}
        if len(x) and len(y):
            row["difference"] = float(x.mean() - y.mean())
        if min(len(x), len(y)) >= min_seeds:
            d = stats.difference(x, y, n_boot=n_boot)
            t = stats.permutation_test(x, y)
            row.update(ci_lo=d.lo, ci_hi=d.hi, p=t.p_value, exact=t.exact, claim=decide(d.estimate, t.p_value, ALPHA))
        rows.append(row)
    return pd.DataFrame(rows, columns=COLUMNS)


def verdict_lines(table: pd.DataFrame) -> list[str]:
    """A sentence per row of :func:`compare`, with the numbers it rests on."""
    out = []
    for r in table.itertuples():
        if r.claim == "not answered yet":
            out.append(f"{r.comparison} ({r.reading}): not answered yet (seeds {r.n}; at least {MIN_SEEDS} a cell)")
        else:
            test = "exact" if r.exact else "Monte Carlo"
            out.append(f"{r.comparison} ({r.reading}): {r.difference:+.1f} points [{r.ci_lo:+.1f}, {r.ci_hi:+.1f}], "
                       f"p = {r.p:.3g} ({test}; seeds {r.n}): {r.claim}")
    return out


def section(table: pd.DataFrame, finished: int, planned: int) -> str:
    """The markdown subsection of ``results/paper_vs_kit.md``: the status, then :func:`verdict_lines`."""
    lines = [f"- **Status:** {finished} of {planned} distance-level runs finished"
             f"{'' if finished == planned else ' (partial)'}.", *(f"- {line}" for line in verdict_lines(table))]
    return ("### The distance levels on the empty 16x16 room\n\n"
            "HSP-DQN with levels by path distance to the goal (the obstacle rooms' levels) against the main "
            "study's committed HSP-DQN (the paper's squares) and DQN cells, greedy success over the 780 starts "
            "(difference in means, 95% bootstrap interval, two-sided permutation test at 0.05: exact where every "
            "split of the seeds can be enumerated, else 100,000 seeded permutations):\n\n" + "\n".join(lines) + "\n")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m hsp_lib.rl.distance_check", description=__doc__.split("\n\n")[0])
    ap.add_argument("--root", required=True, help="the distance cell's run folders (results/obstacles/runs)")
    ap.add_argument("--status", action="store_true", help="print finished and open runs; train nothing")
    ap.add_argument("--seeds", type=int, default=SEEDS, help="seeds of the distance cell")
    ap.add_argument("--workers", type=int, default=1, help="CPUs of the local Ray (one run per CPU at a time)")
    ap.add_argument("--address", default=None, help="a Ray cluster (host:port) to train on instead")
    a = ap.parse_args(argv)
    try:
        runs = distance_runs(a.seeds)
    except ValueError as exc:
        print(f"distance_check: {exc}", file=sys.stderr)
        return 2
    s = status(a.root, a.seeds)
    print(f"distance cell under {a.root}: {s['finished']} of {s['runs']} runs finished, {s['open']} open")
    if a.status or not s["open"]:
        return 0
    from .study.plan import train

    trained = train(runs, a.root, workers=a.workers, address=a.address, progress=True)
    print(f"trained {len(trained)} runs")
    return 0


__all__ = ["STAGE", "SIZE", "ALGORITHM", "SEEDS", "MIN_SEEDS", "COMPARISONS", "distance_runs", "reference_runs",
           "check_same_but_levels", "status", "compare", "verdict_lines", "section", "main"]

if __name__ == "__main__":
    raise SystemExit(main())
