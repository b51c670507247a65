"""The study's results and statistics: the runs frame (:func:`collect`), learning curves, cell tables,
distances to the paper's curves, the 16x16 choice rule (:func:`choose_readings_16`), the comparisons
with the paper's tables and the compute tables."""
from __future__ import annotations

import json
from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ...kit import stats
from .. import evaluation as ev
from ..agent import DQNConfig
from ..rundir import split_runs
from ..training import read_qvalues
from .plan import BASELINE_READING, PROFILE_READING, StudyError, StudyPlan, variant_of


# ----------------------------------------------------------------------------- results of the runs
def plain(df: pd.DataFrame) -> pd.DataFrame:
    """The runs of readings unchanged (no variant): what the reading-level tables compare; variants are
    compared with their reference cells by :mod:`~hsp_lib.rl.study.variants`."""
    return df[df["variant"] == ""] if "variant" in df.columns else df


def mean_ratio(rollout: pd.DataFrame) -> float:
    """Mean over the solved starts of steps / optimal steps (nan if none solved)."""
    ok = rollout["success"]
    return float((rollout.loc[ok, "steps"] / rollout.loc[ok, "optimal"]).mean()) if ok.any() else float("nan")


RUN_COLUMNS = ["run", "stage", "reading", "variant", "size", "algorithm", "seed", "episodes", "success_pct", "succeeded",
               "starts", "ratio_total", "ratio_mean", "train_steps", "wall_s", "population", "train_success_last1000_pct"]
"""The columns of :func:`collect` besides the per-block ones (an empty frame has these)."""


def collect(runs: Mapping[str, DQNConfig], root: str | Path) -> pd.DataFrame:
    """One row per finished run: its cell, greedy results from every start, training cost, and its
    per-block training success (columns ``block <a-b>``, percent, the paper's blocks) and steps (columns
    ``steps <a-b>``, the block's total environment steps)."""
    root = Path(root)
    finished, _ = split_runs(runs, root)
    rows = []
    for name in finished:
        cfg, d = runs[name], root / name
        stage, reading = name.split("/")[:2]
        summary = json.loads((d / "summary.json").read_text())
        q = read_qvalues(d / "qvalues.csv.gz", cfg.size)
        roll = ev.evaluate_table(q.argmax(1), cfg.size, cfg.max_steps)
        log = pd.read_csv(d / "log.csv.gz")
        ratio = ev.over_optimal(roll)
        row: dict[str, Any] = {
            "run": name, "stage": stage, "reading": reading, "variant": variant_of(name), "size": cfg.size,
            "algorithm": cfg.algorithm,
            "seed": cfg.seed, "episodes": int(summary["episodes"]),
            "success_pct": 100 * float(roll.success.mean()), "succeeded": int(roll.success.sum()),
            "starts": len(roll),
            "ratio_total": ratio, "ratio_mean": mean_ratio(roll),
            "train_steps": int(summary["env_steps"]), "wall_s": float(summary["wall_s"]),
            "population": int(summary.get("population", 1)),
            "train_success_last1000_pct": 100 * float(log.success.iloc[-1000:].mean()),
        }
        for _, b in ev.block_table(log).iterrows():
            row[f"block {b['episodes']}"] = float(b["success_rate_pct"])
            row[f"steps {b['episodes']}"] = int(b["total_steps"])
        rows.append(row)
    return pd.DataFrame(rows, columns=None if rows else RUN_COLUMNS)


def learning_curves(runs: Mapping[str, DQNConfig], root: str | Path, window: int = 100,
                    every: int = 10) -> pd.DataFrame:
    """Long frame: stage, reading, algorithm, seed, episode, success (``window``-episode rolling, percent),
    one row every ``every`` episodes."""
    root = Path(root)
    finished, _ = split_runs(runs, root)
    parts = []
    for name in finished:
        cfg = runs[name]
        stage, reading = name.split("/")[:2]
        log = pd.read_csv(root / name / "log.csv.gz", usecols=["episode", "success"])
        roll = 100 * log.success.astype(float).rolling(window, min_periods=1).mean()
        keep = (log.episode % every == 0) | (log.episode == log.episode.max())
        parts.append(pd.DataFrame({"stage": stage, "reading": reading, "algorithm": cfg.algorithm, "seed": cfg.seed,
                                   "episode": log.episode[keep].to_numpy(), "success": roll[keep].to_numpy()}))
    cols = ["stage", "reading", "algorithm", "seed", "episode", "success"]
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=cols)


