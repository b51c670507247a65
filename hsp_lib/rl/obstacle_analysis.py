"""The obstacle-room study's analysis: per-run values, cells with intervals over seeds, each curriculum
minus DQN, the forest plot and the computed verdict.

Every number comes from finished runs only (:func:`hsp_lib.rl.rundir.is_finished`): a run's greedy
evaluation (``evaluation.csv.gz``: every start under the fixed obstacle seeds, or on every held-out layout)
and its ``summary.json`` and log. The statistics are the kit's (:mod:`hsp_lib.kit.stats`): per cell the mean
over seeds with its 95% percentile bootstrap interval beside the per-seed values (at 5 seeds that interval is
narrow for its level, so the verdict does not rest on it), and per comparison the difference in means with
its bootstrap interval and the two-sided permutation test, exact over every split of the seeds
(:func:`~hsp_lib.kit.stats.permutation_test`), decided at the study's alpha by
:func:`hsp_lib.rl.study.report.decide`: ``holds``, ``reversed`` or ``not decided``.
"""
from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from ..kit import stats
from .room_config import RoomConfig
from .room_training import read_evaluation
from .rundir import is_finished
from .study.report import ALPHA, decide

VALUES = ("success_pct", "collision_pct", "timeout_pct", "path_ratio", "train_steps", "wall_s")
"""The per-run values a cell summarises (greedy success, collision and timeout rates in points of all
evaluation episodes; path length over the static optimum on the successes; training steps; wall seconds)."""
BASELINE = "dqn"
MIN_CURVE_EPISODES = 200
"""Runs shorter than this are not judged budget-limited (a tenth of their episodes is too few to tell)."""
FLAT_PTS = 5.0
"""A run's training success over its last tenth of episodes more than this many points above the tenth
before counts as still rising (a cell whose mean still rises is reported as budget-limited)."""


