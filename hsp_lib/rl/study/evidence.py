"""The reviewer's questions about the study's answer: small-n tests of HSP-DQN against DQN, solved shares,
the paper's single run among the seeds, per-algorithm distance floors, the distance on the tables' step
counts, the paper's epsilon evidence, the provenance of each reading and rule, and the claim table."""
from __future__ import annotations

import json
import subprocess
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ...kit import stats
from .. import evaluation as ev
from ..agent import DQNConfig
from ..rundir import split_runs
from .analysis import CELL, greedy_vs_paper, paper_algorithms, paper_curve, paper_curve_groups, plain
from .plan import VARIANT_STAGES


# ----------------------------------------------------------------------------- the reviewer's questions
def _size_of(stage: str) -> int:
    return int(str(stage).split("x")[0])


def hsp_minus_dqn_tests(df: pd.DataFrame, better: str = "hsp-dqn", baseline: str = "dqn",
                        sizes: Iterable[int] = (16, 8), n_boot: int = stats.N_BOOT) -> pd.DataFrame:
    """Per stage and reading of the given grid sizes with both algorithms finished: greedy success of
    ``better`` minus ``baseline`` (points) with its bootstrap interval (:func:`~hsp_lib.kit.stats.difference`),
    the two-sided permutation p-value of the difference in means (:func:`~hsp_lib.kit.stats.permutation_test`:
    exact over every split of the seeds where that is feasible, ``exact`` says which), and each group's
    mean and IQM with the IQM's bootstrap interval. Larger grids first."""
    df = plain(df)
    rows = []
    order = {s: i for i, s in enumerate(sizes)}
    for (stage, reading), g in df.groupby(["stage", "reading"], sort=False):
        size = int(g["size"].iloc[0])
        if size not in order:
            continue
        x = g[g.algorithm == better].success_pct.to_numpy(float)
        y = g[g.algorithm == baseline].success_pct.to_numpy(float)
        if len(x) == 0 or len(y) == 0:
            continue
        d = stats.difference(x, y, n_boot=n_boot)
        p = stats.permutation_test(x, y)
        ix, iy = stats.bootstrap_interval(x, "iqm", n_boot=n_boot), stats.bootstrap_interval(y, "iqm", n_boot=n_boot)
        rows.append({"stage": stage, "reading": reading, "size": size, "comparison": f"{better} - {baseline}",
                     "n_better": len(x), "n_baseline": len(y), "mean_better": float(x.mean()),
                     "mean_baseline": float(y.mean()), "difference_pts": d.estimate, "ci_lo": d.lo, "ci_hi": d.hi,
                     "p_permutation": p.p_value, "exact": p.exact,
                     "iqm_better": ix.estimate, "iqm_better_lo": ix.lo, "iqm_better_hi": ix.hi,
                     "iqm_baseline": iy.estimate, "iqm_baseline_lo": iy.lo, "iqm_baseline_hi": iy.hi,
                     "_order": order[size]})
    cols = ["stage", "reading", "size", "comparison", "n_better", "n_baseline", "mean_better", "mean_baseline",
            "difference_pts", "ci_lo", "ci_hi", "p_permutation", "exact", "iqm_better", "iqm_better_lo",
            "iqm_better_hi", "iqm_baseline", "iqm_baseline_lo", "iqm_baseline_hi"]
    if not rows:
        return pd.DataFrame(columns=cols)
    out = pd.DataFrame(rows).sort_values(["_order", "stage", "reading"], kind="stable")
    return out[cols].reset_index(drop=True)


def solved_share(df: pd.DataFrame, threshold: float = 90.0, level: float = 0.95) -> pd.DataFrame:
    """Per cell (stage, reading, algorithm): the seeds whose greedy policy succeeds from at least
    ``threshold`` percent of the starts, ``k`` of ``n``, as a share with its exact (Clopper-Pearson)
    interval, in percent. With few seeds the interval is wide: 5 of 5 still allows a 52% failure rate."""
    df = plain(df)
    rows = []
    for (stage, reading, algo), g in df.groupby(CELL, sort=False):
        v = g.success_pct.to_numpy(float)
        k, n = int((v >= threshold).sum()), len(v)
        ci = stats.clopper_pearson(k, n, level)
        rows.append({"stage": stage, "reading": reading, "algorithm": algo, "threshold_pct": float(threshold),
                     "solved": k, "n": n, "share_pct": 100 * ci.estimate, "cp_lo_pct": 100 * ci.lo,
                     "cp_hi_pct": 100 * ci.hi})
    return pd.DataFrame(rows, columns=None if rows else [*CELL, "threshold_pct", "solved", "n", "share_pct",
                                                         "cp_lo_pct", "cp_hi_pct"])