# ----------------------------------------------------------------------------- statistics
CELL = ["stage", "reading", "algorithm"]
CELL_VALUES = ("success_pct", "ratio_total", "ratio_mean", "train_steps", "wall_s", "train_success_last1000_pct")


def cell_table(df: pd.DataFrame, values: Iterable[str] = CELL_VALUES, n_boot: int = stats.N_BOOT) -> pd.DataFrame:
    """Per cell (stage, reading, algorithm) and value: n seeds, mean with its 95% bootstrap interval over
    seeds, median, min, max and the per-seed values."""
    df = plain(df)
    parts = []
    for value in values:
        sub = df.dropna(subset=[value])
        if sub.empty:
            continue
        t = stats.summarize_cells(sub, value, CELL, n_boot=n_boot)
        t.insert(3, "value", value)
        parts.append(t)
    return pd.concat(parts, ignore_index=True)


def block_columns(df: pd.DataFrame) -> list[str]:
    return [c for c in df.columns if c.startswith("block ")]


def paper_curve(size: int, algorithm: str, episodes: int | None = None) -> pd.Series:
    """The paper's per-block training success (Tables 1, 2) with ``block <a-b>`` labels, cut to ``episodes``."""
    ref = ev.paper_block_curve(size, algorithm)
    ref.index = [f"block {b}" for b in ref.index]
    if episodes is not None:
        ref = ref[[int(b.split("-")[1]) <= episodes for b in ref.index]]
    return ref


def paper_algorithms(size: int) -> list[str]:
    """The algorithms the paper's training tables give for this grid size."""
    key = {8: "table1_8x8", 16: "table2_16x16"}[size]
    return sorted(json.loads(ev.PAPER_RESULTS.read_text())[key])



def paper_greedy(size: int, algorithm: str) -> float:
    """The paper's greedy success from all start states (Table 9, 16x16 only), in percent; nan where the
    paper gives none (8x8, the success-gated variant)."""
    table = json.loads(ev.PAPER_RESULTS.read_text())["table9_16x16"] if size == 16 else {}
    return float(table[algorithm]["success_rate_pct"]) if algorithm in table else float("nan")


def greedy_vs_paper(cells: pd.DataFrame) -> pd.DataFrame:
    """The greedy-success rows of a :func:`cell_table` (``value == "success_pct"``, or a table without that
    column) with the paper's value beside each (``paper_pct``, Table 9) and ``paper_in_ci``: whether the
    paper's number lies inside the kit's 95% interval over seeds (empty where the paper gives none;
    ``one seed`` while a cell has a single finished seed: no interval to lie inside yet).

    A complement to :func:`distance_table`: the distance compares training curves, and a reading whose
    agent never learns can sit closer to a slowly learning paper curve than one that learns too fast;
    the greedy success the paper reports for that agent then tells them apart."""
    t = cells[cells.value == "success_pct"].drop(columns="value") if "value" in cells else cells.copy()
    sizes = t.stage.map(lambda s: int(str(s).split("x")[0]))
    paper = [paper_greedy(n, str(a)) for n, a in zip(sizes, t.algorithm)]
    t = t.assign(paper_pct=paper)
    inside = (t.paper_pct >= t.ci_lo) & (t.paper_pct <= t.ci_hi)
    words = inside.map({True: "yes", False: "no"}).where(t.n >= 2, "one seed")
    return t.assign(paper_in_ci=words.where(t.paper_pct.notna(), ""))


def paper_curve_groups(df: pd.DataFrame, curve: Callable[[pd.DataFrame, str, int, int], tuple[pd.DataFrame, pd.Series] | None]
                       ) -> Iterator[tuple[str, str, int, int, dict[str, pd.DataFrame], dict[str, pd.Series]]]:
    """Per stage and reading with finished runs of both of the paper's algorithms: ``(stage, reading, size,
    episodes, curves, refs)``, where ``curve(runs of one algorithm, algorithm, size, episodes)`` gives that
    algorithm's per-seed curves (one row per seed) and the paper's reference, or None where there is none.
    A reading with runs of only one algorithm is left out (a distance over one algorithm is not comparable
    with one over both)."""
    for (stage, reading), g in plain(df).groupby(["stage", "reading"], sort=False):
        size, episodes = int(g["size"].iloc[0]), int(g["episodes"].iloc[0])
        curves, refs = {}, {}
        for algo in paper_algorithms(size):
            a = g[g.algorithm == algo]
            picked = None if a.empty else curve(a, algo, size, episodes)
            if picked is not None:
                curves[algo], refs[algo] = picked
        if set(curves) == set(paper_algorithms(size)):
            yield str(stage), str(reading), size, episodes, curves, refs


