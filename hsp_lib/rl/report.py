"""Notebook 03's section of ``results/paper_vs_kit.md``: training (notebook 02's runs) and greedy
evaluation (notebook 03) beside the paper's Tables 1, 2, 8 and 9, goal anywhere (Section 5.4), and the
paper against itself.

Every kit number is read from the runs (``log.csv.gz``, ``summary.json``) or from the notebook's
greedy results; every paper number from ``data/paper_results.json``. The runner joins the sections
(:func:`hsp_lib.kit.notebooks.write_report`).
"""
from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..kit.record import markdown_table
from . import evaluation as ev
from . import gridworld as gw
from .rundir import run_name


def ratio_str(x: float | None) -> str:
    return "undefined (no start solved)" if x is None else f"{x:.3f}"


def kit_blocks(runs_root: Path, size: int, algo: str, seeds: Sequence[int]) -> tuple[list[pd.DataFrame], list[pd.DataFrame]]:
    """Per seed: the run's per-block table (the paper's blocks, cut to the run's episodes) and its log."""
    logs = [pd.read_csv(runs_root / run_name(size, algo, s) / "log.csv.gz") for s in seeds]
    tabs = [ev.block_table(l, ev.paper_blocks(int(l.episode.max()))) for l in logs]
    return tabs, logs


def _summary(runs_root: Path, size: int, algo: str, seed: int) -> dict[str, Any]:
    return json.loads((runs_root / run_name(size, algo, seed) / "summary.json").read_text())