def paper_run_placement(df: pd.DataFrame, tol: float = 5.0, n_boot: int = stats.N_BOOT) -> pd.DataFrame:
    """Per 16x16 cell of the paper's algorithms (Table 9 gives DQN and HSP-DQN): where the paper's single
    greedy result falls among the cell's per-seed values: its quantile (:func:`~hsp_lib.kit.stats.quantile_of`),
    the nearest seed's value and distance, whether any seed lies within ``tol`` points; beside it the mean's
    95% interval and :func:`greedy_vs_paper`'s ``paper_in_ci`` flag. The paper's number is one run, so the
    question is whether it is a plausible draw from the seeds, not whether it lies near their mean: a
    spread cell can hold the paper's run among its seeds with the paper far outside the mean's interval."""
    df = plain(df)
    sub = df[(df["size"] == 16) & df.algorithm.isin(paper_algorithms(16))]
    cols = ["stage", "reading", "algorithm", "n", "paper_pct", "paper_quantile", "nearest_seed_pct", "nearest_dist_pts",
            f"seed_within_{tol:g}_pts", "mean", "ci_lo", "ci_hi", "min", "max", "paper_in_ci"]
    if sub.empty:
        return pd.DataFrame(columns=cols)
    g = greedy_vs_paper(stats.summarize_cells(sub, "success_pct", CELL, n_boot=n_boot))
    rows = []
    for r in g.itertuples():
        v = sub[(sub.stage == r.stage) & (sub.reading == r.reading) & (sub.algorithm == r.algorithm)].success_pct
        near, dist, within = stats.nearest_within(float(r.paper_pct), v, tol)
        rows.append({"stage": r.stage, "reading": r.reading, "algorithm": r.algorithm, "n": int(r.n),
                     "paper_pct": float(r.paper_pct), "paper_quantile": stats.quantile_of(float(r.paper_pct), v),
                     "nearest_seed_pct": near, "nearest_dist_pts": dist, f"seed_within_{tol:g}_pts": within,
                     "mean": float(r.mean), "ci_lo": float(r.ci_lo), "ci_hi": float(r.ci_hi),
                     "min": float(r.min), "max": float(r.max), "paper_in_ci": r.paper_in_ci})
    return pd.DataFrame(rows, columns=cols)


def _paper_curves(g: pd.DataFrame) -> tuple[dict[str, pd.DataFrame], dict[str, pd.Series]]:
    """One stage and reading's runs: per paper algorithm with runs, the per-seed block success over the
    paper's blocks the runs cover, and the paper's curve on those blocks (as :func:`distance_table`)."""
    size, episodes = int(g["size"].iloc[0]), int(g["episodes"].iloc[0])
    curves, refs = {}, {}
    for algo in paper_algorithms(size):
        a = g[g.algorithm == algo]
        ref = paper_curve(size, algo, episodes)
        if a.empty or ref.empty:
            continue
        curves[algo] = a[list(ref.index)].reset_index(drop=True)
        refs[algo] = ref
    return curves, refs


def distance_floors_by_algorithm(df: pd.DataFrame) -> pd.DataFrame:
    """Per stage, reading and paper algorithm: the distance to the paper's blocks (the mean over seeds of
    each seed's mean |kit - paper|, points) beside that algorithm's own seed-to-seed floor
    (:func:`~hsp_lib.kit.stats.seed_to_seed_distance` of its seeds alone) and the pooled floor
    :func:`distance_table` reports (the mean of the algorithms' floors). ``ratio``: distance over the
    algorithm's own floor (near 1: as close as one paper run allows; well above: a real difference)."""
    df = plain(df)
    rows = []
    for (stage, reading), g in df.groupby(["stage", "reading"], sort=False):
        curves, refs = _paper_curves(g)
        if set(curves) != set(paper_algorithms(int(g["size"].iloc[0]))):
            continue
        pooled = stats.seed_to_seed_distance(curves)
        for algo, c in curves.items():
            dist = float(np.abs(c.to_numpy(float) - refs[algo].to_numpy(float)).mean(axis=1).mean())
            floor = stats.seed_to_seed_distance(c)
            rows.append({"stage": stage, "reading": reading, "algorithm": algo, "n": len(c), "distance_pts": dist,
                         "floor_pts": floor, "ratio": dist / floor if floor > 0 else float("nan"),
                         "pooled_floor_pts": pooled})
    return pd.DataFrame(rows, columns=None if rows else ["stage", "reading", "algorithm", "n", "distance_pts",
                                                         "floor_pts", "ratio", "pooled_floor_pts"])