def distance_table(df: pd.DataFrame, n_boot: int = stats.N_BOOT) -> pd.DataFrame:
    """Per stage and reading: mean absolute difference (points) between the kit's per-block training
    success and the paper's (Tables 1, 2), over the blocks the stage trains and both of the paper's
    algorithms, with its 95% stratified bootstrap interval over seeds (algorithms as strata).

    A reading gets a row only when both of the paper's algorithms have finished runs (a distance over
    one algorithm is not comparable with one over both); while a study is under way, a reading whose
    runs of one algorithm are still open is left out until they finish.

    ``floor_pts``: how far two kit runs of the reading lie apart (:func:`~hsp_lib.kit.stats.seed_to_seed_distance`,
    the same blocks and algorithms). The paper's tables are one run each; were that run one more draw of
    the reading, its expected distance would be the floor, so ``distance_pts`` near ``floor_pts`` is as close
    as one reference run allows, and well above it means the reading's curves differ from the paper's."""
    def success(g: pd.DataFrame, algo: str, size: int, episodes: int) -> tuple[pd.DataFrame, pd.Series] | None:
        ref = paper_curve(size, algo, episodes)
        return None if ref.empty else (g[list(ref.index)].reset_index(drop=True), ref)  # empty: runs too short

    rows = []
    for stage, reading, size, episodes, curves, refs in paper_curve_groups(df, success):
        cd = stats.curve_distance(curves, refs, n_boot=n_boot)
        row = {"stage": stage, "reading": reading, "size": size, "episodes": episodes,
               "blocks": ", ".join(b.removeprefix("block ") for b in next(iter(refs.values())).index),
               "distance_pts": cd.distance.estimate, "ci_lo": cd.distance.lo, "ci_hi": cd.distance.hi,
               "floor_pts": stats.seed_to_seed_distance(curves),
               "seeds": {k: len(v) for k, v in cd.per_seed.items()}}
        for group, per in cd.per_seed.items():
            row[f"distance_{group}"] = float(np.mean(per))
        rows.append(row)
    return pd.DataFrame(rows, columns=None if rows else ["stage", "reading", "size", "episodes", "blocks",
                                                          "distance_pts", "ci_lo", "ci_hi", "floor_pts", "seeds"])


def ordering_table(df: pd.DataFrame, better: str = "hsp-dqn", baseline: str = "dqn",
                   n_boot: int = stats.N_BOOT) -> pd.DataFrame:
    """Per stage and reading: greedy success of ``better`` minus ``baseline`` (points) with its bootstrap
    interval, the probability of improvement (share of seed pairs where ``better`` beats ``baseline``)
    with its interval, and whether the paper's ordering (Table 9: HSP-DQN above DQN) holds: ``yes`` when
    the difference's interval lies above 0, ``no`` when it lies below, ``undecided`` otherwise."""
    df = plain(df)
    rows = []
    for (stage, reading), g in df.groupby(["stage", "reading"], sort=False):
        x = g[g.algorithm == better].success_pct.to_numpy()
        y = g[g.algorithm == baseline].success_pct.to_numpy()
        if len(x) == 0 or len(y) == 0:
            continue
        d = stats.difference(x, y, n_boot=n_boot)
        p = stats.probability_of_improvement(x, y, n_boot=n_boot)
        holds = "yes" if d.lo > 0 else "no" if d.hi < 0 else "undecided"
        rows.append({"stage": stage, "reading": reading, "comparison": f"{better} - {baseline}",
                     "n_better": len(x), "n_baseline": len(y),
                     "mean_better": float(x.mean()), "mean_baseline": float(y.mean()),
                     "difference_pts": d.estimate, "ci_lo": d.lo, "ci_hi": d.hi,
                     "p_improvement": p.estimate, "p_lo": p.lo, "p_hi": p.hi, "ordering_holds": holds})
    return pd.DataFrame(rows)


