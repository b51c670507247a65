"""Greedy evaluation from every start state (Table 9, Figure 29) and the tables of notebook 02.

The greedy policy is deterministic and the state space has only 780 (140) states, so the Q-network
is evaluated once on all of them (one batched forward pass) and the episodes are rolled out on the
numpy twin with that action table. :func:`evaluate_minigrid` does the same the slow way (the real
minigrid env, the dense forward pass on its observations) and the tests check that both agree.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from ..kit.stats import mean_ci_str as mean_ci_str  # "mean [95% CI]" in the tables: the kit's one bootstrap
from . import gridworld as gw
from .agent import QNetwork
from .curriculum import PAPER_SCHEDULES
from .fastgrid import BatchedGrid

PAPER_RESULTS = Path(__file__).resolve().parents[2] / "data" / "paper_results.json"


def greedy_actions(net: QNetwork, size: int) -> np.ndarray:
    """argmax_a Q(s, a) for every start state, in :func:`gridworld.start_states` order."""
    with torch.no_grad():
        q = net.q_states(torch.from_numpy(gw.start_states(size)))
    return q.argmax(1).numpy()


def evaluate(net: QNetwork, size: int, max_steps: int = gw.MAX_STEPS) -> pd.DataFrame:
    """Roll out the greedy policy from every start state; one row per start state."""
    return evaluate_table(greedy_actions(net, size), size, max_steps)


def evaluate_table(table: np.ndarray, size: int, max_steps: int = gw.MAX_STEPS) -> pd.DataFrame:
    """:func:`evaluate` for a greedy action table (one action per start state, start_states order), e.g.
    the argmax of a run's ``qvalues.csv.gz``."""
    table = _action_table(np.asarray(table), size)
    starts = gw.start_states(size)
    g = BatchedGrid(size, len(starts), max_steps)
    g.reset(starts)
    success = np.zeros(len(starts), bool)
    while not g.done.all():
        live = ~g.done
        actions = np.zeros(len(starts), np.int64)
        actions[live] = table[gw.state_index(size, g.states[live])]
        _, _, term, _ = g.step(actions)
        success |= term
    optimal = gw.optimal_steps(size)
    return pd.DataFrame({
        "x": starts[:, 0], "y": starts[:, 1], "dir": starts[:, 2],
        "success": success, "steps": g.steps.copy(), "optimal": optimal,
    })


def evaluate_minigrid(net: QNetwork, size: int) -> pd.DataFrame:
    """The same evaluation on the real minigrid env with the dense forward pass (slow; for checking)."""
    env = gw.HSPEmptyEnv(size=size)
    rows = []
    for s in gw.start_states(size):
        obs, _ = env.reset(options={"start_state": s})
        while True:
            with torch.no_grad():
                a = int(net(torch.from_numpy(obs)[None]).argmax(1)[0])
            obs, _, term, trunc, _ = env.step(a)
            if term or trunc:
                rows.append({"success": bool(term), "steps": env.step_count})
                break
    return pd.DataFrame(rows)