def paper_epsilon(size: int, algorithm: str) -> pd.DataFrame:
    """The paper's epsilon per training block (the 'Epsilon-greedy' rows of Tables 1 and 2, as
    ``data/paper_results.json`` transcribes them): block (the kit's labels), first and last episode,
    epsilon at the block's start and end."""
    key = {8: "table1_8x8", 16: "table2_16x16"}[size]
    table = json.loads(ev.PAPER_RESULTS.read_text())[key][algorithm]
    labels = list(paper_curve(size, algorithm).index)
    rows = []
    for label, (start, end) in zip(labels, table["epsilon"]):
        a, b = (int(v) for v in label.removeprefix("block ").split("-"))
        rows.append({"block": label.removeprefix("block "), "first": a, "last": b,
                     "paper_eps_start": float(start), "paper_eps_end": float(end)})
    return pd.DataFrame(rows)


def epsilon_evidence(runs: Mapping[str, DQNConfig], root: str | Path, sizes: Iterable[int] = (16, 8)) -> pd.DataFrame:
    """The paper's printed epsilon per block (Tables 1, 2) beside the epsilon the kit's logs show at the same
    episodes: per stage, reading and paper algorithm of the finished runs, and per block, the mean (and
    range) over seeds of the logged epsilon at the block's first and last episode; a last row per cell,
    ``final``, sets the paper's epsilon at the end of training beside the mean of the runs'
    ``summary.json`` ``final_epsilon``. Only blocks the runs reach."""
    root = Path(root)
    finished, _ = split_runs(runs, root)
    want = set(sizes)
    logs: dict[tuple[str, str, str, int], list[tuple[pd.Series, float]]] = {}
    for name in finished:
        cfg = runs[name]
        if cfg.size not in want or cfg.algorithm not in paper_algorithms(cfg.size):
            continue
        stage, reading = name.split("/")[:2]
        log = pd.read_csv(root / name / "log.csv.gz", usecols=["episode", "epsilon"]).set_index("episode").epsilon
        final = float(json.loads((root / name / "summary.json").read_text()).get("final_epsilon", float("nan")))
        logs.setdefault((stage, reading, cfg.algorithm, cfg.size), []).append((log, final))
    rows = []
    order = {s: i for i, s in enumerate(sizes)}
    for (stage, reading, algo, size), items in sorted(logs.items(), key=lambda kv: (order[kv[0][3]], kv[0][:3])):
        pe = paper_epsilon(size, algo)
        last_ep = min(int(log.index.max()) for log, _ in items)
        for b in pe.itertuples():
            if b.last > last_ep:
                continue
            first = np.array([float(log.loc[b.first]) for log, _ in items])
            last = np.array([float(log.loc[b.last]) for log, _ in items])
            rows.append({"stage": stage, "reading": reading, "algorithm": algo, "block": b.block, "n": len(items),
                         "paper_eps_start": b.paper_eps_start, "kit_eps_start": float(first.mean()),
                         "kit_eps_start_min": float(first.min()), "kit_eps_start_max": float(first.max()),
                         "paper_eps_end": b.paper_eps_end, "kit_eps_end": float(last.mean()),
                         "kit_eps_end_min": float(last.min()), "kit_eps_end_max": float(last.max())})
        finals = np.array([f for _, f in items])
        covered = pe[pe["last"] <= last_ep]
        rows.append({"stage": stage, "reading": reading, "algorithm": algo, "block": "final", "n": len(items),
                     "paper_eps_start": float("nan"), "kit_eps_start": float("nan"), "kit_eps_start_min": float("nan"),
                     "kit_eps_start_max": float("nan"),
                     "paper_eps_end": float(covered.paper_eps_end.iloc[-1]) if len(covered) else float("nan"),
                     "kit_eps_end": float(np.nanmean(finals)), "kit_eps_end_min": float(np.nanmin(finals)),
                     "kit_eps_end_max": float(np.nanmax(finals))})
    cols = ["stage", "reading", "algorithm", "block", "n", "paper_eps_start", "kit_eps_start", "kit_eps_start_min",
            "kit_eps_start_max", "paper_eps_end", "kit_eps_end", "kit_eps_end_min", "kit_eps_end_max"]
    return pd.DataFrame(rows, columns=cols)