def choose_readings_16(distances: pd.DataFrame, plan: StudyPlan, n_boot: int = stats.N_BOOT,
                       per_seed: pd.DataFrame | None = None) -> tuple[list[str], pd.DataFrame]:
    """The readings the 8x8 stages cannot rule out, and the table of the decision.

    A reading is *ruled out* when its distance to the paper's 8x8 curves exceeds the closest reading's by
    more than a margin, with the difference's 95% bootstrap interval above the margin (compared within a
    stage: the short stage compares the literal reading with its partner on the same blocks). The margin
    is ``plan.rule_out_margin_floors`` times the closest reading's seed-to-seed floor (``floor_pts``): two
    readings whose distances differ by less than two runs of one reading differ are not told apart by a
    one-run table. The baseline reading (a) is always kept; if fewer than ``plan.min_readings_16`` remain,
    the closest ruled-out ones are added back. The literal Keras reading is never trained on 16x16 (it
    would cost about 25x): if it is not ruled out, its batched partner stands in for it, and the table
    says so. The readings come back closest first, then those kept for another reason (the partner, the
    baseline, the added-back ones): the order the 16x16 stage trains them in.
    ``per_seed``: the runs frame (:func:`collect`), for the per-seed distances.
    """
    if per_seed is None:
        raise ValueError("choose_readings_16 needs the runs frame (per_seed=collect(...)) for per-seed distances")
    rows = []
    for stage in ("8x8", "8x8-short"):
        dist = distances[distances.stage == stage]
        if dist.empty:
            continue
        seeds = {r: _seed_distances(per_seed[(per_seed.stage == stage) & (per_seed.reading == r)]) for r in dist.reading}
        best = dist.sort_values("distance_pts").reading.iloc[0]
        floor = float(dist[dist.reading == best].floor_pts.iloc[0]) if "floor_pts" in dist else float("nan")
        margin = plan.rule_out_margin_floors * floor if np.isfinite(floor) else 0.0  # no floor (one seed): no margin
        for r in dist.reading:
            d = stats.difference(seeds[r], seeds[best], n_boot=n_boot)
            rows.append({"stage": stage, "reading": r, "distance_pts": float(dist[dist.reading == r].distance_pts.iloc[0]),
                         "closest": best, "minus_closest_pts": d.estimate, "ci_lo": d.lo, "ci_hi": d.hi,
                         "margin_pts": margin, "ruled_out": bool(r != best and d.lo > margin)})
    table = pd.DataFrame(rows)
    if table.empty:
        raise StudyError("no 8x8 results to choose the 16x16 readings from")
    full = table[table.stage == "8x8"].sort_values("distance_pts")
    keep = [r for r in full.reading if not bool(full[full.reading == r].ruled_out.iloc[0])]
    short = table[table.stage == "8x8-short"]
    notes = {}
    if plan.literal_reading and plan.literal_reading in set(short.reading):
        lit = short[short.reading == plan.literal_reading].iloc[0]
        if not lit.ruled_out and plan.literal_partner not in keep:
            keep.append(plan.literal_partner)
            notes[plan.literal_partner] = f"stands in for {plan.literal_reading} (not ruled out on the short budget)"
    if BASELINE_READING not in keep:
        keep.append(BASELINE_READING)
        notes[BASELINE_READING] = "the baseline (the kit's paper profile before the study): always kept"
    for r in full.reading:
        if len(keep) >= plan.min_readings_16:
            break
        if r not in keep:
            keep.append(r)
            notes[r] = f"added back to reach {plan.min_readings_16} readings (the closest ruled-out one)"
    table["on_16x16"] = [r in keep and s == "8x8" or (s == "8x8-short" and r in keep) for s, r in zip(table.stage, table.reading)]
    table["note"] = [notes.get(r, "") for r in table.reading]
    return keep, table


def _seed_distances(g: pd.DataFrame) -> dict[str, np.ndarray]:
    """Per paper algorithm: each seed's mean |kit block - paper block| (points) over the run's blocks."""
    out = {}
    size, episodes = int(g["size"].iloc[0]), int(g["episodes"].iloc[0])
    for algo in paper_algorithms(size):
        a = g[g.algorithm == algo]
        ref = paper_curve(size, algo, episodes)
        if a.empty or ref.empty:
            continue
        out[algo] = np.abs(a[list(ref.index)].to_numpy(float) - ref.to_numpy(float)).mean(axis=1)
    return out