def collect(runs: Mapping[str, RoomConfig], root: str | Path) -> pd.DataFrame:
    """One row per finished run: room, algorithm, seed, the :data:`VALUES`, the evaluation's episodes, the
    training success of the last two tenths of episodes (``train_last_pct``, ``train_before_pct``)."""
    root = Path(root)
    rows = []
    for name, cfg in runs.items():
        if not is_finished(root / name, cfg):
            continue
        ev = read_evaluation(root / name, cfg)
        r = ev.rates()
        summary = json.loads((root / name / "summary.json").read_text())
        log = pd.read_csv(root / name / "log.csv.gz", usecols=["episode", "success"])
        tenth = max(1, len(log) // 10)
        rows.append({"run": name, "room": cfg.room, "algorithm": cfg.algorithm, "seed": cfg.seed,
                     "episodes": int(summary["episodes"]), "eval_episodes": int(r["episodes"]),
                     "success_pct": 100 * r["success_rate"], "collision_pct": 100 * r["collision_rate"],
                     "timeout_pct": 100 * r["timeout_rate"], "path_ratio": r["path_over_optimum"],
                     "train_steps": int(summary["env_steps"]), "wall_s": float(summary["wall_s"]),
                     "eval_wall_s": float(summary.get("eval_wall_s", float("nan"))),
                     "train_last_pct": 100 * float(log.success.iloc[-tenth:].mean()),
                     "train_before_pct": (100 * float(log.success.iloc[-2 * tenth:-tenth].mean())
                                          if len(log) >= MIN_CURVE_EPISODES else float("nan"))})
    cols = ["run", "room", "algorithm", "seed", "episodes", "eval_episodes", *VALUES, "eval_wall_s",
            "train_last_pct", "train_before_pct"]
    return pd.DataFrame(rows, columns=cols)


def cell_table(df: pd.DataFrame, values: tuple[str, ...] = VALUES, n_boot: int = stats.N_BOOT) -> pd.DataFrame:
    """Per room, algorithm and value: n seeds, the mean with its 95% bootstrap interval over seeds, median,
    IQM, std, min, max and the per-seed values (:func:`hsp_lib.kit.stats.summarize_cells`)."""
    parts = []
    for value in values:
        sub = df.dropna(subset=[value])
        if sub.empty:
            continue
        t = stats.summarize_cells(sub, value, ["room", "algorithm"], n_boot=n_boot)
        t.insert(2, "value", value)
        parts.append(t)
    if not parts:
        return pd.DataFrame(columns=["room", "algorithm", "value", "n", "mean", "ci_lo", "ci_hi", "values"])
    return pd.concat(parts, ignore_index=True)


def budget_limited(df: pd.DataFrame) -> pd.DataFrame:
    """Per room and algorithm: the mean training success of the last tenth of episodes and of the tenth before,
    and ``budget_limited`` when the last is more than :data:`FLAT_PTS` points higher (the curve still rises)."""
    if df.empty:
        return pd.DataFrame(columns=["room", "algorithm", "n", "train_before_pct", "train_last_pct", "budget_limited"])
    g = df.groupby(["room", "algorithm"], sort=False)
    out = g.agg(n=("seed", "size"), train_before_pct=("train_before_pct", "mean"),
                train_last_pct=("train_last_pct", "mean")).reset_index()
    out["budget_limited"] = (out.train_last_pct - out.train_before_pct > FLAT_PTS).fillna(False).astype(bool)
    return out


def differences(df: pd.DataFrame, value: str = "success_pct", n_boot: int = stats.N_BOOT) -> pd.DataFrame:
    """Per room and curriculum with finished runs beside DQN's: the curriculum's mean ``value`` minus DQN's
    (points) with its 95% bootstrap interval (:func:`~hsp_lib.kit.stats.difference`), the two-sided
    permutation p-value (exact where feasible), the decision at :data:`~hsp_lib.rl.study.report.ALPHA`, and
    both groups' per-seed values."""
    cols = ["room", "comparison", "n_curriculum", "n_dqn", "mean_curriculum", "mean_dqn", "difference_pts",
            "ci_lo", "ci_hi", "p_permutation", "exact", "decision", "values_curriculum", "values_dqn"]
    rows = []
    for room, g in df.groupby("room", sort=False):
        y = g[g.algorithm == BASELINE].sort_values("seed")[value].to_numpy(float)
        for alg in [a for a in g.algorithm.unique() if a != BASELINE]:
            x = g[g.algorithm == alg].sort_values("seed")[value].to_numpy(float)
            if len(x) == 0 or len(y) == 0:
                continue
            d = stats.difference(x, y, n_boot=n_boot)
            p = stats.permutation_test(x, y)
            rows.append({"room": room, "comparison": f"{alg} - {BASELINE}", "n_curriculum": len(x), "n_dqn": len(y),
                         "mean_curriculum": float(x.mean()), "mean_dqn": float(y.mean()), "difference_pts": d.estimate,
                         "ci_lo": d.lo, "ci_hi": d.hi, "p_permutation": p.p_value, "exact": p.exact,
                         "decision": decide(d.estimate, p.p_value),
                         "values_curriculum": " ".join(f"{v:.1f}" for v in x),
                         "values_dqn": " ".join(f"{v:.1f}" for v in y)})
    return pd.DataFrame(rows, columns=cols)


def seeds_needed(df: pd.DataFrame, plan) -> dict[tuple[str, str], int]:
    """``{(room, algorithm): plan.max_seeds}`` for each cell with at least ``plan.seeds`` finished runs whose
    greedy success interval is wider than +-``plan.ci_halfwidth`` points."""
    out: dict[tuple[str, str], int] = {}
    if df.empty:
        return out
    for (room, alg), g in df.groupby(["room", "algorithm"]):
        if len(g) >= plan.seeds and plan.max_seeds > plan.seeds:
            ci = stats.bootstrap_interval(g.success_pct.to_numpy(float))
            if (ci.hi - ci.lo) / 2 > plan.ci_halfwidth:
                out[(str(room), str(alg))] = plan.max_seeds
    return out


def learning_curves(runs: Mapping[str, RoomConfig], root: str | Path, window: int = 100) -> pd.DataFrame:
    """Training success (rolling mean over ``window`` episodes, points) per episode of every run with a log,
    long format: run, room, algorithm, seed, episode, success_pct, collision_pct."""
    root = Path(root)
    parts = []
    for name, cfg in runs.items():
        path = root / name / ("log.csv.gz" if (root / name / "log.csv.gz").exists() else "log.csv")
        if not path.exists():
            continue
        log = pd.read_csv(path, usecols=["episode", "success", "collision"])
        if log.empty:
            continue
        w = max(1, min(window, len(log)))
        parts.append(pd.DataFrame({"run": name, "room": cfg.room, "algorithm": cfg.algorithm, "seed": cfg.seed,
                                   "episode": log.episode, "success_pct": 100 * log.success.rolling(w, 1).mean(),
                                   "collision_pct": 100 * log.collision.rolling(w, 1).mean()}))
    cols = ["run", "room", "algorithm", "seed", "episode", "success_pct", "collision_pct"]
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=cols)


