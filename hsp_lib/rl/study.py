"""The open-choice study (notebook 08): which reading of the paper's open training choices reproduces
its curves, and does its central claim (HSP-DQN above DQN on 16x16, Table 9) hold under it?

The paper leaves open how the minibatch's errors make an update, whether a target network is used and
the discount factor (see the *open* fields of :class:`~hsp_lib.rl.agent.DQNConfig`). A **reading** is
one set of values for those fields (:data:`READINGS`, each with the argument for it). The study trains
every reading x algorithm x seed through the Ray sweep (:mod:`hsp_lib.rl.sweep`), in three stages:

``8x8``       every 8x8 reading x {DQN, HSP-DQN} x ``seeds_8`` seeds, the paper's 3000 episodes;
``8x8-short`` the literal Keras reading (64 single-sample fits per step, about 25x the cost of the
              others) and its batched counterpart on the same budget: ``literal_episodes`` episodes
              and ``literal_seeds`` seeds each (a run over the first 1000 episodes is the exact prefix of
              a 3000-episode run: epsilon decays per episode or update and every random stream is the run's own);
``16x16``     the readings the 8x8 stages cannot rule out (:func:`choose_readings_16`, always the baseline
              (a)) x {DQN, HSP-DQN, HSP-gated} x ``seeds_16`` seeds, 8000 episodes; a cell whose
              95% interval is wider than +-``ci_halfwidth_16`` points gets ``seeds_16_max`` seeds.

Run folders: ``<root>/<stage>/<reading>/<size>x<size>/<algorithm>/seed<k>/`` as the trainer writes them.
What a finished run commits is small: ``config.json``, ``summary.json``, ``log.csv.gz`` and
``qvalues.csv.gz`` (the Q-values of every start state, which is all a greedy evaluation needs); the
weights and checkpoints stay on the machine that trained them (git-ignored). A run counts as finished
only when :mod:`~hsp_lib.rl.rundir` says so (today's training semantics): a run trained under other
semantics is refused with a clear error (:class:`~hsp_lib.rl.rundir.StaleRunError`), never silently mixed in. Everything resumes: finished runs are skipped, unfinished ones continue from their
checkpoints (the sweep's resume), so the study can be stopped and started again at any time.
"""
from __future__ import annotations

import argparse
import json
import sys
import textwrap
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..kit import stats
from . import evaluation as ev
from .agent import DQNConfig
from .rundir import FINISHED_FILES, StaleRunError, config_run_name, run_state, split_runs
from .training import read_qvalues


@dataclass(frozen=True)
class Reading:
    """One reading of the paper's open training choices."""

    key: str
    """Short label used in run folders and tables (``a`` .. ``e``, as in the study's issue)."""
    name: str
    """What the reading is, in a few words."""
    fields: Mapping[str, Any]
    """The :class:`DQNConfig` values that make the reading (every other field keeps the paper's value)."""
    argument: str
    """Why a careful reader of the paper could pick it."""