def evaluation_section(runs_root: str | Path, results: Mapping[str, pd.DataFrame], *, sizes: Sequence[int],
                       algorithms: Sequence[str], seeds: Sequence[int], runs_of: Mapping[int, Sequence[str]],
                       comparisons: Mapping[str, Mapping[str, Any]], zone_result: Mapping[str, Any] | None,
                       paper: Mapping[str, Any] | None = None) -> str:
    """Notebook 03's Markdown section: ``results`` (run name -> greedy results from every start, as
    :func:`~hsp_lib.rl.evaluation.evaluate` gives them), ``comparisons`` (grid -> the seed-mean
    :func:`~hsp_lib.rl.evaluation.path_comparison`), ``zone_result`` (:func:`~hsp_lib.rl.zones.verify`
    with the model and the BFS policy's count; None when not run); the runs are read from ``runs_root``."""
    runs_root = Path(runs_root)
    if paper is None:
        paper = json.loads(ev.PAPER_RESULTS.read_text())
    lines = ["## Training and greedy evaluation, paper profile (notebooks 02 and 03)", "",
             f"Seeds: {list(seeds)}. With more than one seed, kit values are means with a 95% bootstrap interval. "
             + ("One seed is a worked example, not the result: the same tables over the study's seeds of the profile's "
                "reading follow this section's seed-0 tables. " if len(seeds) == 1 else "")
             + "Notebook 08's study gives the multi-seed answer under each reading of the open choices.", ""]
    for size, tname in ((8, "table1_8x8"), (16, "table2_16x16")):
        if size not in sizes:
            continue
        lines += [f"## Table {1 if size == 8 else 2}: training per episode block, {size}x{size}", ""]
        for algo in ("dqn", "hsp-dqn"):
            if algo not in algorithms:
                continue
            tabs, logs = kit_blocks(runs_root, size, algo, seeds)
            p = paper[tname][algo]
            n = min(len(p["blocks"]), len(tabs[0]))
            rows = pd.DataFrame({
                "episodes": tabs[0].episodes[:n],
                "paper steps": p["total_steps"][:n],
                "kit steps": [ev.mean_ci_str([t.total_steps.iloc[i] for t in tabs]) for i in range(n)],
                "paper success %": p["success_rate_pct"][:n],
                "kit success %": [ev.mean_ci_str([t.success_rate_pct.iloc[i] for t in tabs]) for i in range(n)],
            })
            total = [int(l.steps.sum()) for l in logs]
            lines += [f"**{algo}**: total steps paper {p['total']}, kit {ev.mean_ci_str(total)}; "
                      f"average steps per episode paper {p['avg_steps']}, kit {ev.mean_ci_str([t / len(l) for t, l in zip(total, logs)])}", "",
                      markdown_table(rows), ""]
    if 16 in sizes:
        lines += ["## Table 8: training cost, 16x16", "", "| algorithm | paper steps | paper hours | kit steps | kit minutes |", "|---|---|---|---|---|"]
        for algo in ("dqn", "hsp-dqn"):
            if algo in algorithms:
                sums = [_summary(runs_root, 16, algo, s) for s in seeds]
                p = paper["table8_16x16"][algo]
                lines.append(f"| {algo} | {p['total_steps']} | {p['training_hours']} | {ev.mean_ci_str([s['env_steps'] for s in sums])} | "
                             f"{ev.mean_ci_str([s['wall_s'] / 60 for s in sums])} |")
        lines += ["", f"Paper machine: {paper['table8_16x16']['machine']}. Kit machine: see `results/tables/table8_training_time.md`.", ""]
        lines += ["## Table 9: greedy success from all 780 starts, 16x16", "", "| algorithm | paper succeeded | paper % | kit succeeded | kit % |", "|---|---|---|---|---|"]
        for algo in ("dqn", "hsp-dqn"):
            if algo in algorithms:
                per = [results[run_name(16, algo, s)] for s in seeds]
                p = paper["table9_16x16"][algo]
                lines.append(f"| {algo} | {p['succeeded']} | {p['success_rate_pct']} | {ev.mean_ci_str([q.success.sum() for q in per])} | "
                             f"{ev.mean_ci_str([100 * q.success.mean() for q in per])} |")
        if "16x16" in comparisons:
            c = comparisons["16x16"]
            lines += ["", f"HSP-DQN path shorter than DQN's: paper {paper['hsp_shorter_than_dqn_pct']}%, kit {c['b_shorter_pct']:.1f}% "
                      f"(equal {c['equal_pct']:.1f}%). Kit path length over the BFS optimum on solved starts: "
                      f"DQN {ratio_str(c['a_over_optimal'])}, HSP-DQN {ratio_str(c['b_over_optimal'])}."]
    if zone_result:
        lines += ["", "## Goal anywhere (Section 5.4)", "",
                  f"Zone mapping with `{zone_result['model']}`: arrived in {zone_result['arrived']} of {zone_result['conditions']} conditions "
                  f"({zone_result['goals']} goal cells x 780 robot states); the BFS-optimal policy through the same mapping: "
                  f"{zone_result['bfs_policy_arrived']} of {zone_result['conditions']}. Paper: all 152,880 claimed."]
    if zone_result is not None or 16 in sizes:
        # The paper's own inconsistency, from its own numbers: Section 5.4 claims every one of the 196 x 780
        # conditions succeeds, but its Table 9 lists starts from which HSP-DQN fails with the goal in the corner.
        failed = paper["table9_16x16"]["hsp-dqn"]["failed"]
        n_goals, n_states = 14 * 14, len(gw.start_states(16))
        lines += ["", "## The paper against itself: Section 5.4 and Table 9", "",
                  f"Section 5.4 claims success in all {n_goals * n_states:,} conditions ({n_goals} goal cells x {n_states} robot "
                  f"states). Its Table 9 lists {failed} of the {n_states} starts from which HSP-DQN fails with the goal in the "
                  f"corner, and the corner goal is one of the {n_goals}, so at least {failed} of the {n_goals * n_states:,} "
                  "conditions fail by the paper's own numbers."]
    if 16 in sizes and {"dqn", "hsp-dqn"} <= set(runs_of[16]):
        # The single-profile comparison, computed from the numbers above; notebook 08 gives the multi-seed verdict.
        rate = {a: float(np.mean([100 * results[run_name(16, a, s)].success.mean() for s in seeds])) for a in ("dqn", "hsp-dqn")}
        steps = {a: float(np.mean([_summary(runs_root, 16, a, s)["env_steps"] for s in seeds])) for a in ("dqn", "hsp-dqn")}
        lines += ["", f"## Table 9's ordering under the paper profile ({len(seeds)} seed{'s' if len(seeds) > 1 else ''})", "",
                  f"- Greedy success on 16x16: paper HSP-DQN {paper['table9_16x16']['hsp-dqn']['success_rate_pct']}%, DQN "
                  f"{paper['table9_16x16']['dqn']['success_rate_pct']}%; kit HSP-DQN {rate['hsp-dqn']:.2f}%, DQN "
                  f"{rate['dqn']:.2f}%: HSP-DQN {'above' if rate['hsp-dqn'] > rate['dqn'] else 'not above'} DQN.",
                  f"- Training steps: paper HSP-DQN {paper['table8_16x16']['hsp-dqn']['total_steps']:,}, DQN "
                  f"{paper['table8_16x16']['dqn']['total_steps']:,}; kit HSP-DQN {steps['hsp-dqn']:,.0f}, DQN "
                  f"{steps['dqn']:,.0f}: HSP-DQN {'fewer' if steps['hsp-dqn'] < steps['dqn'] else 'not fewer'}.",
                  "- Too few seeds for a verdict: see the open-choice study (notebook 08) below."]
    return "\n".join(lines) + "\n"


