"""The study's verdict: its conclusions as sentences, each computed from the tables."""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from ...kit.style import ALGORITHM_NAMES
from .analysis import closest_reading, overall_distance
from .evidence import PROVENANCE_STAGES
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
    where = ("within that pooled floor, which mixes both algorithms' runs (each algorithm's own floor, in the "
             "floors table, can be far smaller)" if floor >= row.ci_lo
             else f"the paper's curves lie {row.distance_pts / floor:.1f}x that far, more than the spread between "
                  f"runs explains")
    return (f"; two kit runs of this reading lie {floor:.1f} points apart on average (what the distance would be "
            f"if the paper's run were one more run of it): {where}")


def _closest_words(distances: pd.DataFrame, stage: str, best: str) -> str:
    """Whether the closest reading's interval overlaps the runner-up's ('' if there is no runner-up)."""
    d = distances[distances.stage == stage].sort_values("distance_pts")
    if len(d) < 2:
        return ""
    a, b = d.iloc[0], d.iloc[1]
    if float(a.ci_hi) >= float(b.ci_lo):
        return (f" (closest by the point estimate only: its interval [{a.ci_lo:.1f}, {a.ci_hi:.1f}] overlaps "
                f"({b.reading})'s [{b.ci_lo:.1f}, {b.ci_hi:.1f}], so the distance does not single it out)")
    return ""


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
                 f"the paper's single run's {r.paper_pct:.2f}% (where that run falls among the seeds: the placement table)"
                 for r in g.itertuples()]
        lines.append(f"16x16, reading ({reading}), greedy success from all starts beside Table 9: " + "; ".join(parts) + ".")
    for r in od.itertuples():
        word = {"yes": "holds", "no": "is reversed", "undecided": "is not decided"}[r.ordering_holds]
        poi = (f"probability of improvement {r.p_improvement:.2f} (every resample gives it: no interval)"
               if r.p_lo == r.p_hi else f"probability of improvement {r.p_improvement:.2f} [{r.p_lo:.2f}, {r.p_hi:.2f}]")
        lines.append(f"16x16, reading ({r.reading}): HSP-DQN minus DQN greedy success {r.difference_pts:+.1f} points "
                     f"[{r.ci_lo:+.1f}, {r.ci_hi:+.1f}] ({r.n_better} and {r.n_baseline} seeds), {poi}: by the bootstrap "
                     f"interval alone the paper's ordering {word} (the permutation test in the verdict above "
                     "decides the claim).")
    best16 = closest_reading(distances, "16x16")
    if best16 is not None and best16 in set(od.reading):
        r = od[od.reading == best16].iloc[0]
        word = {"yes": "holds", "no": "does not hold (reversed)", "undecided": "is not decided"}[r.ordering_holds]
        lines.append(f"Under the reading that reproduces the paper's 16x16 curves best, ({best16}), the paper's claim {word}"
                     f"{_closest_words(distances, '16x16', best16)}.")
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
    lines.append(f"Across the {len(tested)} readings with finished 16x16 cells ({', '.join(tested)}), the conclusion by "
                 f"the bootstrap interval alone is {robust}{pending} (the permutation test in the verdict above decides "
                 "each claim).")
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
        stage = PROVENANCE_STAGES.get(str(r["item"]), "16x16")
        when = (f"before any {stage} run was committed" if counts.get(stage, 0) == 0
                else f"after {counts[stage]} {stage} runs were committed")
        lines.append(f"{r['item']} entered the code in {r['commit']} ({str(r['date'])[:10]}), {when} (finished study "
                     f"runs in that commit: {runs}).")
    return lines


# ----------------------------------------------------------------------------- the verdict in one minute
ALPHA = 0.05
"""Level of the two-sided permutation tests that decide a claim row."""
MIN_FACTORIAL_SEEDS = 5
"""The factorial answers the mechanism only when each of its four cells has at least this many seeds; before
that the verdict lists the effects so far with their seeds. A 16x16 choice's comparison is quoted in the
verdict from this many seeds a cell, too."""
EPS_MATCH = 0.0015
"""A reading's epsilon matches the paper's printed value when they differ by at most this (the tables print
three decimals)."""