READINGS: dict[str, Reading] = {r.key: r for r in [
    Reading("a", "Keras template, epsilon decayed per episode (summed loss, no target network, gamma 0.95)",
            {"loss_reduction": "sum", "target_update": 0, "gamma": 0.95},
            "The kit's paper profile until the study (the issue's baseline, always trained on 16x16). The "
            "paper's Table 6 (memory 2000, per-episode epsilon decay 0.9995, "
            "epsilon floor 0.001) matches the widely copied Keras DQN template, which has gamma 0.95, no target "
            "network and a timeout treated as terminal; the summed squared error is the simplest batched form."),
    Reading("b", "literal Keras template: 64 single-sample fits per step, epsilon decayed per update",
            {"loss_reduction": "keras_per_sample", "target_update": 0, "gamma": 0.95, "eps_decay_per": "update"},
            "The template calls model.fit on each of the 64 sampled transitions in turn (Keras mse over the 3 "
            "outputs, each target from the network as it is at that moment), then multiplies epsilon by 0.9995 "
            "at the end of that replay() call, once per update (as in (f)). The paper's Table 8 (331,681 steps "
            "in 8.3 h on an RTX 2070, about 90 ms a step) fits 64 fit calls a step, not one batched update."),
    Reading("c", "batched Keras mse: one update on the sum of the per-sample mse losses, epsilon decayed per episode",
            {"loss_reduction": "keras_batched", "target_update": 0, "gamma": 0.95},
            "The cheap batched counterpart of (b): the same per-sample losses (squared error / 3) summed into one "
            "update. Equal to (b) only to first order (bench/train_throughput.py measures the gap); also what a "
            "re-implementer who batches the template's loop would write."),
    Reading("d", "batch-mean loss, no target network",
            {"loss_reduction": "mean", "target_update": 0, "gamma": 0.95},
            "The default of every modern DQN library (mean squared or Huber error over the minibatch). Its "
            "updates are 64x smaller than (a)'s, which slows DQN's learning towards the paper's slow DQN curves."),
    Reading("e", "batch-mean loss with a target network (every 500 updates)",
            {"loss_reduction": "mean", "target_update": 500, "gamma": 0.95},
            "Textbook DQN (Mnih et al. 2015): a target network stabilises bootstrapping. The paper says 'DQN' "
            "and cites the standard algorithm, so a reader may assume its target network; the period is open."),
    Reading("f", "Keras template, epsilon decayed per update (otherwise as (a); the paper profile after the 8x8 stage)",
            {"loss_reduction": "sum", "target_update": 0, "gamma": 0.95, "eps_decay_per": "update"},
            "Reading (a) with one change: the Keras template multiplies epsilon by 0.9995 inside replay(), "
            "after every update, not after every episode. Tables 1 and 2 print epsilon per episode, but their "
            "step counts need a near-greedy agent early: 8x8 DQN takes 4127 steps over episodes 500-1000 at "
            "99.8% success, while under (a) epsilon is still 0.6-0.78 there (the kit's (a) takes about 13,600). "
            "Added by the study after the 8x8 results of (a) and (c) (the issue's 'if the 8x8 results point "
            "there')."),
    Reading("g", "batched Keras template: the per-sample mse losses summed into one update, epsilon decayed per update (the paper profile since the study)",
            {"loss_reduction": "keras_batched", "target_update": 0, "gamma": 0.95, "eps_decay_per": "update"},
            "The cheap batched counterpart of the literal template (b), with the template's per-update epsilon "
            "decay: (c)'s loss with (f)'s decay. Its updates are a third of (f)'s (Keras mse divides by the 3 "
            "outputs). Added by the study after the 8x8 results of (f): (f) learns faster than the paper in "
            "episodes 1-500 (DQN 92% against 77.4%) and the per-episode readings slower, so a smaller update "
            "with per-update decay is the next candidate."),
    Reading("h", "batch-mean loss, no target network, epsilon decayed per update",
            {"loss_reduction": "mean", "target_update": 0, "gamma": 0.95, "eps_decay_per": "update"},
            "(d)'s batch-mean loss with (f)'s per-update epsilon decay: the modern library default for the loss "
            "with the template's decay. Its updates are 64x smaller than (f)'s; added with (g) for the same "
            "reason, so that (f), (g) and (h) span update sizes 1, 1/3 and 1/64 under the same decay."),
]}
"""The readings of the study: (a)-(e) in the order of the issue that asked for it, then (f), which the
first 8x8 results pointed to, and (g), (h), which (f)'s 8x8 results pointed to. (b) is the literal
template in both its update and its epsilon decay; its batched partner on the short budget is (g).
A target network with per-update decay ((e) with (f)'s decay) is left out to bound the cost: (e) against
(d) measures what a target network changes; were (h) the closest reading at 8x8, it would be the next to add."""

BASELINE_READING = "a"
"""The issue's baseline reading, always trained on 16x16: the kit's paper profile before the study. (The
paper profile now uses (g), the reading the study's verdict names closest to the paper's curves over both
sizes; notebook 02 says why.)"""
PROFILE_READING = "g"
"""The reading the ``paper`` profile's notebook 02 trains (a test holds the profile to it): by a rule fixed
before the 16x16 results, the reading the study's verdict names closest to the paper's curves over both
sizes. Notebook 02 gives the numbers."""
STAGES = ("8x8", "8x8-short", "16x16")
ALGORITHMS = {"8x8": ("dqn", "hsp-dqn"), "8x8-short": ("dqn", "hsp-dqn"), "16x16": ("dqn", "hsp-dqn", "hsp-gated")}