def seeds_needed_16(df: pd.DataFrame, plan: StudyPlan, n_boot: int = stats.N_BOOT) -> dict[tuple[str, str], int]:
    """Per 16x16 ``(reading, algorithm)``: ``plan.seeds_16_max`` where the mean greedy success's 95%
    interval over the first ``plan.seeds_16`` seeds is wider than +-``plan.ci_halfwidth_16`` points,
    else ``plan.seeds_16``. Cells without ``seeds_16`` finished seeds yet keep ``seeds_16``. The cells of
    the profile's reading get at least ``plan.profile_seeds_16`` (the cells the verdict rests on)."""
    out: dict[tuple[str, str], int] = {(PROFILE_READING, a): n for a, n in dict(plan.profile_seeds_16).items()}
    if df.empty:  # no finished 16x16 run yet: every other cell keeps seeds_16
        return out
    sub = plain(df[df.stage == "16x16"])
    for (reading, algo), g in sub.groupby(["reading", "algorithm"]):
        first = g[g.seed < plan.seeds_16].success_pct.to_numpy()
        if len(first) < plan.seeds_16:
            out[(reading, algo)] = max(plan.seeds_16, out.get((reading, algo), 0))
            continue
        ci = stats.bootstrap_interval(first, n_boot=n_boot)
        n = plan.seeds_16_max if (ci.hi - ci.lo) / 2 > plan.ci_halfwidth_16 else plan.seeds_16
        out[(reading, algo)] = max(n, out.get((reading, algo), 0))
    return out


def worst_run(df: pd.DataFrame, stage: str, reading: str, algorithm: str) -> pd.Series | None:
    """The run of a cell with the lowest greedy success (None if the cell has no finished run)."""
    g = df[(df.stage == stage) & (df.reading == reading) & (df.algorithm == algorithm)]
    return None if g.empty else g.sort_values(["success_pct", "seed"]).iloc[0]


def literal_comparison(df: pd.DataFrame, distances: pd.DataFrame, plan: StudyPlan,
                       n_boot: int = stats.N_BOOT) -> dict[str, Any] | None:
    """The short stage's question: does the batched partner stand in for the literal Keras template?

    On the short budget, both readings' distances to the paper's Table 1 blocks, the literal minus the
    partner with its 95% interval over seeds (stratified by algorithm), and the margin of the 16x16
    choice rule (``plan.rule_out_margin_floors`` times the closer reading's floor). ``outcome``:
    ``"ruled out"`` when the literal is further than the partner by more than the margin, ``"partner
    further"`` when the partner is further by more than the margin (a poor stand-in), ``"within margin"``
    otherwise. None until both readings have finished runs of both algorithms."""
    lit, par = plan.literal_reading, plan.literal_partner
    dist = distances[distances.stage == "8x8-short"] if not distances.empty else distances
    if not lit or dist.empty or {lit, par} - set(dist.reading):
        return None
    sub = df[df.stage == "8x8-short"]
    d = stats.difference(_seed_distances(sub[sub.reading == lit]), _seed_distances(sub[sub.reading == par]),
                         n_boot=n_boot)
    rows = dist.set_index("reading")
    closer = lit if rows.loc[lit, "distance_pts"] <= rows.loc[par, "distance_pts"] else par
    floor = float(rows.loc[closer, "floor_pts"])
    margin = plan.rule_out_margin_floors * floor if np.isfinite(floor) else 0.0
    outcome = "ruled out" if d.lo > margin else "partner further" if d.hi < -margin else "within margin"
    return {"literal": lit, "partner": par, "episodes": int(sub.episodes.iloc[0]),
            "n_literal": int((sub.reading == lit).sum()), "n_partner": int((sub.reading == par).sum()),
            "distance_literal": float(rows.loc[lit, "distance_pts"]), "distance_partner": float(rows.loc[par, "distance_pts"]),
            "difference_pts": d.estimate, "ci_lo": d.lo, "ci_hi": d.hi, "margin_pts": margin, "outcome": outcome}