# ----------------------------------------------------------------------------- plots
def plot_forest(diffs: pd.DataFrame, ax=None):
    """Each curriculum minus DQN in greedy success per room, with its 95% interval, coloured by the decision."""
    import matplotlib.pyplot as plt

    from ..kit.style import OUTCOME_COLORS

    if ax is None:
        fig, ax = plt.subplots(figsize=(6.5, 0.42 * max(1, len(diffs)) + 1.3))
    else:
        fig = ax.figure
    colours = {"holds": OUTCOME_COLORS["success"], "reversed": OUTCOME_COLORS["failure"],
               "not decided": OUTCOME_COLORS["undecided"]}
    o = diffs.iloc[::-1].reset_index(drop=True)
    for i, r in o.iterrows():
        ax.errorbar(r.difference_pts, i, xerr=[[r.difference_pts - r.ci_lo], [r.ci_hi - r.difference_pts]],
                    fmt="o", color=colours[r.decision], capsize=3)
    for name, c in colours.items():
        ax.plot([], [], "o", color=c, label={"holds": "curriculum better", "reversed": "DQN better",
                                              "not decided": "not decided"}[name])
    ax.axvline(0, color="k", lw=0.8)
    ax.set_yticks(range(len(o)))
    ax.set_yticklabels([f"{r.room}: {r.comparison} (n={r.n_curriculum}+{r.n_dqn})" for r in o.itertuples()], fontsize=8)
    ax.set_xlabel(f"greedy success difference (points; 95% bootstrap interval; colour: permutation test at {ALPHA})")
    ax.legend(fontsize=7, loc="best")
    ax.grid(alpha=0.3, axis="x")
    if o.empty:
        ax.text(0.5, 0.5, "no room has finished runs of DQN and a curriculum", ha="center", va="center",
                transform=ax.transAxes)
    fig.tight_layout()
    return fig