@dataclass
class StudyPlan:
    """What the study trains: readings, seeds and budgets per stage (the notebook's parameters)."""

    readings_8: tuple[str, ...] = ("f", "a", "c", "g", "h", "d", "e")
    """Readings trained at full budget on 8x8, in this order (the per-update readings (f), (g), (h) before
    (d) and (e): they are the live question; the runs of (a) and (c) trained before (f) existed are archived
    under ``results/study/archive/``)."""
    seeds_8: int = 10
    """Seeds per 8x8 reading and algorithm (seeds 0 .. n-1)."""
    episodes_8: int = 3000
    """8x8 training episodes (the paper's)."""
    literal_reading: str = "b"
    """The expensive literal Keras reading, trained on the short budget only ('' to leave it out)."""
    literal_partner: str = "g"
    """The reading trained beside it on the same short budget (its cheap batched counterpart, same decay)."""
    literal_seeds: int = 5
    """Seeds of the short-budget stage."""
    literal_episodes: int = 1000
    """Episodes of the short-budget stage."""
    seeds_16: int = 5
    """Seeds per 16x16 cell at first."""
    seeds_16_max: int = 10
    """Seeds of a 16x16 cell whose interval is still wider than +-``ci_halfwidth_16`` after ``seeds_16``."""
    episodes_16: int = 8000
    """16x16 training episodes (the paper's)."""
    ci_halfwidth_16: float = 10.0
    """Half-width (points of greedy success) above which a 16x16 cell gets more seeds."""
    min_readings_16: int = 2
    """At least this many readings on 16x16 (the baseline (a) always among them)."""
    rule_out_margin_floors: float = 1.0
    """How much farther from the paper than the closest reading a reading must be to be ruled out, in units
    of the closest reading's seed-to-seed floor (``floor_pts`` of :func:`distance_table`): the paper's
    tables are one run, so a difference smaller than the gap between two runs says nothing about the
    reading (0: any difference whose interval lies above 0 rules out)."""
    readings_16: tuple[str, ...] | None = None
    """Fix the 16x16 readings instead of choosing them from the 8x8 results (None: choose)."""
    base: dict[str, Any] = field(default_factory=lambda: {"checkpoint_every": 250})
    """Other :class:`DQNConfig` fields for every run (e.g. ``checkpoint_every``)."""

    def __post_init__(self) -> None:
        named = [(n, k) for n in ("readings_8", "readings_16") for k in getattr(self, n) or ()]
        named += [(n, getattr(self, n)) for n in ("literal_reading", "literal_partner") if getattr(self, n)]
        for name, key in named:
            if key not in READINGS:
                raise ValueError(f"study plan: {name}: unknown reading {key!r} (readings: {', '.join(READINGS)})")
        if BASELINE_READING not in self.readings_8:
            raise ValueError(f"study plan: readings_8 must include the baseline reading {BASELINE_READING!r}")
        for name in ("seeds_8", "episodes_8", "literal_seeds", "literal_episodes", "seeds_16", "seeds_16_max",
                     "episodes_16", "min_readings_16"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"study plan: {name} must be a positive integer, got {v!r}")
        if isinstance(self.rule_out_margin_floors, bool) or not isinstance(self.rule_out_margin_floors, (int, float)) \
                or not 0 <= self.rule_out_margin_floors < float("inf"):
            raise ValueError(f"study plan: rule_out_margin_floors must be a finite number >= 0, got {self.rule_out_margin_floors!r}")
        if self.seeds_16_max < self.seeds_16:
            raise ValueError(f"study plan: seeds_16_max ({self.seeds_16_max}) is below seeds_16 ({self.seeds_16})")
        bad = [k for k in self.base if k not in DQNConfig.__dataclass_fields__ or k in ("size", "algorithm", "seed",
                                                                                        "n_episodes")]
        if bad:
            raise ValueError(f"study plan: base: {bad[0]!r} is not a DQNConfig field a plan may fix")

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


class StudyError(RuntimeError):
    """A study folder that cannot be used as it is."""


# ----------------------------------------------------------------------------- the runs
def run_name(stage: str, reading: str, cfg: DQNConfig) -> str:
    """``8x8/a/8x8/dqn/seed3``: stage, reading, then the run folder's own ``size/algorithm/seed`` naming."""
    return config_run_name(cfg, prefix=f"{stage}/{reading}")


def make_config(reading: str, size: int, algorithm: str, seed: int, episodes: int,
                base: Mapping[str, Any] | None = None) -> DQNConfig:
    """The :class:`DQNConfig` of one run: paper values, then the plan's ``base``, then the reading."""
    d: dict[str, Any] = dict(base or {})
    d.update(READINGS[reading].fields)
    d.update(size=size, algorithm=algorithm, seed=seed, n_episodes=episodes)
    return DQNConfig.from_dict(d, source=f"reading {reading}")


def stage_runs(plan: StudyPlan, stage: str, readings: Sequence[str] | None = None,
               seeds: Mapping[tuple[str, str], int] | None = None) -> dict[str, DQNConfig]:
    """The runs of one stage, ``name -> DQNConfig``, reading by reading (the order they train in).

    ``readings`` (16x16 only: the readings to train; default ``plan.readings_16`` or an error) and
    ``seeds`` (per ``(reading, algorithm)``, the number of seeds; default the plan's) override the plan.
    """
    if stage == "8x8":
        size, eps, keys, n = 8, plan.episodes_8, list(plan.readings_8), plan.seeds_8
    elif stage == "8x8-short":
        size, eps, n = 8, plan.literal_episodes, plan.literal_seeds
        keys = [k for k in (plan.literal_reading, plan.literal_partner) if k]
    elif stage == "16x16":
        size, eps, n = 16, plan.episodes_16, plan.seeds_16
        chosen = readings if readings is not None else plan.readings_16
        if chosen is None:
            raise StudyError("16x16 stage: no readings given (choose them with choose_readings_16 from the 8x8 results)")
        keys = list(chosen)
    else:
        raise ValueError(f"unknown stage {stage!r} (stages: {', '.join(STAGES)})")
    runs: dict[str, DQNConfig] = {}
    for key in keys:
        for algo in ALGORITHMS[stage]:
            for seed in range((seeds or {}).get((key, algo), n)):
                cfg = make_config(key, size, algo, seed, eps, plan.base)
                runs[run_name(stage, key, cfg)] = cfg
    return runs


