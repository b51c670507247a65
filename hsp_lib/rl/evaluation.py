"""Greedy evaluation from every start state (Table 9, Figure 29) and the tables of notebook 02.

The greedy policy is deterministic and the state space has only 780 (140) states, so the Q-network
is evaluated once on all of them (one batched forward pass) and the episodes are rolled out on the
numpy twin with that action table. :func:`evaluate_minigrid` does the same the slow way (the real
minigrid env, the dense forward pass on its observations) and the tests check that both agree.
"""
from __future__ import annotations

import numpy as np
import pandas as pd
import torch

from . import gridworld as gw
from .agent import QNetwork
from .fastgrid import BatchedGrid


def greedy_actions(net: QNetwork, size: int) -> np.ndarray:
    """argmax_a Q(s, a) for every start state, in :func:`gridworld.start_states` order."""
    with torch.no_grad():
        q = net.q_states(torch.from_numpy(gw.start_states(size)))
    return q.argmax(1).numpy()


def evaluate(net: QNetwork, size: int, max_steps: int = gw.MAX_STEPS) -> pd.DataFrame:
    """Roll out the greedy policy from every start state; one row per start state."""
    table = greedy_actions(net, size)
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


def bootstrap_ci(values, n_boot: int = 2000, seed: int = 0, alpha: float = 0.05) -> tuple[float, float, float]:
    """Mean and a percentile bootstrap (1 - alpha) interval over seeds; (v, v, v) for one value."""
    v = np.asarray(values, float)
    if len(v) == 1:
        return float(v[0]), float(v[0]), float(v[0])
    rng = np.random.default_rng(seed)
    means = rng.choice(v, size=(n_boot, len(v)), replace=True).mean(1)
    lo, hi = np.quantile(means, [alpha / 2, 1 - alpha / 2])
    return float(v.mean()), float(lo), float(hi)


def mean_ci_str(values) -> str:
    """``mean`` (one value) or ``mean [lo, hi]``; counts (integer inputs) print as integers where they are."""
    m, lo, hi = bootstrap_ci(values)
    counts = all(float(v).is_integer() for v in np.asarray(values, float))

    def f(x):
        if counts:
            return f"{x:.0f}" if float(x).is_integer() else f"{x:.1f}"
        return f"{x:.2f}"
    return f(m) if len(values) == 1 else f"{f(m)} [{f(lo)}, {f(hi)}]"