def paper_steps(size: int, algorithm: str) -> pd.Series:
    """The paper's total steps per training block (Tables 1, 2), indexed ``steps <a-b>`` (the kit's block labels)."""
    curve = ev.paper_block_curve(size, algorithm)
    key = {8: "table1_8x8", 16: "table2_16x16"}[size]
    steps = json.loads(ev.PAPER_RESULTS.read_text())[key][algorithm]["total_steps"]
    return pd.Series([float(v) for v in steps], index=[f"steps {b}" for b in curve.index], name=f"paper {algorithm}")


def step_distance_table(df: pd.DataFrame, n_boot: int = stats.N_BOOT) -> pd.DataFrame:
    """Per stage and reading: how far the kit's total steps per training block lie from the paper's (Tables 1,
    2), as the mean over blocks and both of the paper's algorithms of ``|kit - paper| / paper``, in percent,
    with its stratified bootstrap interval over seeds and the reading's own seed-to-seed floor on the same
    scale (beside :func:`~hsp_lib.rl.study.analysis.distance_table`'s success distance). The step counts say
    how long episodes were, so how greedy the agent was: the evidence on when epsilon decays."""
    def steps(g: pd.DataFrame, algo: str, size: int, episodes: int) -> tuple[pd.DataFrame, pd.Series] | None:
        ref = paper_steps(size, algo)
        ref = ref[[c in g.columns and int(c.split("-")[1]) <= episodes for c in ref.index]]
        if ref.empty:
            return None
        return (100 * g[list(ref.index)].astype(float) / ref).reset_index(drop=True), pd.Series(100.0, index=ref.index)

    rows = []
    for stage, reading, size, episodes, curves, refs in paper_curve_groups(df, steps):
        cd = stats.curve_distance(curves, refs, n_boot=n_boot)
        row: dict[str, Any] = {"stage": stage, "reading": reading, "size": size, "episodes": episodes,
                               "step_distance_pct": cd.distance.estimate, "ci_lo": cd.distance.lo,
                               "ci_hi": cd.distance.hi, "floor_pct": stats.seed_to_seed_distance(curves)}
        for algo in curves:
            row[f"kit_over_paper_{algo}"] = float(curves[algo].to_numpy().mean() / 100)
        rows.append(row)
    return pd.DataFrame(rows, columns=None if rows else ["stage", "reading", "size", "episodes", "step_distance_pct",
                                                          "ci_lo", "ci_hi", "floor_pct"])


def reading_differences(df: pd.DataFrame, n_boot: int = stats.N_BOOT) -> pd.DataFrame:
    """Every reading against every other, per stage, with intervals: the difference of their distances to the
    paper's training blocks (points; per-seed distances with the paper's algorithms as strata, as in
    :func:`~hsp_lib.rl.study.analysis.distance_table`) and, per algorithm, of their greedy success (points).
    ``first - second`` for readings in the order they appear; a negative distance difference means the first
    is closer to the paper. ``excludes_0``: the 95% interval lies on one side of 0."""
    from .analysis import _seed_distances

    df = plain(df)
    rows = []
    for stage, g in df.groupby("stage", sort=False):
        readings = list(dict.fromkeys(g.reading))
        dists = {r: _seed_distances(g[g.reading == r]) for r in readings}
        for i, r1 in enumerate(readings):
            for r2 in readings[i + 1:]:
                d1, d2 = dists[r1], dists[r2]
                if set(d1) == set(d2) == set(paper_algorithms(int(g["size"].iloc[0]))):
                    d = stats.difference(d1, d2, n_boot=n_boot)
                    rows.append({"stage": stage, "first": r1, "second": r2, "measure": "distance to the paper's blocks",
                                 "algorithm": "both", "n": f"{sum(map(len, d1.values()))} / {sum(map(len, d2.values()))}",
                                 "difference_pts": d.estimate, "ci_lo": d.lo, "ci_hi": d.hi})
                for algo in sorted(set(g.algorithm)):
                    x = g[(g.reading == r1) & (g.algorithm == algo)].success_pct.to_numpy(float)
                    y = g[(g.reading == r2) & (g.algorithm == algo)].success_pct.to_numpy(float)
                    if len(x) and len(y):
                        d = stats.difference(x, y, n_boot=n_boot)
                        rows.append({"stage": stage, "first": r1, "second": r2, "measure": "greedy success",
                                     "algorithm": algo, "n": f"{len(x)} / {len(y)}", "difference_pts": d.estimate,
                                     "ci_lo": d.lo, "ci_hi": d.hi})
    out = pd.DataFrame(rows, columns=["stage", "first", "second", "measure", "algorithm", "n", "difference_pts", "ci_lo",
                                      "ci_hi"])
    out["excludes_0"] = (out.ci_lo > 0) | (out.ci_hi < 0)
    return out