def finished_runs(plan: StudyPlan, stage: str, readings: Sequence[str], root: str | Path) -> dict[str, DQNConfig]:
    """The finished runs of ``readings`` in ``stage`` (up to the most seeds the plan ever gives a cell), and
    nothing else: for readings the plan no longer trains there (a 16x16 reading that later 8x8 results
    rule out), whose finished runs are still evidence and are analysed, never silently dropped."""
    n = max(plan.seeds_16_max, plan.seeds_16) if stage == "16x16" else None
    seeds = {(r, a): n for r in readings for a in ALGORITHMS[stage]} if n else None
    runs = stage_runs(plan, stage, list(readings), seeds=seeds) if readings else {}
    done, _ = split_runs(runs, root)
    return {name: runs[name] for name in done}


def train(runs: Mapping[str, DQNConfig], root: str | Path, workers: int | None = 1, address: str | None = None,
          population: int | None = 1, progress: bool = True, max_runs: int | None = None) -> list[str]:
    """Train the open runs (reading by reading, through the sweep), skipping finished ones; the runs trained.

    ``workers``: CPUs of the local Ray (None: all), or the cap on a cluster at ``address``. ``population``:
    runs trained together in one task (default 1: on a CPU a population saves processes, not compute, and
    its finished members keep costing until its last one ends; the study's runs differ in length by more
    than 2x, so one run per task is cheapest: ``bench/population_tail.py``). ``max_runs``: train at most
    this many open runs (in order) and return, for a study that is spread over sessions.
    """
    from . import sweep

    root = Path(root)
    _, todo = split_runs(runs, root)
    if max_runs is not None:
        todo = todo[:max_runs]
    if not todo:
        return []
    groups: dict[str, dict[str, DQNConfig]] = {}
    for name in todo:
        groups.setdefault(name.rsplit("/", 3)[0], {})[name] = runs[name]  # stage/reading
    trained: list[str] = []
    with sweep.ray_session(address, workers):
        for group in groups.values():
            result = sweep.run(group, root, address=address, cpus=workers, population=population,
                               progress=progress, table_name=None)
            trained += result.trained
    return trained


# ----------------------------------------------------------------------------- results of the runs
def mean_ratio(rollout: pd.DataFrame) -> float:
    """Mean over the solved starts of steps / optimal steps (nan if none solved)."""
    ok = rollout["success"]
    return float((rollout.loc[ok, "steps"] / rollout.loc[ok, "optimal"]).mean()) if ok.any() else float("nan")


def collect(runs: Mapping[str, DQNConfig], root: str | Path) -> pd.DataFrame:
    """One row per finished run: its cell, greedy results from every start, training cost, and its
    per-block training success (columns ``block <a-b>``, percent, the paper's blocks)."""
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
            "run": name, "stage": stage, "reading": reading, "size": cfg.size, "algorithm": cfg.algorithm,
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
        rows.append(row)
    return pd.DataFrame(rows)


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


ALGORITHM_NAMES = {"dqn": "DQN", "hsp-dqn": "HSP-DQN", "hsp-gated": "HSP-gated"}  # as the verdict's sentences write them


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
    rows = []
    for (stage, reading), g in df.groupby(["stage", "reading"], sort=False):
        size, episodes = int(g["size"].iloc[0]), int(g["episodes"].iloc[0])
        curves, refs = {}, {}
        for algo in paper_algorithms(size):
            a = g[g.algorithm == algo]
            ref = paper_curve(size, algo, episodes)
            if a.empty or ref.empty:  # no run of it, or runs shorter than the paper's first block
                continue
            curves[algo] = a[list(ref.index)].reset_index(drop=True)
            refs[algo] = ref
        if set(curves) != set(paper_algorithms(size)):
            continue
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
    else ``plan.seeds_16``. Cells without ``seeds_16`` finished seeds yet keep ``seeds_16``."""
    out: dict[tuple[str, str], int] = {}
    if df.empty:  # no finished 16x16 run yet: every cell keeps seeds_16
        return out
    sub = df[df.stage == "16x16"]
    for (reading, algo), g in sub.groupby(["reading", "algorithm"]):
        first = g[g.seed < plan.seeds_16].success_pct.to_numpy()
        if len(first) < plan.seeds_16:
            out[(reading, algo)] = plan.seeds_16
            continue
        ci = stats.bootstrap_interval(first, n_boot=n_boot)
        out[(reading, algo)] = plan.seeds_16_max if (ci.hi - ci.lo) / 2 > plan.ci_halfwidth_16 else plan.seeds_16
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


# ----------------------------------------------------------------------------- the verdict
def _literal_words(c: Mapping[str, Any]) -> str:
    lit, par = c["literal"], c["partner"]
    conclusion = {"ruled out": f"({lit}) is further from the paper than ({par}) by more than the margin: ruled out",
                  "partner further": f"({par}) is further from the paper than ({lit}) by more than the margin: a poor "
                                     f"stand-in for it",
                  "within margin": f"the difference is within what one run of the paper can tell apart, so ({par}) "
                                   f"stands in for ({lit}) on 16x16"}[c["outcome"]]
    return (f"8x8, first {c['episodes']} episodes: the literal Keras template ({lit}) lies {c['distance_literal']:.1f} "
            f"points from the paper's blocks over {c['n_literal']} runs, its batched partner ({par}) "
            f"{c['distance_partner']:.1f} over {c['n_partner']}; ({lit}) minus ({par}) {c['difference_pts']:+.1f} points "
            f"[{c['ci_lo']:+.1f}, {c['ci_hi']:+.1f}] against a margin of {c['margin_pts']:.1f}: {conclusion}.")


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


def _floor_words(row: Any) -> str:
    """The closest reading's distance beside its seed-to-seed floor, in words ('' without a floor)."""
    floor = float(row.floor_pts) if "floor_pts" in row else float("nan")
    if not np.isfinite(floor) or floor <= 0:
        return ""
    where = ("as close as the spread between runs allows" if floor >= row.ci_lo
             else f"the paper's curves lie {row.distance_pts / floor:.1f}x that far, more than the spread between "
                  f"runs explains")
    return (f"; two kit runs of this reading lie {floor:.1f} points apart on average (what the distance would be "
            f"if the paper's run were one more run of it): {where}")