def table9(results: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """Succeeded / failed / success rate per algorithm (Table 9)."""
    rows = []
    for name, df in results.items():
        ok = int(df["success"].sum())
        rows.append({"algorithm": name, "succeeded": ok, "failed": len(df) - ok,
                     "success_rate_pct": round(100 * ok / len(df), 2)})
    return pd.DataFrame(rows)


def path_comparison(a: pd.DataFrame, b: pd.DataFrame) -> dict[str, float]:
    """How often ``b``'s path is shorter than ``a``'s (failures count as the 50-step limit), and each
    one's mean path length over the BFS optimum on the starts it solves."""
    sa, sb = a["steps"].to_numpy(), b["steps"].to_numpy()
    both = a["success"].to_numpy() & b["success"].to_numpy()
    return {
        "b_shorter_pct": round(100 * float(np.mean(sb < sa)), 2),
        "equal_pct": round(100 * float(np.mean(sb == sa)), 2),
        "a_shorter_pct": round(100 * float(np.mean(sa < sb)), 2),
        "a_over_optimal": round(float(a.loc[a.success, "steps"].sum() / a.loc[a.success, "optimal"].sum()), 4) if a.success.any() else float("nan"),
        "b_over_optimal": round(float(b.loc[b.success, "steps"].sum() / b.loc[b.success, "optimal"].sum()), 4) if b.success.any() else float("nan"),
        "both_succeed": int(both.sum()),
    }


def mean_defined(values: list[float]) -> float | None:
    """The mean of the finite values (e.g. a ratio over seeds, undefined for a seed whose policy solves
    no start); None when none is finite, so that a metric records 'undefined' instead of nan."""
    finite = [float(v) for v in values if np.isfinite(v)]
    return float(np.mean(finite)) if finite else None


def over_optimal(df: pd.DataFrame) -> float:
    """Mean path length over the BFS optimum, on the starts the policy solves (nan if none)."""
    ok = df["success"]
    return float(df.loc[ok, "steps"].sum() / df.loc[ok, "optimal"].sum()) if ok.any() else float("nan")


# ----------------------------------------------------------------------------- training tables
def paper_blocks(n_episodes: int) -> list[tuple[int, int]]:
    """Episode blocks of Tables 1 and 2: 1-500, 501-1000, then thousands."""
    edges = [0, 500, 1000] + list(range(2000, n_episodes + 1, 1000))
    if edges[-1] != n_episodes:
        edges.append(n_episodes)
    edges = sorted({e for e in edges if e <= n_episodes})
    return [(a + 1, b) for a, b in zip(edges, edges[1:])]


def block_table(log: pd.DataFrame, blocks: list[tuple[int, int]] | None = None) -> pd.DataFrame:
    """Per episode block: epsilon range, total steps, successful episodes, success rate (Tables 1-2)."""
    blocks = blocks or paper_blocks(int(log["episode"].max()))
    rows = []
    for a, b in blocks:
        part = log[(log.episode >= a) & (log.episode <= b)]
        if part.empty:
            continue
        rows.append({
            "episodes": f"{a}-{b}",
            "epsilon": f"{part.epsilon.iloc[0]:.3f} > e > {part.epsilon.iloc[-1]:.3f}",
            "total_steps": int(part.steps.sum()),
            "successful_episodes": int(part.success.sum()),
            "success_rate_pct": round(100 * float(part.success.mean()), 2),
        })
    return pd.DataFrame(rows)


def paper_block_curve(size: int, algorithm: str, paper: dict | str | Path = PAPER_RESULTS) -> pd.Series:
    """The paper's per-block training success (Table 1 for 8x8, Table 2 for 16x16), in percent.

    Indexed by the kit's block labels (those of :func:`block_table`'s ``episodes`` column): the paper
    prints ``"500-1000"`` for episodes 501 to 1000, so every block but the first starts one later.
    """
    size = gw.check_size(size)
    results: dict = paper if isinstance(paper, dict) else json.loads(Path(paper).read_text())
    key = {8: "table1_8x8", 16: "table2_16x16"}[size]
    try:
        table = results[key][algorithm]
    except KeyError:
        have = sorted(results.get(key, {}))
        raise ValueError(f"paper results: no {key}[{algorithm!r}] (algorithms there: {have})") from None
    labels = []
    for block in table["blocks"]:
        a, b = (int(v) for v in block.split("-"))
        labels.append(f"{a if a == 1 else a + 1}-{b}")
    return pd.Series(table["success_rate_pct"], index=pd.Index(labels, name="episodes"), name=f"paper {algorithm}", dtype=float)


# ----------------------------------------------------------------------------- greedy failures
OUTCOMES = ("reached", "loop", "timeout")
OUTCOME_COLOURS = {"reached": "#8fd19e", "loop": "#d62728", "timeout": "#ff9f1c"}


def _action_table(policy: QNetwork | np.ndarray, size: int) -> np.ndarray:
    """The greedy action of every start state from a Q-network, a Q-table (N, 3) or an action table (N,)."""
    if isinstance(policy, torch.nn.Module):
        return greedy_actions(policy, size)
    arr = np.asarray(policy)
    n = len(gw.start_states(size))
    if arr.shape == (n, gw.N_ACTIONS) and np.issubdtype(arr.dtype, np.number):
        if not np.isfinite(arr).all():
            raise ValueError("Q-table holds NaN or inf values")
        return arr.argmax(1)
    if arr.shape == (n,) and np.issubdtype(arr.dtype, np.integer):
        if arr.min() < 0 or arr.max() >= gw.N_ACTIONS:
            raise ValueError(f"action table values must be 0..{gw.N_ACTIONS - 1}, got {arr.min()}..{arr.max()}")
        return arr.astype(np.int64)
    raise ValueError(f"policy must be a QNetwork, a Q-table of shape ({n}, {gw.N_ACTIONS}) or an integer action table "
                     f"of shape ({n},) for the {size}x{size} grid (start_states order), got shape {arr.shape}")


def start_levels(size: int, sides: list[int] | None = None) -> np.ndarray:
    """1-based HSP curriculum level of every start state: the first region (side ``sides[k]``, anchored at
    the goal corner) holding its cell; ``len(sides) + 1`` for a cell outside every region."""
    size = gw.check_size(size)
    sides = [lv.side for lv in PAPER_SCHEDULES[size]] if sides is None else list(sides)
    s = gw.start_states(size)
    gx, gy = gw.goal_cell(size)
    ring = np.maximum(gx - s[:, 0], gy - s[:, 1])  # Chebyshev distance of the cell to the goal
    return np.searchsorted(np.asarray(sides) - 1, ring, side="left") + 1


def greedy_rollouts(policy: QNetwork | np.ndarray, size: int, max_steps: int = gw.MAX_STEPS,
                    sides: list[int] | None = None) -> pd.DataFrame:
    """How the greedy policy's episode from every start state ends; one row per start state.

    The policy and the room are deterministic, so an episode either enters the goal or, once a state
    ``(x, y, dir)`` repeats, cycles for ever. ``outcome`` is, within the ``max_steps`` episode:
    ``reached`` (entered the goal), ``loop`` (a state repeated: the cycle was closed by step
    ``max_steps``) or ``timeout`` (neither: the path was still new when the episode was truncated).
    ``eventual`` is the same without a step limit (``reached`` or ``loop``), so a timeout shows whether
    a longer episode would have succeeded.

    Columns: ``x, y, dir, outcome, eventual, steps`` (actions in the episode, as :func:`evaluate`),
    ``optimal`` (BFS), ``distance`` (Manhattan cells to the goal), ``level`` (:func:`start_levels`),
    ``cycle_entry`` (steps before the cycle is entered, -1 without a cycle), ``cycle_length`` (0
    without), ``cycle_id`` (the row of the cycle's first state; starts falling into the same cycle share
    it, -1 without) and ``cycle`` (its states, from that first state, in order; empty without).
    """
    size = gw.check_size(size)
    if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
        raise ValueError(f"max_steps {max_steps!r} must be a positive integer")
    table = _action_table(policy, size)
    starts = gw.start_states(size)
    nxt, goal = gw.transition_table(size)
    rows = np.arange(len(starts))
    succ, enters = nxt[rows, table], goal[rows, table]
    rec: dict[str, list] = {k: [] for k in ("outcome", "eventual", "steps", "cycle_entry", "cycle_length", "cycle_id", "cycle")}
    for i in rows:
        seen: dict[int, int] = {}  # state row -> step at which it was first occupied
        s, t = int(i), 0
        while not enters[s] and s not in seen:
            seen[s] = t
            s, t = int(succ[s]), t + 1
        if enters[s]:  # the action taken at step t enters the goal: t + 1 actions
            steps = t + 1
            outcome = "reached" if steps <= max_steps else "timeout"
            entry = length = cid = -1
            cycle: tuple = ()
        else:
            entry, length = seen[s], t - seen[s]
            outcome = "loop" if t <= max_steps else "timeout"
            steps = max_steps
            path = [k for k, v in sorted(seen.items(), key=lambda kv: kv[1]) if v >= entry]
            j = int(np.argmin(path))
            path = path[j:] + path[:j]
            cid, cycle = path[0], tuple(tuple(int(v) for v in starts[k]) for k in path)
        rec["outcome"].append(outcome)
        rec["eventual"].append("reached" if enters[s] else "loop")
        rec["steps"].append(min(steps, max_steps))
        rec["cycle_entry"].append(entry)
        rec["cycle_length"].append(max(length, 0))
        rec["cycle_id"].append(cid)
        rec["cycle"].append(cycle)
    gx, gy = gw.goal_cell(size)
    out = pd.DataFrame({"x": starts[:, 0], "y": starts[:, 1], "dir": starts[:, 2]})
    out = out.assign(**{k: rec[k] for k in ("outcome", "eventual", "steps")},
                     optimal=gw.optimal_steps(size),
                     distance=np.abs(gx - starts[:, 0]) + np.abs(gy - starts[:, 1]),
                     level=start_levels(size, sides),
                     **{k: rec[k] for k in ("cycle_entry", "cycle_length", "cycle_id", "cycle")})
    for c in ("steps", "cycle_entry", "cycle_length", "cycle_id"):
        out[c] = out[c].astype(np.int64)
    return out


def failure_summary(rollouts: pd.DataFrame, by: str) -> pd.DataFrame:
    """Per value of ``by`` (e.g. ``"level"``, ``"distance"``, ``"dir"``): starts, reached, loop, timeout
    (integer counts) and the success rate in percent."""
    if by not in rollouts.columns:
        raise ValueError(f"rollouts have no column {by!r}; use one of {list(rollouts.columns)}")
    counts = pd.crosstab(rollouts[by], rollouts["outcome"]).reindex(columns=list(OUTCOMES), fill_value=0)
    counts.columns.name = None
    counts.insert(0, "starts", counts.sum(axis=1))
    counts["success_pct"] = (100 * counts["reached"] / counts["starts"]).round(2)
    return counts.reset_index()


def failure_overview(rollouts: pd.DataFrame) -> dict:
    """Counts of each outcome (within the episode and without a step limit), the distinct cycles, and
    how many starts fall into cycles of each length."""
    loops = rollouts[rollouts.outcome == "loop"]
    return {
        "starts": int(len(rollouts)),
        **{o: int((rollouts.outcome == o).sum()) for o in OUTCOMES},
        "timeout_reaches_later": int(((rollouts.outcome == "timeout") & (rollouts.eventual == "reached")).sum()),
        "distinct_cycles": int(loops.cycle_id.nunique()),
        "loop_starts_by_cycle_length": {int(k): int(v) for k, v in loops.cycle_length.value_counts().sort_index().items()},
        "largest_cycles": [
            {"cycle_id": int(cid), "length": int(g.cycle_length.iloc[0]), "starts": int(len(g)), "states": g.cycle.iloc[0]}
            for cid, g in sorted(loops.groupby("cycle_id"), key=lambda kv: (-len(kv[1]), kv[0]))[:5]
        ],
    }


def plot_greedy_failures(rollouts: pd.DataFrame, size: int, n_cycles: int = 3, sides: list[int] | None = None,
                         ax=None, title: str | None = None):
    """Per-start map of the greedy outcome, with the ``n_cycles`` cycles most starts fall into as arrows.

    Each cell is split into four triangles, one per start direction (pointing that way), coloured by
    outcome; dashed squares are the curriculum regions (``sides``, the paper's by default). A cycle is
    drawn as arrows between the cells it visits and a short arrow per state showing its direction
    (a cycle that only turns on the spot is a fan of arrows in one cell). Returns the figure.
    """
    import matplotlib.pyplot as plt
    from matplotlib.artist import Artist
    from matplotlib.collections import PolyCollection
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch, Rectangle

    size = gw.check_size(size)
    if len(rollouts) != len(gw.start_states(size)):
        raise ValueError(f"rollouts have {len(rollouts)} rows, the {size}x{size} grid has {len(gw.start_states(size))} start states")
    if ax is None:
        _, ax = plt.subplots(figsize=(11.5, 7.0), layout="constrained")
    corners = {0: [(0.5, -0.5), (0.5, 0.5)], 1: [(0.5, 0.5), (-0.5, 0.5)],
               2: [(-0.5, 0.5), (-0.5, -0.5)], 3: [(-0.5, -0.5), (0.5, -0.5)]}
    polys = [[(x, y)] + [(x + dx, y + dy) for dx, dy in corners[d]]
             for x, y, d in rollouts[["x", "y", "dir"]].to_numpy()]
    ax.add_collection(PolyCollection(polys, facecolors=[OUTCOME_COLOURS[o] for o in rollouts.outcome],
                                     edgecolors="white", linewidths=0.4))
    gx, gy = gw.goal_cell(size)
    ax.add_patch(Rectangle((gx - 0.5, gy - 0.5), 1, 1, color="#2ca02c"))
    ax.text(gx, gy, "G", ha="center", va="center", color="white", fontweight="bold")
    sides = [lv.side for lv in PAPER_SCHEDULES[size]] if sides is None else sides
    for s in sides:
        lo = size - 1 - s - 0.5
        ax.add_patch(Rectangle((lo, lo), s, s, fill=False, ls="--", lw=0.8, ec="0.35"))
    loops = rollouts[rollouts.outcome == "loop"]
    top = sorted(loops.groupby("cycle_id"), key=lambda kv: (-len(kv[1]), kv[0]))[:n_cycles]
    handles: list[Artist] = [Patch(color=OUTCOME_COLOURS[o], label=f"{o} ({int((rollouts.outcome == o).sum())})") for o in OUTCOMES]
    handles.append(Patch(color="#2ca02c", label="goal"))
    handles.append(Line2D([], [], ls="--", color="0.35", label="curriculum regions"))
    palette = plt.get_cmap("tab10")
    for k, (_, g) in enumerate(top):
        colour = palette([0, 4, 9, 6, 8, 5][k % 6])
        cyc = g.cycle.iloc[0]
        for cx, cy in dict.fromkeys((x, y) for x, y, _ in cyc):
            ax.add_patch(Rectangle((cx - 0.5, cy - 0.5), 1, 1, fill=False, ec=colour, lw=2.5))
        for (x0, y0, d0), (x1, y1, _) in zip(cyc, cyc[1:] + cyc[:1]):
            dx, dy = gw.DIR_TO_VEC[d0]
            ax.annotate("", xy=(x0 + 0.45 * dx, y0 + 0.45 * dy), xytext=(x0, y0),
                        arrowprops=dict(arrowstyle="-|>", color=colour, lw=2.5, mutation_scale=14))
            if (x0, y0) != (x1, y1):
                ax.annotate("", xy=(x1, y1), xytext=(x0, y0),
                            arrowprops=dict(arrowstyle="->", color=colour, lw=2.0, shrinkA=2, shrinkB=2))
        cells = ", ".join(f"({x}, {y})" for x, y in dict.fromkeys((x, y) for x, y, _ in cyc))
        what = f"{cells} facing {gw.DIR_NAMES[cyc[0][2]]}, into the wall" if len(cyc) == 1 else f"{len(cyc)} states at {cells}"
        handles.append(Line2D([], [], color=colour, lw=2.5, marker=">", label=f"cycle: {what}; {len(g)} starts"))
    ax.set_xlim(0.5, size - 1.5)
    ax.set_ylim(size - 1.5, 0.5)  # minigrid's y runs downwards
    ax.set_aspect("equal")
    ax.set_xticks(range(1, size - 1))
    ax.set_yticks(range(1, size - 1))
    ax.set_xlabel("x (cell)")
    ax.set_ylabel("y (cell)")
    ax.set_title(title or f"Greedy outcome from every start state, {size}x{size}\n(each triangle: one start direction, pointing that way)")
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False)
    return ax.figure
