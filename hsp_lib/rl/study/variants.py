"""The variant stages' analysis: the mechanism's 2x2 factorial, the 8x8 screen of the Keras template's
choices and the 16x16 comparisons of each variant with its reference cell.

A variant (:data:`~hsp_lib.rl.study.plan.VARIANTS`) changes one or two fields of the profile's reading; its
runs sit beside the runs of the reading unchanged (the *reference cell*: the 8x8 or 16x16 stage's runs of
:data:`~hsp_lib.rl.study.plan.PROFILE_READING`, same algorithm). Every comparison here is between
independently seeded groups of runs: differences of means with bootstrap intervals
(:func:`~hsp_lib.kit.stats.difference`), two-sided permutation tests (exact where every split can be
enumerated), per-seed values beside each mean, and nothing is pooled across cells.
"""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from ...kit import stats
from ..agent import DQNConfig
from .plan import (
    ALWAYS_CARRIED,
    BASELINE_READING,
    FACTORIAL_STAGE,
    PROFILE_READING,
    RESETS_A_STAGE,
    SCREEN_STAGE,
    TEMPLATE_VARIANTS,
    VARIANTS,
    StudyPlan,
    stage_runs,
)

FACTORIAL_CELLS = {  # (curriculum, resets) -> (stage, algorithm, variant)
    ("uniform", "no"): ("16x16", "dqn", ""),
    ("uniform", "yes"): (FACTORIAL_STAGE, "dqn", "eps_resets=schedule"),
    ("HSP", "yes"): ("16x16", "hsp-dqn", ""),
    ("HSP", "no"): (FACTORIAL_STAGE, "hsp-dqn", "eps_resets=none"),
}
"""The factorial's four cells: uniform starts without resets is DQN, the HSP curriculum with its resets is
HSP-DQN (both from the 16x16 stage), the two others are the factorial stage's."""


def screen_reference_runs(plan: StudyPlan) -> dict[str, DQNConfig]:
    """The 8x8 stage's runs of the profile's reading: the reference cells of the 8x8 screen."""
    return {k: v for k, v in stage_runs(plan, "8x8").items() if k.split("/")[1] == PROFILE_READING}


def _cell(df: pd.DataFrame, stage: str, algorithm: str, variant: str, reading: str = PROFILE_READING) -> pd.DataFrame:
    if df.empty:
        return df
    v = df["variant"] if "variant" in df else pd.Series("", index=df.index)
    return df[(df.stage == stage) & (df.reading == reading) & (df.algorithm == algorithm) & (v == variant)]


def _values(g: pd.DataFrame, value: str) -> np.ndarray:
    return g.sort_values("seed")[value].to_numpy(float) if len(g) else np.zeros(0)


def _per_seed(v: np.ndarray) -> str:
    return " ".join(f"{x:.0f}" for x in v)


def train_mean(df: pd.DataFrame) -> pd.Series:
    """Each run's mean training success over the paper's episode blocks (points): its learning curve in one number."""
    cols = [c for c in df.columns if c.startswith("block ")]
    return df[cols].mean(axis=1) if cols else pd.Series(np.nan, index=df.index)


def _compare(x: np.ndarray, y: np.ndarray, n_boot: int) -> dict[str, Any]:
    """Mean of x minus mean of y with its bootstrap interval and the permutation p-value (nan if a group is empty)."""
    if len(x) == 0 or len(y) == 0:
        return {"difference_pts": np.nan, "ci_lo": np.nan, "ci_hi": np.nan, "p_permutation": np.nan, "exact": False}
    d = stats.difference(x, y, n_boot=n_boot)
    p = stats.permutation_test(x, y)
    return {"difference_pts": d.estimate, "ci_lo": d.lo, "ci_hi": d.hi, "p_permutation": p.p_value, "exact": p.exact}