def _test_kind(exact: Any) -> str:
    """``exact`` (every split of the seeds enumerated) or ``Monte Carlo`` (seeded random permutations)."""
    return "exact" if bool(exact) else "Monte Carlo"


def decide(difference: float, p: float, alpha: float = ALPHA) -> str:
    """``holds`` / ``reversed`` when the two-sided permutation test rejects equal means at ``alpha`` (by the
    sign of the difference), else ``not decided``."""
    if not np.isfinite(p) or p >= alpha:
        return "not decided"
    return "holds" if difference > 0 else "reversed"


def holm(p_values: list[float], alpha: float = ALPHA) -> list[bool]:
    """Holm's step-down correction: which of ``p_values`` still reject at family-wise level ``alpha`` when all are
    tested at once (the smallest against ``alpha / k``, the next against ``alpha / (k - 1)``, ..., stopping at the
    first that does not). A p that is not finite rejects nothing."""
    k, out = len(p_values), [False] * len(p_values)
    for rank, i in enumerate(sorted(range(k), key=lambda j: (not np.isfinite(p_values[j]), p_values[j]))):
        if not (np.isfinite(p_values[i]) and p_values[i] < alpha / (k - rank)):
            break
        out[i] = True
    return out


def _family_line(claims: list[tuple[str, float, float]]) -> str:
    """The claim lines ``(label, difference, p)`` read together: what Holm's correction over all of them keeps."""
    kept = holm([p for _, _, p in claims])
    words = [(label, decide(d, p), decide(d, p) if keep else "not decided") for (label, d, p), keep in zip(claims, kept)]
    changed = [f"{label} ({alone} alone)" for label, alone, together in words if alone != together]
    still = [f"{label}: {together}" for label, alone, together in words if together != "not decided"]
    return (f"**The claim lines together:** each above is tested at {ALPHA:g} alone; with Holm's correction for "
            f"testing all {len(claims)} at once (family-wise {ALPHA:g}), "
            + ("; ".join(still) if still else "none is decided")
            + (f"; no longer decided: {', '.join(changed)}" if changed else "; every decision stands") + ".")


def _reading(key: str, named: set[str]) -> str:
    """``(g)`` the first time with its definition, then ``(g)``."""
    if key in named or key not in READINGS:
        return f"({key})"
    named.add(key)
    return f"({key}) [{READINGS[key].name}]"


def epsilon_match(epsilon: pd.DataFrame, stage: str = "16x16") -> pd.DataFrame:
    """Per reading of ``stage``: the largest difference between the kit's epsilon and the paper's printed one
    at the first and last episode of every block (Tables 1, 2; both algorithms), and whether it is within
    :data:`EPS_MATCH`."""
    e = epsilon[(epsilon.stage == stage) & (epsilon.block != "final")] if len(epsilon) else epsilon
    rows = []
    for reading, g in (e.groupby("reading", sort=False) if len(e) else ()):
        dev = np.nanmax(np.abs(np.concatenate([(g.kit_eps_start - g.paper_eps_start).to_numpy(float),
                                               (g.kit_eps_end - g.paper_eps_end).to_numpy(float)])))
        rows.append({"stage": stage, "reading": reading, "max_abs_difference": float(dev), "matches": bool(dev <= EPS_MATCH)})
    return pd.DataFrame(rows, columns=["stage", "reading", "max_abs_difference", "matches"])