def verdict(distances: pd.DataFrame, ordering: pd.DataFrame, readings_16: Sequence[str],
            greedy: pd.DataFrame | None = None, literal: Mapping[str, Any] | None = None) -> list[str]:
    """The study's conclusions as sentences, each computed from the tables (nothing typed in); with
    ``greedy`` (:func:`greedy_vs_paper` of the 16x16 cells) also each 16x16 reading's greedy success beside
    the paper's Table 9, and with ``literal`` (:func:`literal_comparison`) the short stage's answer."""
    lines = []
    for stage, size in (("8x8", 8), ("16x16", 16)):
        best = closest_reading(distances, stage) if not distances.empty else None
        if best is None:
            lines.append(f"{stage}: no distance to the paper computed (no finished run covers a whole block of the "
                         f"paper's Table {1 if size == 8 else 2}).")
            continue
        row = distances[(distances.stage == stage) & (distances.reading == best)].iloc[0]
        others = distances[(distances.stage == stage) & (distances.reading != best)]
        lines.append(f"{stage}: the reading closest to the paper's training curves (Table {1 if size == 8 else 2}) is "
                     f"({best}) {READINGS[best].name}: mean absolute difference {row.distance_pts:.1f} points "
                     f"[{row.ci_lo:.1f}, {row.ci_hi:.1f}] over {sum(row.seeds.values())} runs"
                     + _floor_words(row)
                     + ("; the others: " + ", ".join(f"({r.reading}) {r.distance_pts:.1f} [{r.ci_lo:.1f}, {r.ci_hi:.1f}]"
                                                     for r in others.itertuples()) if len(others)
                        else " (so far the only reading with finished runs of both algorithms)") + ".")
    if literal is not None:
        lines.insert(1, _literal_words(literal))  # after the 8x8 line, before the 16x16 ones
    od = ordering[ordering.stage == "16x16"] if not ordering.empty else ordering
    if od.empty:
        lines.append("16x16: the paper's ordering (HSP-DQN above DQN, Table 9) is not yet tested: no finished 16x16 cells.")
        return lines
    g16 = greedy[(greedy.stage == "16x16") & greedy.paper_pct.notna()] if greedy is not None else None
    for reading, g in (g16.groupby("reading", sort=False) if g16 is not None else ()):
        parts = [f"{ALGORITHM_NAMES.get(str(r.algorithm), r.algorithm)} {r.mean:.1f}% from one seed so far (no interval "
                 f"yet) against the paper's {r.paper_pct:.2f}%" if int(r.n) < 2 else
                 f"{ALGORITHM_NAMES.get(str(r.algorithm), r.algorithm)} {r.mean:.1f}% [{r.ci_lo:.1f}, {r.ci_hi:.1f}] over {int(r.n)} seeds against "
                 f"the paper's {r.paper_pct:.2f}% ({'inside' if r.paper_in_ci == 'yes' else 'outside'} the interval)"
                 for r in g.itertuples()]
        lines.append(f"16x16, reading ({reading}), greedy success from all starts beside Table 9: " + "; ".join(parts) + ".")
    for r in od.itertuples():
        word = {"yes": "holds", "no": "is reversed", "undecided": "is not decided"}[r.ordering_holds]
        lines.append(f"16x16, reading ({r.reading}): HSP-DQN minus DQN greedy success {r.difference_pts:+.1f} points "
                     f"[{r.ci_lo:+.1f}, {r.ci_hi:+.1f}] ({r.n_better} and {r.n_baseline} seeds), probability of "
                     f"improvement {r.p_improvement:.2f} [{r.p_lo:.2f}, {r.p_hi:.2f}]: the paper's ordering {word}.")
    best16 = closest_reading(distances, "16x16")
    if best16 is not None and best16 in set(od.reading):
        r = od[od.reading == best16].iloc[0]
        word = {"yes": "holds", "no": "does not hold (reversed)", "undecided": "is not decided"}[r.ordering_holds]
        lines.append(f"Under the reading that reproduces the paper's 16x16 curves best, ({best16}), the paper's claim {word}.")
    both = overall_distance(distances)
    if len(both):
        top = both.iloc[0]
        rest = "; the others: " + ", ".join(f"({r.reading}) {r.distance_pts:.1f}" for r in both.iloc[1:].itertuples()) \
            if len(both) > 1 else " (so far the only reading with distances on both sizes)"
        in_od = od[od.reading == top.reading]
        claim = (" Under it the paper's claim " + {"yes": "holds", "no": "does not hold (reversed)",
                                                   "undecided": "is not decided"}[in_od.ordering_holds.iloc[0]] + "."
                 if len(in_od) else "")
        lines.append(f"Over both sizes (the mean of its 8x8 and 16x16 distances), the reading closest to the paper's "
                     f"curves is ({top.reading}): {top.distance_pts:.1f} points [{top.ci_lo:.1f}, {top.ci_hi:.1f}, "
                     f"conservative]{rest}.{claim}")
    tested = [str(r) for r in od.reading]
    untested = [r for r in readings_16 if r not in tested]
    pending = f"; not yet tested (no finished 16x16 cells): {', '.join(f'({r})' for r in untested)}" if untested else ""
    if len(tested) == 1:
        lines.append(f"Only one 16x16 reading has finished cells so far, ({tested[0]}): robustness across readings is "
                     f"not yet known{pending}.")
        return lines
    verdicts = set(od.ordering_holds)
    robust = ("the same under every 16x16 reading tested" if len(verdicts) == 1
              else "not the same across readings: " + ", ".join(f"({r.reading}) {r.ordering_holds}" for r in od.itertuples()))
    lines.append(f"Across the {len(tested)} readings with finished 16x16 cells ({', '.join(tested)}), the conclusion is "
                 f"{robust}{pending}.")
    return lines