# ----------------------------------------------------------------------------- the factorial
def factorial_cells(df: pd.DataFrame, value: str = "success_pct", n_boot: int = stats.N_BOOT,
                    threshold: float = 90.0) -> pd.DataFrame:
    """The factorial's four cells: n seeds, mean greedy success with its bootstrap interval, the per-seed
    values, and the seeds at or above ``threshold`` (k/n with the Clopper-Pearson interval)."""
    rows = []
    for (curriculum, resets), (stage, algo, variant) in FACTORIAL_CELLS.items():
        v = _values(_cell(df, stage, algo, variant), value)
        row: dict = {"curriculum": curriculum, "epsilon_resets": resets, "stage": stage, "algorithm": algo,
                     "variant": variant or "-", "n": len(v)}
        if len(v):
            s = stats.bootstrap_interval(v, n_boot=n_boot)
            k = int((v >= threshold).sum())
            cp = stats.clopper_pearson(k, len(v))
            row.update(mean=s.estimate, ci_lo=s.lo, ci_hi=s.hi, per_seed=_per_seed(v),
                       solved=f"{k}/{len(v)} [{100 * cp.lo:.0f}%, {100 * cp.hi:.0f}%]")
        rows.append(row)
    return pd.DataFrame(rows)


def factorial_effects(df: pd.DataFrame, value: str = "success_pct", n_boot: int = stats.N_BOOT,
                      seed: int = 0) -> pd.DataFrame:
    """The factorial's answer in points of ``value``, each effect with a 95% bootstrap interval (every cell
    resampled on its own, the same resamples for every contrast):

    - the four simple effects (the curriculum with and without resets, the resets under uniform starts and
      under the curriculum), each also with its two-sided permutation p-value;
    - the two main effects (the mean of a factor's two simple effects) and the interaction (the curriculum's
      effect with resets minus without; the same number as the resets' effect under the curriculum minus under
      uniform starts): bootstrap intervals only, no test;
    - the paper's comparison, HSP-DQN minus DQN (both factors at once), split into the curriculum alone
      (HSP-DQN without resets minus DQN) and what the resets add on top of it (HSP-DQN minus HSP-DQN
      without resets); the two parts sum to the whole.

    ``complete`` says whether all four cells have runs, ``min_seeds`` how many the smallest has; an effect
    needing a missing cell is nan."""
    cells = {k: _values(_cell(df, *where), value) for k, where in FACTORIAL_CELLS.items()}
    un, ur, hn, hr = cells["uniform", "no"], cells["uniform", "yes"], cells["HSP", "no"], cells["HSP", "yes"]
    complete = all(len(v) for v in cells.values())
    rng = np.random.default_rng(seed)
    boot = {k: (rng.choice(v, (n_boot, len(v)), replace=True).mean(1) if len(v) else np.full(n_boot, np.nan))
            for k, v in cells.items()}
    m = {k: (float(v.mean()) if len(v) else np.nan) for k, v in cells.items()}

    def contrast(weights: Mapping[tuple[str, str], float]) -> tuple[float, float, float]:
        point = sum(w * m[k] for k, w in weights.items())
        b = sum(w * boot[k] for k, w in weights.items())
        if not np.isfinite(point):
            return np.nan, np.nan, np.nan
        lo, hi = np.quantile(b, [0.025, 0.975])
        return float(point), float(lo), float(hi)

    U_N, U_R, H_N, H_R = ("uniform", "no"), ("uniform", "yes"), ("HSP", "no"), ("HSP", "yes")
    effects: list[tuple[str, dict[tuple[str, str], float], tuple[np.ndarray, np.ndarray] | None]] = [
        ("HSP-DQN - DQN (curriculum and resets together: the paper's comparison)", {H_R: 1, U_N: -1}, (hr, un)),
        ("  of which the curriculum alone: HSP-DQN without resets - DQN", {H_N: 1, U_N: -1}, (hn, un)),
        ("  of which the resets on top: HSP-DQN - HSP-DQN without resets", {H_R: 1, H_N: -1}, (hr, hn)),
        ("curriculum, with resets: HSP-DQN - DQN with resets", {H_R: 1, U_R: -1}, (hr, ur)),
        ("resets, uniform starts: DQN with resets - DQN", {U_R: 1, U_N: -1}, (ur, un)),
        ("main effect of the curriculum (mean of its two simple effects)", {H_R: .5, H_N: .5, U_R: -.5, U_N: -.5}, None),
        ("main effect of the resets (mean of its two simple effects)", {H_R: .5, U_R: .5, H_N: -.5, U_N: -.5}, None),
        ("interaction: curriculum effect with resets - without", {H_R: 1, U_R: -1, H_N: -1, U_N: 1}, None),
    ]
    rows = []
    for name, weights, pair in effects:
        est, lo, hi = contrast(weights)
        row: dict = {"effect": name, "estimate_pts": est, "ci_lo": lo, "ci_hi": hi,
                     "n": " / ".join(str(len(cells[k])) for k in weights)}
        if pair is not None and len(pair[0]) and len(pair[1]):
            p = stats.permutation_test(*pair)
            row["p_permutation"] = f"{p.p_value:.4f} ({'exact' if p.exact else 'Monte Carlo'})"
        else:
            row["p_permutation"] = "" if pair is None else "n/a"
        row["complete"] = complete
        row["min_seeds"] = min(len(v) for v in cells.values())
        rows.append(row)
    return pd.DataFrame(rows)