def overall_distance(distances: pd.DataFrame) -> pd.DataFrame:
    """Per reading with distances on both sizes: the mean of its 8x8 and 16x16 distances to the paper
    (Tables 1 and 2 weigh the same), closest first. The interval averages the two intervals' ends: the
    interval of the mean if the two were fully correlated, so it is wider than needed for two
    independently seeded stages (conservative)."""
    if distances.empty:
        return pd.DataFrame(columns=["reading", "distance_8x8", "distance_16x16", "distance_pts", "ci_lo", "ci_hi"])
    d8 = distances[distances.stage == "8x8"].set_index("reading")
    d16 = distances[distances.stage == "16x16"].set_index("reading")
    rows = [{"reading": r, "distance_8x8": float(d8.loc[r, "distance_pts"]), "distance_16x16": float(d16.loc[r, "distance_pts"]),
             "distance_pts": (float(d8.loc[r, "distance_pts"]) + float(d16.loc[r, "distance_pts"])) / 2,
             "ci_lo": (float(d8.loc[r, "ci_lo"]) + float(d16.loc[r, "ci_lo"])) / 2,
             "ci_hi": (float(d8.loc[r, "ci_hi"]) + float(d16.loc[r, "ci_hi"])) / 2}
            for r in d16.index if r in d8.index]
    out = pd.DataFrame(rows, columns=["reading", "distance_8x8", "distance_16x16", "distance_pts", "ci_lo", "ci_hi"])
    return out.sort_values("distance_pts", kind="stable").reset_index(drop=True)


def closest_reading(distances: pd.DataFrame, stage: str) -> str | None:
    d = distances[distances.stage == stage]
    return None if d.empty else str(d.sort_values("distance_pts").reading.iloc[0])



def run_costs(runs: Mapping[str, DQNConfig], root: str | Path) -> pd.DataFrame:
    """One row per finished run of ``runs`` from its ``summary.json`` alone (cheap: no evaluation): stage,
    reading, variant, algorithm, size, training steps, wall seconds and population."""
    finished, _ = split_runs(runs, root)
    rows = []
    for name in finished:
        summary = json.loads((Path(root) / name / "summary.json").read_text())
        stage, reading = name.split("/")[:2]
        rows.append({"run": name, "stage": stage, "reading": reading, "variant": variant_of(name),
                     "algorithm": runs[name].algorithm, "size": runs[name].size, "train_steps": int(summary["env_steps"]),
                     "wall_s": float(summary["wall_s"]), "population": int(summary.get("population", 1))})
    return pd.DataFrame(rows, columns=["run", "stage", "reading", "variant", "algorithm", "size", "train_steps", "wall_s",
                                       "population"])


def status_table(runs: Mapping[str, DQNConfig], root: str | Path,
                 reference: Mapping[str, DQNConfig] | None = None) -> pd.DataFrame:
    """Per stage, reading, variant and algorithm of ``runs``: finished and open runs, and the compute of
    each (:func:`cost_table`: one worker's hours, the open ones projected from finished runs of the cell, or
    where none has finished from the finished runs of ``reference`` of the same size, reading and algorithm)."""
    _, todo = split_runs(runs, root)
    df = run_costs(runs, root)
    ref = run_costs(reference, root) if reference else None
    return cost_table(df, {n: runs[n] for n in todo}, ref).round(2)


WORKER_COUNTS = (1, 2, 4, 8, 16)
"""The worker counts :func:`status_totals` projects the open runs' wall time for."""


def status_totals(table: pd.DataFrame, workers: Iterable[int] = WORKER_COUNTS) -> str:
    """Lines under :func:`status_table`: finished runs and their compute, open runs with their projected
    compute (and how many have no estimate yet), then the open runs' wall time on N workers: at least the
    projected CPU-hours over N and at least the longest single run (one run never spreads over workers)."""
    finished = int(table["finished"].sum()) if "finished" in table else 0
    done_h = float(table["cpu_h_finished"].sum()) if "cpu_h_finished" in table else 0.0
    opened = int(table["open"].sum()) if "open" in table else 0
    known = table["cpu_min_per_run"].notna() if "cpu_min_per_run" in table else pd.Series(False, index=table.index)
    n_known, n_unknown = int(table.loc[known, "open"].sum()), int(table.loc[~known, "open"].sum())
    open_h = float(table.loc[known, "cpu_h_open_projected"].sum()) if n_known else 0.0
    line = f"total: {finished} runs finished ({done_h:.1f} CPU-h), {opened} open"
    if n_known:
        line += f": {n_known} projected at {open_h:.1f} CPU-h"
    if n_unknown:
        line += f"{',' if n_known else ':'} {n_unknown} without an estimate (no finished run of their cell or its reference)"
    if n_known:
        longest = float(table.loc[known & (table["open"] > 0), "cpu_min_per_run"].max()) / 60
        walls = ", ".join(f"{n}: {max(open_h / n, longest):.1f} h" for n in workers)
        line += (f"\nopen runs' wall time on N workers (one run per worker, each as fast as one worker alone; "
                 f"two trainings on two cores run at about half speed each): {walls}")
    return line