def _spread(values: Sequence[float], fmt: str = ".1f") -> tuple[str, str]:
    """``mean [95% CI]`` and ``min - max`` of per-seed values."""
    v = np.asarray(values, float)
    return ev.mean_ci_str(v), f"{v.min():{fmt}} - {v.max():{fmt}}"


def seed_distribution_section(df: pd.DataFrame, reading: str, reading_name: str,
                              paper: Mapping[str, Any] | None = None) -> str:
    """The paper profile's Tables 1, 2, 8 and 9 as distributions over seeds: the study's finished runs of the
    profile's ``reading`` (``df``: :func:`hsp_lib.rl.study.collect` rows of stages ``8x8`` and ``16x16``,
    with their ``block <a-b>`` and ``steps <a-b>`` columns), per block and algorithm the mean with its 95%
    bootstrap interval and the range over seeds, and Table 9's per-seed values. Empty string without runs."""
    if paper is None:
        paper = json.loads(ev.PAPER_RESULTS.read_text())
    if df.empty:
        return ""
    lines = [f"## Tables 1, 2, 8 and 9 over seeds: the study's runs of the paper profile's reading ({reading})", "",
             f"Reading ({reading}): {reading_name}. The seed-0 tables above are one draw of these distributions "
             "(a worked example); these are the result, from every finished study run of the profile's reading "
             "(notebook 08 trains them). On another CPU the same seed gives other bits, so only distributions "
             "over seeds travel between machines.", ""]
    for stage, size, tname, number in (("8x8", 8, "table1_8x8", 1), ("16x16", 16, "table2_16x16", 2)):
        sub = df[(df.stage == stage) & (df.reading == reading)]
        for algo in ("dqn", "hsp-dqn"):
            g = sub[sub.algorithm == algo]
            if g.empty:
                continue
            p = paper[tname][algo]
            labels = list(ev.paper_block_curve(size, algo).index)
            rows = []
            for i, lab in enumerate(labels):
                if f"block {lab}" not in g.columns or g[f"block {lab}"].isna().any():
                    continue
                st, sr = _spread(g[f"steps {lab}"], ".0f"), _spread(g[f"block {lab}"])
                rows.append({"episodes": lab, "paper steps": p["total_steps"][i], "kit steps, mean [95% CI]": st[0],
                             "kit steps, range": st[1], "paper success %": p["success_rate_pct"][i],
                             "kit success %, mean [95% CI]": sr[0], "kit success %, range": sr[1]})
            lines += [f"**Table {number}, {size}x{size}, {algo}**, {len(g)} seeds:", "", markdown_table(pd.DataFrame(rows)), ""]
    sub = df[(df.stage == "16x16") & (df.reading == reading)]
    if not sub.empty:
        rows8, rows9 = [], []
        for algo in ("dqn", "hsp-dqn"):
            g = sub[sub.algorithm == algo].sort_values("seed")
            if g.empty:
                continue
            steps, hours = _spread(g.train_steps, ".0f"), _spread(g.wall_s / 60, ".0f")
            rows8.append({"algorithm": algo, "seeds": len(g), "paper steps": paper["table8_16x16"][algo]["total_steps"],
                          "kit steps, mean [95% CI]": steps[0], "kit steps, range": steps[1],
                          "kit minutes, mean [95% CI]": hours[0], "kit minutes, range": hours[1]})
            rate = _spread(g.success_pct)
            rows9.append({"algorithm": algo, "seeds": len(g), "paper %": paper["table9_16x16"][algo]["success_rate_pct"],
                          "kit %, mean [95% CI]": rate[0], "kit %, range": rate[1],
                          "kit % per seed": " ".join(f"{v:.0f}" for v in g.success_pct),
                          "seeds >= 90%": f"{int((g.success_pct >= 90).sum())} of {len(g)}"})
        lines += ["**Table 8, 16x16** (training cost; minutes on the machines the runs record, often two runs at a time):", "",
                  markdown_table(pd.DataFrame(rows8)), "",
                  "**Table 9, 16x16** (greedy success from all 780 starts):", "", markdown_table(pd.DataFrame(rows9)), ""]
    return "\n".join(lines) + "\n"