# ----------------------------------------------------------------------------- the 8x8 screen
def template_screen(df: pd.DataFrame, plan: StudyPlan, n_boot: int = stats.N_BOOT) -> pd.DataFrame:
    """The 8x8 screen of the template variants (:data:`~hsp_lib.rl.study.plan.TEMPLATE_VARIANTS`): per
    variant, algorithm and measure (greedy success; mean training success over the paper's blocks), the
    variant's cell minus the reference cell (the 8x8 stage's runs of the profile's reading), in points, with
    its bootstrap interval and permutation p-value.

    The rule (the plan's ``screen_margin``, fixed before any screen run was trained): a variant is ruled out
    when both measures' intervals lie within +-margin for both algorithms; otherwise, and always for
    :data:`~hsp_lib.rl.study.plan.ALWAYS_CARRIED`, it is ``carried`` to 16x16. ``screened``: both cells of
    the row have ``plan.screen_seeds`` finished runs (until then ``carried`` is provisional)."""
    rows = []
    df = df.assign(train_mean_pct=train_mean(df)) if len(df) else df
    for key in TEMPLATE_VARIANTS:
        for algo in ("dqn", "hsp-dqn"):
            var, ref = _cell(df, SCREEN_STAGE, algo, key), _cell(df, "8x8", algo, "")
            for measure in ("success_pct", "train_mean_pct"):
                x, y = _values(var, measure), _values(ref, measure)
                c = _compare(x, y, n_boot)
                within = bool(np.isfinite(c["ci_lo"]) and -plan.screen_margin <= c["ci_lo"] and c["ci_hi"] <= plan.screen_margin)
                rows.append({"variant": key, "algorithm": algo, "measure": measure, "n_variant": len(x), "n_reference": len(y),
                             "mean_variant": float(x.mean()) if len(x) else np.nan,
                             "mean_reference": float(y.mean()) if len(y) else np.nan, **c, "within_margin": within,
                             "screened": len(x) >= plan.screen_seeds and len(y) >= plan.screen_seeds})
    cols = ["variant", "algorithm", "measure", "n_variant", "n_reference", "mean_variant", "mean_reference",
            "difference_pts", "ci_lo", "ci_hi", "p_permutation", "exact", "within_margin", "screened", "carried"]
    if not rows:
        return pd.DataFrame(columns=cols)
    out = pd.DataFrame(rows)
    ruled_out = out.groupby("variant").within_margin.transform("all")
    out["carried"] = (~ruled_out) | out.variant.isin(ALWAYS_CARRIED)
    out = out[cols]
    out.attrs["margin"] = plan.screen_margin
    return out


