"""The study's verdict: its conclusions as sentences, each computed from the tables."""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from ...kit.style import ALGORITHM_NAMES
from .analysis import closest_reading, overall_distance
from .plan import READINGS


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



def provenance_words(provenance: pd.DataFrame) -> list[str]:
    """Each decision rule of a :func:`~hsp_lib.rl.study.analysis.provenance_table` in one sentence: the
    commit that added it and the study runs already committed then (nothing typed in: all from git)."""
    if provenance.empty:
        return [str(provenance.attrs.get("note", "no provenance (no git history)"))]
    lines = []
    for _, r in provenance[provenance.kind == "rule"].iterrows():
        if not r["commit"]:
            lines.append(f"{r['item']}: not found in the history of the Python files.")
            continue
        counts = {str(c).removeprefix("runs_"): int(r[c]) for c in provenance.columns if str(c).startswith("runs_")}
        runs = ", ".join(f"{n} {stage}" for stage, n in counts.items())
        when = ("before any 16x16 run was committed" if counts.get("16x16", 0) == 0
                else f"after {counts['16x16']} 16x16 runs were committed")
        lines.append(f"{r['item']} entered the code in {r['commit']} ({str(r['date'])[:10]}), {when} (finished study "
                     f"runs in that commit: {runs}).")
    return lines