# ----------------------------------------------------------------------------- figures
def plot_learning_curves(curves: pd.DataFrame, stage: str, ax_grid=None, band: tuple[float, float] = (0.25, 0.75)):
    """100-episode training success per reading (one panel each) and algorithm: median over seeds and an
    interquartile band, with the paper's block values (Tables 1, 2) as points at the block ends."""
    import matplotlib.pyplot as plt

    sub = curves[curves.stage == stage]
    readings = [r for r in READINGS if r in set(sub.reading)]
    if not readings:
        raise StudyError(f"no finished runs of stage {stage} to plot")
    size = 16 if stage == "16x16" else 8
    colours = {"dqn": "tab:blue", "hsp-dqn": "tab:orange", "hsp-gated": "tab:green"}
    if ax_grid is None:  # at most 4 panels a row
        ncol = min(4, len(readings))
        nrow = -(-len(readings) // ncol)
        fig, grid = plt.subplots(nrow, ncol, figsize=(max(6.0, 3.8 * ncol), 3.6 * nrow), sharey=True, squeeze=False)
        axes = list(grid.ravel())
        for ax in axes[len(readings):]:
            ax.set_visible(False)
        first_col = [row[0] for row in grid]
    else:
        fig, axes = ax_grid[0].figure, ax_grid
        first_col = [axes[0]]
    paper_algos = paper_algorithms(size)
    for ax, reading in zip(axes, readings):
        r = sub[sub.reading == reading]
        for algo, g in r.groupby("algorithm"):
            w = g.pivot_table(index="episode", columns="seed", values="success")
            q = w.quantile([band[0], 0.5, band[1]], axis=1).T
            c = colours.get(str(algo), "grey")
            ax.plot(q.index, q[0.5], color=c, lw=1.2, label=f"{algo} (median of {w.shape[1]} seeds)")
            ax.fill_between(q.index, q[band[0]], q[band[1]], color=c, alpha=0.2, lw=0)
            if algo in paper_algos:
                ref = paper_curve(size, str(algo), int(g.episode.max()))
                ends = [int(b.split("-")[1]) for b in ref.index]
                ax.plot(ends, ref.to_numpy(), "o", color=c, mec="k", ms=5, label=f"paper {algo} (block success)")
        ax.set_title(textwrap.fill(f"({reading}) {READINGS[reading].name}", 48), fontsize=7)
        ax.set_xlabel("episode")
        ax.set_ylim(-2, 102)
        ax.grid(alpha=0.3)
    for ax in first_col:
        ax.set_ylabel("training success (%),\n100-episode window")
    axes[0].legend(fontsize=6, loc="lower right")
    fig.suptitle(f"{stage}: training success per reading (band: interquartile range over seeds)", fontsize=10)
    fig.tight_layout()
    return fig


def plot_seed_curves(curves: pd.DataFrame, stage: str, df: pd.DataFrame | None = None):
    """Every seed's 100-episode training success, one thin line each: a panel per reading (rows) and
    algorithm (columns), with the paper's block values as points. Where the median and its band hide a
    bimodal cell (runs that find the goal early and runs that never do), this shows it. ``df`` (the runs
    frame of :func:`collect`) adds each panel's greedy successes (sorted) to its title."""
    import matplotlib.pyplot as plt

    sub = curves[curves.stage == stage]
    readings = [r for r in READINGS if r in set(sub.reading)]
    if not readings:
        raise StudyError(f"no finished runs of stage {stage} to plot")
    algos = [a for a in ALGORITHMS[stage] if a in set(sub.algorithm)]
    size = 16 if stage == "16x16" else 8
    colours = {"dqn": "tab:blue", "hsp-dqn": "tab:orange", "hsp-gated": "tab:green"}
    fig, grid = plt.subplots(len(readings), len(algos), figsize=(4.2 * len(algos), 3.2 * len(readings)),
                             sharex=True, sharey=True, squeeze=False)
    greedy = {} if df is None or df.empty else {(r.stage, r.reading, r.algorithm, int(r.seed)): float(r.success_pct)
                                                for r in df.itertuples()}
    for i, reading in enumerate(readings):
        for j, algo in enumerate(algos):
            ax = grid[i][j]
            g = sub[(sub.reading == reading) & (sub.algorithm == algo)]
            for _, s in g.groupby("seed"):
                ax.plot(s.episode, s.success, color=colours.get(algo, "grey"), lw=0.8, alpha=0.7)
            values = sorted(greedy[k] for k in greedy if k[:3] == (stage, reading, algo))
            if algo in paper_algorithms(size) and not g.empty:
                ref = paper_curve(size, algo, int(g.episode.max()))
                ax.plot([int(b.split("-")[1]) for b in ref.index], ref.to_numpy(), "o", color=colours.get(algo, "grey"),
                        mec="k", ms=5, label="paper (block success)")
                ax.legend(fontsize=6, loc="lower right")
            ax.set_title(f"({reading}) {algo}: {g.seed.nunique()} seeds"
                         + ("\ngreedy success (%): " + ", ".join(f"{v:.0f}" for v in values) if values else ""), fontsize=8)
            ax.set_ylim(-2, 102)
            ax.grid(alpha=0.3)
            if i == len(readings) - 1:
                ax.set_xlabel("episode")
            if j == 0:
                ax.set_ylabel("training success (%),\n100-episode window")
    fig.suptitle(f"{stage}: every run's training success, a line per seed (titles: the runs' greedy success "
                 "from all starts)", fontsize=9)
    fig.tight_layout()
    return fig


def plot_forest(ordering: pd.DataFrame, ax=None):
    """HSP-DQN minus DQN greedy success per stage and reading, with 95% intervals; 0 marked."""
    import matplotlib.pyplot as plt

    if ordering.empty:
        raise StudyError("no finished cells to compare")
    o = ordering.iloc[::-1].reset_index(drop=True)
    if ax is None:
        fig, ax = plt.subplots(figsize=(6.5, 0.45 * len(o) + 1.2))
    else:
        fig = ax.figure
    colours = {"yes": "tab:green", "no": "tab:red", "undecided": "tab:grey"}
    for i, r in o.iterrows():
        ax.errorbar(r.difference_pts, i, xerr=[[r.difference_pts - r.ci_lo], [r.ci_hi - r.difference_pts]],
                    fmt="o", color=colours[r.ordering_holds], capsize=3)
    for holds, c in colours.items():
        ax.plot([], [], "o", color=c, label={"yes": "ordering holds", "no": "reversed", "undecided": "undecided"}[holds])
    ax.axvline(0, color="k", lw=0.8)
    ax.set_yticks(range(len(o)))
    ax.set_yticklabels([f"{r.stage} ({r.reading}) n={r.n_better}+{r.n_baseline}" for r in o.itertuples()], fontsize=8)
    ax.set_xlabel("HSP-DQN minus DQN, greedy success from all starts (points, 95% bootstrap interval)")
    ax.legend(fontsize=7, loc="best")
    ax.grid(alpha=0.3, axis="x")
    fig.tight_layout()
    return fig


# ----------------------------------------------------------------------------- command line
def plan_from_args(args: argparse.Namespace) -> StudyPlan:
    kw: dict[str, Any] = {}
    for name in ("seeds_8", "literal_seeds", "literal_episodes", "seeds_16", "episodes_8", "episodes_16"):
        v = getattr(args, name)
        if v is not None:
            kw[name] = v
    if args.readings_16:
        kw["readings_16"] = tuple(args.readings_16)
    return StudyPlan(**kw)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m hsp_lib.rl.study",
                                 description="Train (or resume) one stage of the open-choice study; notebook 08 analyses it.")
    ap.add_argument("stage", choices=STAGES)
    ap.add_argument("--root", default="results/study/runs", help="study run folders (default: %(default)s)")
    ap.add_argument("--workers", type=int, default=1, help="CPUs of the local Ray, or the cap on a cluster (default: %(default)s)")
    ap.add_argument("--address", default=None, help="a Ray cluster (host:port); default: a local Ray")
    ap.add_argument("--population", type=int, default=1,
                    help="runs per task (default: %(default)s; larger populations pay for their longest member's tail)")
    ap.add_argument("--max-runs", type=int, default=None, help="train at most this many open runs, then stop")
    ap.add_argument("--readings-16", nargs="+", default=None, help="16x16 readings (default: chosen from the 8x8 results)")
    ap.add_argument("--status", action="store_true",
                    help="print the stage's finished and open runs per reading and algorithm, with the projected compute, and exit")
    for name in ("seeds_8", "literal_seeds", "literal_episodes", "seeds_16", "episodes_8", "episodes_16"):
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
        trained = train(runs, args.root, args.workers, args.address, args.population, max_runs=args.max_runs)
        print(f"trained {len(trained)} runs", flush=True)
    except (StudyError, ValueError, ConnectionError) as exc:
        print(f"study: {exc}", file=sys.stderr)
        return 2
    return 0