# ----------------------------------------------------------------------------- the resets under both epsilon readings
RESETS_CELLS = {PROFILE_READING: FACTORIAL_STAGE, BASELINE_READING: RESETS_A_STAGE}
"""Per reading, the stage of its cell "DQN with the paper schedule's epsilon resets" (``eps_resets=schedule``)."""


def resets_by_reading(df: pd.DataFrame, value: str = "success_pct", n_boot: int = stats.N_BOOT) -> pd.DataFrame:
    """Under each epsilon reading (:data:`RESETS_CELLS`: the profile's, per-update decay, and the baseline (a),
    per-episode decay), in points of ``value``: what HSP's epsilon resets do for DQN (DQN with resets minus
    DQN) and the paper's comparison once DQN has them too (HSP-DQN minus DQN with resets), each with its
    bootstrap interval, two-sided permutation p-value and both cells' per-seed values. A missing cell gives
    no row."""
    rows = []
    for reading, stage in RESETS_CELLS.items():
        dqn = _values(_cell(df, "16x16", "dqn", "", reading), value)
        resets = _values(_cell(df, stage, "dqn", "eps_resets=schedule", reading), value)
        hsp = _values(_cell(df, "16x16", "hsp-dqn", "", reading), value)
        for comparison, x, y in (("dqn with resets - dqn", resets, dqn), ("hsp-dqn - dqn with resets", hsp, resets)):
            if len(x) and len(y):
                rows.append({"reading": reading, "comparison": comparison, "n": f"{len(x)} / {len(y)}",
                             **_compare(x, y, n_boot), "per_seed_first": _per_seed(x), "per_seed_second": _per_seed(y)})
    cols = ["reading", "comparison", "n", "difference_pts", "ci_lo", "ci_hi", "p_permutation", "exact",
            "per_seed_first", "per_seed_second"]
    return pd.DataFrame(rows, columns=cols)


# ----------------------------------------------------------------------------- variants against references
def variant_comparisons(df: pd.DataFrame, stage: str, reference_stage: str, n_boot: int = stats.N_BOOT) -> pd.DataFrame:
    """Per variant of ``stage`` and algorithm: greedy success of the variant's cell minus its reference cell
    (``reference_stage``'s runs of the profile's reading), with both cells' per-seed values; and per variant
    with both algorithms, HSP-DQN minus DQN under the variant (does the paper's claim hold under it?)."""
    rows = []
    sub = df[df.stage == stage] if len(df) else df
    variants = [v for v in VARIANTS if len(sub) and (sub["variant"] == v).any()]
    for key in variants:
        for algo in ("dqn", "hsp-dqn"):
            x, y = _values(_cell(df, stage, algo, key), "success_pct"), _values(_cell(df, reference_stage, algo, ""), "success_pct")
            if len(x):
                rows.append({"variant": key, "comparison": f"{algo}: variant - reference", "n": f"{len(x)} / {len(y)}",
                             **_compare(x, y, n_boot), "per_seed_variant": _per_seed(x), "per_seed_reference": _per_seed(y)})
        x, y = _values(_cell(df, stage, "hsp-dqn", key), "success_pct"), _values(_cell(df, stage, "dqn", key), "success_pct")
        if len(x) and len(y):
            rows.append({"variant": key, "comparison": "hsp-dqn - dqn under the variant", "n": f"{len(x)} / {len(y)}",
                         **_compare(x, y, n_boot), "per_seed_variant": _per_seed(x), "per_seed_reference": _per_seed(y)})
    cols = ["variant", "comparison", "n", "difference_pts", "ci_lo", "ci_hi", "p_permutation", "exact",
            "per_seed_variant", "per_seed_reference"]
    return pd.DataFrame(rows, columns=cols)