# The code whose history the provenance table reads: each reading's definition and the decision rules.
PROVENANCE_RULES: dict[str, str] = {
    "choose_readings_16 (the 16x16 choice rule)": "def choose_readings_16",
    "rule_out_margin_floors (the rule-out margin)": "rule_out_margin_floors",
    "closest_reading (the verdict's closest reading)": "def closest_reading",
    "PROFILE_READING (the paper profile's reading)": "PROFILE_READING",
    "overall_distance (closest over both sizes)": "def overall_distance",
    "FACTORIAL_STAGE (the mechanism's 2x2 factorial)": "FACTORIAL_STAGE = ",
    "screen_margin (the 8x8 template screen's rule)": "screen_margin: float",
    "ALWAYS_CARRIED (variants trained on 16x16 whatever the screen says)": "ALWAYS_CARRIED = ",
    "profile_seeds_16 (20 DQN / 10 HSP-DQN seeds of the profile's reading)": "profile_seeds_16: Mapping",
    "RESETS_A_STAGE (the conditional cell: (a) DQN with HSP's resets)": "RESETS_A_STAGE = ",
}
PROVENANCE_STAGES: dict[str, str] = {
    "FACTORIAL_STAGE (the mechanism's 2x2 factorial)": "16x16-factorial",
    "screen_margin (the 8x8 template screen's rule)": "8x8-template",
    "ALWAYS_CARRIED (variants trained on 16x16 whatever the screen says)": "8x8-template",
    "RESETS_A_STAGE (the conditional cell: (a) DQN with HSP's resets)": "16x16-factorial",
}
"""The stage whose results a rule decides on (the rules not named here decide on 16x16 results): the
provenance words say whether any run of it was committed when the rule was."""


def _git(repo: Path, *args: str) -> str:
    return subprocess.run(["git", "-C", str(repo), *args], check=True, capture_output=True, text=True).stdout


