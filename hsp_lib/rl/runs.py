"""Training runs' results aggregated over seeds (notebooks 02 and 03).

A run is named ``<size>x<size>/<algorithm>/seed<k>`` (:func:`hsp_lib.rl.rundir.run_name`): its folder
under ``results/runs/`` and its key in the notebooks' dicts and metrics. With several seeds, every number
the tables print is the mean over seeds with a 95% bootstrap interval
(:func:`hsp_lib.kit.stats.mean_ci_str`); :func:`block_summary` and :func:`success_summary` build
those rows for Tables 1-2 and Table 9.
"""
from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np
import pandas as pd

from ..kit.stats import mean_ci_str
from . import evaluation as ev
from .rundir import run_name


def algos_for(size: int, algorithms: Iterable[str], skip_runs: Iterable[str] = ()) -> list[str]:
    """The ``algorithms`` run on ``size``: those whose group (``"16x16/hsp-gated"``) is not in ``skip_runs``."""
    skip = set(skip_runs)
    return [a for a in algorithms if run_name(size, a) not in skip]


def block_summary(per_seed: Sequence[pd.DataFrame]) -> tuple[pd.DataFrame, list[float]]:
    """Tables 1-2 over seeds: ``per_seed`` are :func:`hsp_lib.rl.evaluation.block_table` results of one
    algorithm (same blocks). Returns the table (episodes and epsilon of the first seed, every count as
    mean [95% CI]) and the mean success rate per block."""
    if not per_seed:
        raise ValueError("block_summary needs at least one seed's block table")
    t = per_seed[0][["episodes", "epsilon"]].copy()
    for col in ("total_steps", "successful_episodes", "success_rate_pct"):
        t[col] = [mean_ci_str([p[col].iloc[i] for p in per_seed]) for i in range(len(t))]
    rates = [float(np.mean([p.success_rate_pct.iloc[i] for p in per_seed])) for i in range(len(t))]
    return t, rates


def success_summary(per_seed: Sequence[pd.DataFrame]) -> dict:
    """Table 9's row over seeds from :func:`hsp_lib.rl.evaluation.evaluate` results of one algorithm:
    succeeded, failed, success rate, path length over the BFS optimum (as mean [95% CI] strings),
    the number of starts, and the plain means (``success_rate_mean``, ``path_over_optimal_mean``,
    None when no seed solved a start)."""
    if not per_seed:
        raise ValueError("success_summary needs at least one seed's evaluation")
    rates = [100 * p.success.mean() for p in per_seed]
    ratio = [r for r in (ev.over_optimal(p) for p in per_seed) if r == r]          # nan: nothing solved
    return {"succeeded": mean_ci_str([p.success.sum() for p in per_seed]),
            "failed": mean_ci_str([(~p.success).sum() for p in per_seed]),
            "success_rate_pct": mean_ci_str(rates),
            "path_over_optimal": mean_ci_str(ratio) if ratio else "n/a",
            "starts": len(per_seed[0]),
            "success_rate_mean": float(np.mean(rates)),
            "path_over_optimal_mean": float(np.mean(ratio)) if ratio else None}