def plot_curves(curves: pd.DataFrame, rooms: tuple[str, ...]):
    """Training success per room (one panel each): the median over seeds of each algorithm, its seeds' range shaded."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(rooms), figsize=(3.2 * len(rooms), 2.8), squeeze=False)
    for ax, room in zip(axes[0], rooms):
        sub = curves[curves.room == room]
        for alg, g in sub.groupby("algorithm", sort=False):
            wide = g.pivot_table(index="episode", columns="seed", values="success_pct")
            line, = ax.plot(wide.index, wide.median(axis=1), lw=1.2, label=f"{alg} (n={wide.shape[1]})")
            ax.fill_between(wide.index, wide.min(axis=1), wide.max(axis=1), color=line.get_color(), alpha=0.15)
        ax.set_title(room, fontsize=9)
        ax.set_xlabel("episode")
        ax.set_ylim(-2, 102)
        ax.grid(alpha=0.3)
        if len(sub):
            ax.legend(fontsize=6)
    axes[0][0].set_ylabel("training success (%, rolling)")
    fig.tight_layout()
    return fig


# ----------------------------------------------------------------------------- verdict and report
def verdict(diffs: pd.DataFrame, n_finished: int, n_planned: int, limited: pd.DataFrame | None = None) -> list[str]:
    """The computed verdict, one line per statement: the status (``partial`` while runs are open), per
    curriculum the rooms where it beats DQN, loses to it, or where the data do not decide, and the cells
    reported as budget-limited."""
    status = "complete" if n_finished == n_planned else "partial"
    lines = [f"**Status: {status}.** {n_finished} of {n_planned} planned runs finished; {n_planned - n_finished} missing"
             + (" (train them with `python -m hsp_lib.rl.obstacle_study --workers N`, which resumes; `--status` gives "
                "their projected CPU-hours)." if n_finished < n_planned else ".")]
    if diffs.empty:
        lines.append("**Not decided:** no room has finished runs of both DQN and a curriculum.")
        return lines
    for comparison, g in diffs.groupby("comparison", sort=False):
        by = {k: list(g[g.decision == k].room) for k in ("holds", "reversed", "not decided")}
        words = []
        if by["holds"]:
            words.append(f"better than DQN in {', '.join(by['holds'])}")
        if by["reversed"]:
            words.append(f"worse than DQN in {', '.join(by['reversed'])}")
        if by["not decided"]:
            words.append(f"not decided in {', '.join(by['not decided'])}")
        alg = str(comparison).split(" - ")[0]
        detail = "; ".join(f"{r.room} {r.difference_pts:+.1f} pts [{r.ci_lo:+.1f}, {r.ci_hi:+.1f}], p = {r.p_permutation:.3f}"
                           f" (n = {r.n_curriculum} + {r.n_dqn})" for r in g.itertuples())
        lines.append(f"**{alg}:** greedy success {'; '.join(words)} ({detail}).")
    if limited is not None and len(limited) and limited.budget_limited.any():
        cells = [f"{r.room}/{r.algorithm}" for r in limited.itertuples() if r.budget_limited]
        lines.append(f"Budget-limited (training success still rising by more than {FLAT_PTS:g} points over the last "
                     f"tenth of episodes): {', '.join(cells)}.")
    return lines


def report_section(lines: list[str], cells: pd.DataFrame, diffs: pd.DataFrame, plan_text: str) -> str:
    """The notebook's section of ``results/paper_vs_kit.md``: the plan, the verdict, the greedy success per
    cell with its per-seed values, and the comparisons."""
    from ..kit.record import markdown_table

    out = ["## Rooms with obstacles (notebook 10)", "",
           "The paper's future work, measured: DQN, HSP-DQN with levels by path distance, HSP-gated and the reverse "
           "curriculum in rooms with moving balls (Dynamic-Obstacles) and with walls (SimpleCrossing). " + plan_text, ""]
    out += [f"- {line}" for line in lines] + [""]
    succ = cells[cells.value == "success_pct"] if len(cells) else cells
    if len(succ):
        shown = succ[["room", "algorithm", "n", "mean", "ci_lo", "ci_hi", "values"]].copy()
        shown["values"] = [" ".join(f"{v:.1f}" for v in vs) for vs in shown["values"]]
        out += ["Greedy success (% of evaluation episodes; mean over seeds, 95% bootstrap interval, per-seed values):", "",
                markdown_table(shown, floatfmt=".1f"), ""]
    if len(diffs):
        out += ["Each curriculum minus DQN (points; permutation test, exact over the seeds' splits):", "",
                markdown_table(diffs.drop(columns=["exact"]), floatfmt=".3g"), ""]
    return "\n".join(out).rstrip() + "\n"


def values_of(cells: pd.DataFrame, room: str, algorithm: str, value: str = "success_pct") -> list[Any]:
    """The per-seed values of one cell (empty when it has no finished run)."""
    sub = cells[(cells.room == room) & (cells.algorithm == algorithm) & (cells.value == value)]
    return list(sub["values"].iloc[0]) if len(sub) else []


@dataclass
class StudyAnalysis:
    """Everything the notebook shows of the study's finished runs."""

    runs: dict[str, RoomConfig]
    per_run: pd.DataFrame
    cells: pd.DataFrame
    diffs: pd.DataFrame
    limited: pd.DataFrame
    curves: pd.DataFrame
    lines: list[str]
    section: str

    @property
    def n_finished(self) -> int:
        return len(self.per_run)

    @property
    def n_missing(self) -> int:
        return len(self.runs) - len(self.per_run)


def analyse(runs: Mapping[str, RoomConfig], root: str | Path, plan_text: str = "",
            n_boot: int = stats.N_BOOT) -> StudyAnalysis:
    """The study's analysis of whatever runs of ``runs`` are finished under ``root``; the rest count as missing."""
    df = collect(runs, root)
    cells = cell_table(df, n_boot=n_boot)
    diffs = differences(df, n_boot=n_boot)
    limited = budget_limited(df)
    lines = verdict(diffs, len(df), len(runs), limited)
    section = report_section(lines, cells, diffs, plan_text)
    return StudyAnalysis(dict(runs), df, cells, diffs, limited, learning_curves(runs, root), lines, section)