def blocks_vs_paper(df: pd.DataFrame, stage: str, n_boot: int = stats.N_BOOT) -> pd.DataFrame:
    """Per reading, algorithm and episode block of a stage: the kit's training success (mean over seeds
    with its 95% bootstrap interval, and the seeds' range) beside the paper's (Tables 1, 2)."""
    df = plain(df)
    sub = df[df.stage == stage]
    rows = []
    for (reading, algo), g in sub.groupby(["reading", "algorithm"], sort=False):
        size = int(g["size"].iloc[0])
        ref = paper_curve(size, str(algo)) if str(algo) in paper_algorithms(size) else None
        for col in block_columns(g):
            v = g[col].dropna().to_numpy(float)
            if len(v) == 0:
                continue
            ci = stats.bootstrap_interval(v, n_boot=n_boot)
            rows.append({"reading": reading, "algorithm": algo, "episodes": col.removeprefix("block "), "n": len(v),
                         "kit_mean_pct": ci.estimate, "ci_lo": ci.lo, "ci_hi": ci.hi,
                         "kit_min_pct": float(v.min()), "kit_max_pct": float(v.max()),
                         "paper_pct": float(ref[col]) if ref is not None and col in ref.index else float("nan")})
    return pd.DataFrame(rows)


def cost_table(df: pd.DataFrame, open_runs: Mapping[str, DQNConfig] | None = None,
               reference: pd.DataFrame | None = None) -> pd.DataFrame:
    """Per stage, reading, variant and algorithm: finished runs, their training steps and compute (seconds of
    one worker per run: a population's wall time over its size), and the projected compute of the open
    ones: the finished runs' mean per run of the same cell, or where none has finished the mean of
    ``reference``'s runs of the same size, reading and algorithm (``estimated_from`` says which; nan where
    neither has one)."""
    def cpu(frame: pd.DataFrame) -> pd.DataFrame:
        frame = frame if "variant" in frame.columns else frame.assign(variant="")
        return frame.assign(cpu_s=frame.wall_s / frame.population.clip(lower=1))

    d = cpu(df)
    ref = cpu(reference) if reference is not None and len(reference) else None
    rows = []
    opened: dict[tuple[str, str, str, str], int] = {}
    sizes: dict[tuple[str, str, str, str], int] = {}
    for name, cfg in (open_runs or {}).items():
        stage, reading = name.split("/")[:2]
        key = (stage, reading, variant_of(name), cfg.algorithm)
        opened[key] = opened.get(key, 0) + 1
        sizes[key] = cfg.size
    keys = sorted({(s, r, v, a) for s, r, v, a in zip(d.stage, d.reading, d.variant, d.algorithm)} | set(opened))
    for stage, reading, variant, algo in keys:
        g = d[(d.stage == stage) & (d.reading == reading) & (d.variant == variant) & (d.algorithm == algo)]
        source = "this cell" if len(g) else ""
        per = float(g.cpu_s.mean()) if len(g) else float("nan")
        if not len(g) and ref is not None:
            size = sizes.get((stage, reading, variant, algo))
            r = ref[(ref["size"] == size) & (ref.reading == reading) & (ref.algorithm == algo) & (ref.variant == "")]
            if len(r):
                per, source = float(r.cpu_s.mean()), f"{len(r)} runs of {r.stage.iloc[0]}/{reading}/{algo}"
        n_open = opened.get((stage, reading, variant, algo), 0)
        rows.append({"stage": stage, "reading": reading, "variant": variant or "-", "algorithm": algo,
                     "finished": len(g), "open": n_open,
                     "mean_train_steps": float(g.train_steps.mean()) if len(g) else float("nan"),
                     "cpu_min_per_run": per / 60, "cpu_h_finished": float(g.cpu_s.sum()) / 3600,
                     "cpu_h_open_projected": n_open * per / 3600 if n_open else 0.0, "estimated_from": source})
    return pd.DataFrame(rows, columns=["stage", "reading", "variant", "algorithm", "finished", "open", "mean_train_steps",
                                       "cpu_min_per_run", "cpu_h_finished", "cpu_h_open_projected", "estimated_from"])