def contradictions(tests: pd.DataFrame, epsilon: pd.DataFrame, placement: pd.DataFrame,
                   stage: str = "16x16") -> pd.DataFrame:
    """Per reading of ``stage``: which of the paper's own numbers its runs contradict, each by a stated rule:
    the printed epsilon (off by more than :data:`EPS_MATCH` somewhere in Table 2); Table 9's ordering (the
    claim row decided ``reversed``); a Table 9 value (the paper's single run lies outside the range of the
    cell's seeds, below or above every one, and no seed comes within 5 points of it). (The value rule was
    written after the study's 16x16 placement table existed.)"""
    rows = []
    em = epsilon_match(epsilon, stage).set_index("reading") if len(epsilon) else pd.DataFrame()
    t_stage = tests[tests.stage == stage] if len(tests) else tests
    readings = list(dict.fromkeys([*(t_stage.reading if len(t_stage) else []), *(em.index if len(em) else [])]))
    for r in readings:
        said = []
        if len(em) and r in em.index and not bool(em.loc[r, "matches"]):
            said.append(f"the printed epsilon (up to {em.loc[r, 'max_abs_difference']:.3f} off)")
        t = tests[(tests.stage == stage) & (tests.reading == r)] if len(tests) else tests
        if len(t) and decide(float(t.difference_pts.iloc[0]), float(t.p_permutation.iloc[0])) == "reversed":
            said.append("Table 9's ordering (reversed)")
        pl = placement[(placement.stage == stage) & (placement.reading == r)] if len(placement) else placement
        for x in pl.itertuples():
            if x.paper_quantile in (0.0, 1.0) and not bool(x.seed_within_5_pts):
                where = "below" if x.paper_quantile == 0.0 else "above"
                said.append(f"Table 9's {ALGORITHM_NAMES.get(str(x.algorithm), x.algorithm)} {x.paper_pct:.2f}% ({where} "
                            f"all {int(x.n)} seeds, the nearest {x.nearest_dist_pts:.1f} points away)")
        rows.append({"stage": stage, "reading": r, "contradicts": "; ".join(said) if said else "none of these"})
    return pd.DataFrame(rows, columns=["stage", "reading", "contradicts"])