__all__ = ["READINGS", "Reading", "StudyPlan", "StudyError", "StaleRunError", "FINISHED_FILES", "run_state",
           "split_runs", "stage_runs", "train", "collect",
           "learning_curves", "cell_table", "distance_table", "ordering_table", "choose_readings_16",
           "seeds_needed_16", "verdict", "plot_learning_curves", "plot_forest"]


def status_table(runs: Mapping[str, DQNConfig], root: str | Path) -> pd.DataFrame:
    """Per stage, reading and algorithm of ``runs``: finished and open runs, and the compute of each
    (:func:`cost_table`: one worker's hours, the open ones projected from the finished ones' mean)."""
    finished, todo = split_runs(runs, root)
    df = collect({n: runs[n] for n in finished}, root)
    open_runs = {n: runs[n] for n in todo}
    if df.empty:
        return pd.DataFrame([{"stage": n.split("/")[0], "reading": n.split("/")[1], "algorithm": c.algorithm}
                             for n, c in open_runs.items()]).value_counts().rename("open").reset_index()
    return cost_table(df, open_runs).round(2)


def status_totals(table: pd.DataFrame) -> str:
    """One line under :func:`status_table`: finished runs and their compute, open runs with the compute
    projected from finished runs of the same cell, and how many open runs have no such estimate yet."""
    finished = int(table["finished"].sum()) if "finished" in table else 0
    done_h = float(table["cpu_h_finished"].sum()) if "cpu_h_finished" in table else 0.0
    opened = int(table["open"].sum())
    if "cpu_min_per_run" in table:
        known = table["cpu_min_per_run"].notna()
        n_known, n_unknown = int(table.loc[known, "open"].sum()), int(table.loc[~known, "open"].sum())
        open_h = float(table.loc[known, "cpu_h_open_projected"].sum())
    else:
        n_known, n_unknown, open_h = 0, opened, 0.0
    line = f"total: {finished} runs finished ({done_h:.1f} CPU-h), {opened} open"
    if n_known:
        line += f": {n_known} projected at {open_h:.1f} CPU-h from finished runs of their cell"
    if n_unknown:
        line += f"{',' if n_known else ':'} {n_unknown} without an estimate (no finished run of their cell yet)"
    return line