def provenance_table(repo: str | Path | None = None, readings: Iterable[str] | None = None,
                     rules: Mapping[str, str] | None = None) -> pd.DataFrame:
    """When each reading and each decision rule entered the code, and which study results were committed then.

    For each reading key (the string ``Reading("<key>"``) and each rule (:data:`PROVENANCE_RULES`), the
    oldest commit of the current branch's history whose Python files changed the number of occurrences
    of the string (``git log -S``; the study's code moved from ``hsp_lib/rl/study.py`` to the package
    ``hsp_lib/rl/study/``, which the search follows): hash, date, subject, and the finished study runs
    (``results/study/runs/<stage>/<reading>/<size>/.../summary.json`` beside the ``qvalues.csv.gz`` that only a
    finished run has; a run committed open to be resumed does not count) in that commit's tree, counted per
    stage (``runs_<stage>``) and listed per stage/reading. A rule added while ``runs_16x16`` is 0 was
    written before any 16x16 result was committed; one added later was not. Without git or history (a
    tarball) the frame is empty and ``attrs["note"]`` says why. ``repo``: the kit's checkout by default."""
    from .plan import READINGS

    repo = Path(repo) if repo is not None else Path(__file__).resolve().parents[3]
    items = [(f"reading ({k})", "reading", f'Reading("{k}"') for k in (readings or READINGS)]
    items += [(name, "rule", s) for name, s in (rules or PROVENANCE_RULES).items()]
    try:
        _git(repo, "rev-parse", "--verify", "HEAD")
    except (OSError, subprocess.CalledProcessError) as e:  # no git, not a repository, no commits
        out = pd.DataFrame(columns=["item", "kind", "search", "commit", "date", "subject"])
        out.attrs["note"] = f"no git history here ({type(e).__name__}): provenance unknown"
        return out
    rows = []
    trees: dict[str, dict[str, int]] = {}
    for item, kind, s in items:
        log = _git(repo, "log", "--reverse", "--format=%H%x09%ad%x09%s", "--date=iso-strict", f"-S{s}", "--", "*.py")
        first = next((ln for ln in log.splitlines() if ln.strip()), "")
        if not first:
            rows.append({"item": item, "kind": kind, "search": s, "commit": "", "date": "", "subject": "not found"})
            continue
        commit, date, subject = first.split("\t", 2)
        if commit not in trees:
            names = _git(repo, "ls-tree", "-r", "--name-only", commit, "--", "results/study/runs").splitlines()
            counts: dict[str, int] = {}
            done = {n.rsplit("/", 1)[0] for n in names if n.endswith("/qvalues.csv.gz")}  # an open run has none yet
            for n in names:
                parts = n.split("/")
                if parts[-1] == "summary.json" and len(parts) >= 7 and n.rsplit("/", 1)[0] in done:
                    key = "/".join(parts[3:6])  # stage/reading/size
                    counts[key] = counts.get(key, 0) + 1
            trees[commit] = counts
        counts = trees[commit]
        row: dict[str, Any] = {"item": item, "kind": kind, "search": s, "commit": commit[:10], "date": date[:19],
                               "subject": subject[:90]}
        for stage in ("8x8", "8x8-short", "16x16", *VARIANT_STAGES):
            row[f"runs_{stage}"] = sum(v for k, v in counts.items() if k.split("/")[0] == stage)
        row["results_at_commit"] = ", ".join(f"{k}: {v}" for k, v in sorted(counts.items())) or "none"
        rows.append(row)
    out = pd.DataFrame(rows)
    out.attrs["note"] = "first commit of this branch's history whose Python files add the search string (git log -S)"
    return out


def claim_table(tests: pd.DataFrame, shares: pd.DataFrame, better: str = "hsp-dqn", baseline: str = "dqn",
                stage: str = "16x16") -> pd.DataFrame:
    """The paper's claim, one row per reading of ``stage``: "<better> succeeds from more starts than
    <baseline>" with the mean difference of greedy success (points) and its 95% bootstrap interval, the
    permutation p-value, and each algorithm's solved share (seeds at or above the threshold, k/n with the
    Clopper-Pearson interval), from :func:`hsp_minus_dqn_tests` and :func:`solved_share`."""
    from ...kit.style import ALGORITHM_NAMES

    def share(reading: str, algo: str) -> str:
        r = shares[(shares.stage == stage) & (shares.reading == reading) & (shares.algorithm == algo)]
        if r.empty:
            return ""
        x = r.iloc[0]
        return f"{int(x.solved)}/{int(x.n)} [{x.cp_lo_pct:.0f}%, {x.cp_hi_pct:.0f}%]"

    nb, na = ALGORITHM_NAMES.get(better, better), ALGORITHM_NAMES.get(baseline, baseline)
    thr = f"{float(shares.threshold_pct.iloc[0]):g}" if len(shares) else "?"
    rows = []
    for r in tests[tests.stage == stage].itertuples():
        rows.append({"claim": f"{nb} succeeds from more starts than {na} on {stage}", "reading": r.reading,
                     "n": f"{r.n_better} / {r.n_baseline}", "difference_pts": r.difference_pts,
                     "ci": f"[{r.ci_lo:+.1f}, {r.ci_hi:+.1f}]",
                     "p_permutation": f"{r.p_permutation:.4f} ({'exact' if r.exact else 'Monte Carlo'})",
                     f"{nb} solved (>= {thr}%)": share(str(r.reading), better),
                     f"{na} solved (>= {thr}%)": share(str(r.reading), baseline)})
    return pd.DataFrame(rows)