def headline(tests: pd.DataFrame, epsilon: pd.DataFrame, steps: pd.DataFrame, effects: pd.DataFrame,
             screen: pd.DataFrame, choices: pd.DataFrame, provenance: pd.DataFrame,
             progress: Mapping[str, tuple[int, int]], profile_reading: str,
             placement: pd.DataFrame | None = None, resets: pd.DataFrame | None = None) -> list[str]:
    """The study's answer in a few sentences, for the top of ``paper_vs_kit.md``; each from a table:

    ``tests`` (:func:`~hsp_lib.rl.study.evidence.hsp_minus_dqn_tests`), ``epsilon``
    (:func:`~hsp_lib.rl.study.evidence.epsilon_evidence`), ``steps``
    (:func:`~hsp_lib.rl.study.evidence.step_distance_table`), ``effects``
    (:func:`~hsp_lib.rl.study.variants.factorial_effects`), ``screen``
    (:func:`~hsp_lib.rl.study.variants.template_screen`), ``choices``
    (:func:`~hsp_lib.rl.study.variants.variant_comparisons` of the 16x16 choices stage), ``provenance``
    (:func:`~hsp_lib.rl.study.evidence.provenance_table`), ``progress`` (stage -> finished, planned runs) and
    ``placement`` (:func:`~hsp_lib.rl.study.evidence.paper_run_placement`, for :func:`contradictions`),
    ``resets`` (:func:`~hsp_lib.rl.study.variants.resets_by_reading`).
    A claim row is decided by the two-sided permutation test at :data:`ALPHA`."""
    named: set[str] = set()
    lines = []
    open_total = sum(p - f for f, p in progress.values())
    lines.append("**Status: " + ("complete" if not open_total else "partial") + ".** " + "; ".join(
        f"{stage} {f}/{p} runs finished" for stage, (f, p) in progress.items()) + ".")
    t16 = tests[tests.stage == "16x16"] if len(tests) else tests
    family: list[tuple[str, float, float]] = []  # every claim line decided below: (label, difference, p)
    if len(t16):
        parts = []
        for r in t16.itertuples():
            family.append((f"({r.reading})", float(r.difference_pts), float(r.p_permutation)))
            word = decide(float(r.difference_pts), float(r.p_permutation))
            test = _test_kind(r.exact)
            parts.append(f"under {_reading(str(r.reading), named)}: {r.difference_pts:+.1f} points [{r.ci_lo:+.1f}, "
                         f"{r.ci_hi:+.1f}], p = {r.p_permutation:.3f} ({test}; {r.n_better} HSP-DQN, {r.n_baseline} DQN "
                         f"seeds): **{word}**")
        lines.append("**The paper's claim** (Table 9: HSP-DQN's greedy policy succeeds from more of the 780 16x16 starts "
                     "than DQN's), HSP-DQN minus DQN greedy success with its 95% bootstrap interval and the two-sided "
                     f"permutation test at {ALPHA:g} (exact where every split of the seeds can be enumerated, else "
                     "100,000 seeded permutations): " + "; ".join(parts) + ".")
    em = epsilon_match(epsilon)
    if len(em):
        match = [str(r) for r in em[em.matches].reading]
        other = em[~em.matches]
        words = (f"the paper's printed epsilon (every block of Table 2, and its stated final 0.018 for DQN and 0.178 for "
                 f"HSP-DQN) is what {', '.join(_reading(r, named) for r in match)} give{'s' if len(match) == 1 else ''} "
                 f"(within {EPS_MATCH:g})" if match else "no reading gives the paper's printed epsilon")
        if len(other):
            words += "; " + ", ".join(f"{_reading(str(r.reading), named)} is up to {r.max_abs_difference:.3f} off"
                                      for r in other.itertuples())
        s16 = steps[steps.stage == "16x16"] if len(steps) else steps
        s8 = steps[steps.stage == "8x8"] if len(steps) else steps
        if len(s8) or len(s16):
            def fmt(t: pd.DataFrame) -> str:
                return ", ".join(f"{_reading(str(r.reading), named)} {r.step_distance_pct:.0f}% "
                                 f"[{r.ci_lo:.0f}, {r.ci_hi:.0f}]" for r in t.sort_values("step_distance_pct").itertuples())
            words += ("; but the tables' step counts per block (how long episodes were, so how greedy the agent was) lie, "
                      "as a mean relative difference, " + "; ".join(
                          f"on {name}: {fmt(t)}" for name, t in (("8x8", s8), ("16x16", s16)) if len(t)))
        lines.append("**The paper's own numbers disagree on when epsilon decays:** " + words + ".")
    if placement is not None:
        c = contradictions(tests, epsilon, placement)
        if len(c):
            lines.append("**Which of the paper's own numbers each reading contradicts** (16x16): " + "; ".join(
                f"{_reading(str(r.reading), named)}: {r.contradicts}" for r in c.itertuples()) + ".")
    if len(effects):
        e = effects.set_index("effect")
        whole = e.iloc[0]
        if bool(whole.complete) and int(whole.min_seeds) >= MIN_FACTORIAL_SEEDS:
            def eff(i: int) -> str:
                r = effects.iloc[i]
                return f"{r.estimate_pts:+.1f} [{r.ci_lo:+.1f}, {r.ci_hi:+.1f}]"
            lines.append(f"**The mechanism** (2x2 factorial under {_reading(profile_reading, named)}): HSP-DQN minus DQN "
                         f"{eff(0)} points splits into the start curriculum alone {eff(1)} and the epsilon resets on top "
                         f"{eff(2)}; the resets given to DQN change it by {eff(4)}; interaction {eff(7)} "
                         "(bootstrap intervals; permutation p-values in the factorial table).")
        else:
            have = [r for r in effects.iloc[1:].itertuples()  # row 0, HSP-DQN - DQN, is the claim line's
                    if np.isfinite(r.estimate_pts) and r.p_permutation]
            so_far = ("; so far, from the cells with runs: " + "; ".join(
                f"{r.effect.strip()} {r.estimate_pts:+.1f} points [{r.ci_lo:+.1f}, {r.ci_hi:+.1f}] (seeds {r.n}, "
                f"p = {r.p_permutation})" for r in have) if have else "")
            lines.append(f"**The mechanism** (2x2 factorial under {_reading(profile_reading, named)}): not answered yet, "
                         f"a cell has fewer than {MIN_FACTORIAL_SEEDS} finished seeds (see the status line){so_far}.")
    if resets is not None and len(resets):
        rows = resets[resets.comparison == "dqn with resets - dqn"]
        if len(rows):
            def part(r) -> str:
                under = f"under {_reading(str(r.reading), named)}"
                if min(int(k) for k in str(r.n).split("/")) < MIN_FACTORIAL_SEEDS:  # too few seeds for an interval
                    return f"{under} not answered yet (seeds {r.n}; at least {MIN_FACTORIAL_SEEDS} a cell)"
                return (f"{under} {r.difference_pts:+.1f} points [{r.ci_lo:+.1f}, {r.ci_hi:+.1f}], "
                        f"p = {r.p_permutation:.3f} ({_test_kind(r.exact)}; seeds {r.n})")
            parts = [part(r) for r in rows.itertuples()]
            lines.append("**HSP's epsilon resets given to DQN, per epsilon reading** (16x16; the cell under (a) was "
                         "added after seeing the factorial, post hoc): " + "; ".join(parts) + ".")
    if len(screen) and bool(screen.screened.any()):
        done = screen[screen.screened]
        carried = sorted(set(done.loc[done.carried, "variant"]))
        out = sorted(set(done.loc[~done.carried, "variant"]))
        lines.append("**The Keras template's own choices** (8x8 screen, each against the profile's reading, margin "
                     f"+-{float(screen.attrs.get('margin', np.nan)):g} points): "
                     + (f"ruled out: {', '.join(out)}; " if out else "") + (f"carried to 16x16: {', '.join(carried)}"
                                                                          if carried else "none carried") + ".")
    if len(choices):
        def part(r) -> str:
            if min(int(k) for k in str(r.n).split("/")) < MIN_FACTORIAL_SEEDS:  # an interval from so few seeds says nothing
                return f"{r.variant}, {r.comparison}: not answered yet (seeds {r.n}; at least {MIN_FACTORIAL_SEEDS} a cell)"
            claim = r.comparison == "hsp-dqn - dqn under the variant"  # the paper's claim, under this choice
            if claim:
                family.append((f"({profile_reading}) with {r.variant}", float(r.difference_pts), float(r.p_permutation)))
            return (f"{r.variant}, {r.comparison}: {r.difference_pts:+.1f} [{r.ci_lo:+.1f}, {r.ci_hi:+.1f}], p = "
                    f"{r.p_permutation:.3f} ({_test_kind(r.exact)}; n {r.n})"
                    + (f": the claim **{decide(r.difference_pts, r.p_permutation)}**" if claim else ""))
        lines.append("**16x16 under the template's choices:** " + "; ".join(part(r) for r in choices.itertuples()) + ".")
    if len(family) > 1:
        lines.append(_family_line(family))
    if not provenance.empty:
        prof = provenance[provenance.item.str.startswith("PROFILE_READING")]
        if len(prof) and prof.iloc[0]["commit"]:
            p = prof.iloc[0]
            lines.append(f"**Chosen after seeing results:** {_reading(profile_reading, named)} became the paper profile's "
                         f"reading in {p['commit']} ({str(p['date'])[:10]}), when {int(p.get('runs_16x16', 0))} 16x16 "
                         "runs were already committed: a post hoc choice (the provenance table below gives every "
                         "reading and rule).")
    return lines