def blocks_vs_paper(df: pd.DataFrame, stage: str, n_boot: int = stats.N_BOOT) -> pd.DataFrame:
    """Per reading, algorithm and episode block of a stage: the kit's training success (mean over seeds
    with its 95% bootstrap interval, and the seeds' range) beside the paper's (Tables 1, 2)."""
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


def cost_table(df: pd.DataFrame, open_runs: Mapping[str, DQNConfig] | None = None) -> pd.DataFrame:
    """Per stage and reading: finished runs, their training steps and compute (seconds of one worker per
    run: a population's wall time over its size), and the projected compute of the open ones (the
    finished runs' mean per run of the same stage, reading and algorithm; nan where none finished)."""
    d = df.assign(cpu_s=df.wall_s / df.population.clip(lower=1))
    rows = []
    opened: dict[tuple[str, str, str], int] = {}
    for name, cfg in (open_runs or {}).items():
        stage, reading = name.split("/")[:2]
        opened[(stage, reading, cfg.algorithm)] = opened.get((stage, reading, cfg.algorithm), 0) + 1
    keys = sorted({(s, r, a) for s, r, a in zip(d.stage, d.reading, d.algorithm)} | set(opened))
    for stage, reading, algo in keys:
        g = d[(d.stage == stage) & (d.reading == reading) & (d.algorithm == algo)]
        per = float(g.cpu_s.mean()) if len(g) else float("nan")
        n_open = opened.get((stage, reading, algo), 0)
        rows.append({"stage": stage, "reading": reading, "algorithm": algo, "finished": len(g), "open": n_open,
                     "mean_train_steps": float(g.train_steps.mean()) if len(g) else float("nan"),
                     "cpu_min_per_run": per / 60, "cpu_h_finished": float(g.cpu_s.sum()) / 3600,
                     "cpu_h_open_projected": n_open * per / 3600 if n_open else 0.0})
    return pd.DataFrame(rows)


if __name__ == "__main__":
    sys.exit(main())
