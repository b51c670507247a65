"""The study's figures: learning curves per reading, every seed's curve, the HSP-DQN minus DQN forest plot."""
from __future__ import annotations

import textwrap

import pandas as pd

from ...kit.style import ALGORITHM_COLORS, OUTCOME_COLORS
from .analysis import paper_algorithms, paper_curve
from .plan import ALGORITHMS, READINGS, StudyError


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
    colours = ALGORITHM_COLORS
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
    colours = ALGORITHM_COLORS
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
    colours = {"yes": OUTCOME_COLORS["success"], "no": OUTCOME_COLORS["failure"], "undecided": OUTCOME_COLORS["undecided"]}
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

