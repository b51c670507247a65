"""Evaluating a policy in the rooms with obstacles: outcome rates per start, not one success bit.

In the empty room a greedy policy from a start either reaches the goal or not. With moving balls the
same start succeeds under some ball seeds and collides under others, so "success from a start" is a
rate: :func:`evaluate_dynamic` runs every start under a fixed list of obstacle seeds
(:func:`hsp_lib.rl.rooms.eval_obstacle_seeds`) and counts each episode's outcome, one of

- ``success``: entered the goal (reward > 0);
- ``collision``: moved forward into a ball or a wall (minigrid's -1 ending);
- ``timeout``: ``max_steps`` actions without either.

For the crossing rooms (no collisions; a bump is a no-op) :func:`evaluate_crossing` runs every start,
or minigrid's own corner start, of each held-out layout (:func:`hsp_lib.rl.rooms.eval_layouts`).
Both return a :class:`RoomEvaluation`: the outcome of every (start, seed-or-layout) episode, its steps
and the static BFS optimum, with :meth:`RoomEvaluation.rates` (overall) and
:meth:`RoomEvaluation.per_start` (each start's rates).

A policy is ``policy(obs) -> action`` on one flat observation. :func:`static_bfs_policy` is the yardstick:
it reads the walls and the agent from the observation and takes a shortest path over the static walls,
blind to the balls; :func:`greedy_policy` wraps a Q-network.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import rooms
from .gridworld import AGENT, MAX_STEPS, check_action

Policy = Callable[[np.ndarray], Any]
OUTCOMES = ("success", "collision", "timeout")


@dataclass
class RoomEvaluation:
    """Outcomes of ``n`` episodes: ``starts`` (n, 3), ``seeds`` (obstacle or layout seed per episode),
    ``outcome`` (index into :data:`OUTCOMES`), ``steps`` (actions taken), ``optimal`` (the static BFS optimum)."""

    room: str
    kind: str  # "dynamic" or "crossing"
    starts: np.ndarray
    seeds: np.ndarray
    outcome: np.ndarray
    steps: np.ndarray
    optimal: np.ndarray

    def rates(self) -> dict[str, float]:
        """Success, collision and timeout rates over all episodes, the episodes, and the mean path length over
        the optimum on successes (NaN without one)."""
        out: dict[str, float] = {f"{name}_rate": float(np.mean(self.outcome == k)) for k, name in enumerate(OUTCOMES)}
        ok = self.outcome == 0
        out["episodes"] = float(len(self.outcome))
        out["path_over_optimum"] = float(np.mean(self.steps[ok] / self.optimal[ok])) if ok.any() else float("nan")
        return out

    def per_start(self) -> list[dict[str, Any]]:
        """Per distinct start (and layout seed, for the crossing rooms): its episodes and outcome rates."""
        key = self.starts if self.kind == "dynamic" else np.column_stack([self.seeds, self.starts])
        rows = []
        uniq, inverse = np.unique(key, axis=0, return_inverse=True)
        for i, k in enumerate(uniq):
            m = inverse.reshape(-1) == i
            row: dict[str, Any] = {"start": tuple(int(v) for v in k[-3:])}
            if self.kind != "dynamic":
                row["layout_seed"] = int(k[0])
            row["episodes"] = int(m.sum())
            for j, name in enumerate(OUTCOMES):
                row[f"{name}_rate"] = float(np.mean(self.outcome[m] == j))
            rows.append(row)
        return rows


def run_episode(env, policy: Policy, seed: int, start: Any, max_steps: int) -> tuple[int, int]:
    """One episode from ``start`` under ``seed``: (outcome index, steps)."""
    obs, _ = env.reset(seed=int(seed), options={"start_state": start})
    for t in range(1, max_steps + 1):
        obs, r, term, trunc, _ = env.step(check_action(policy(obs)))
        if term:
            return (0 if r > 0 else 1), t
        if trunc:
            return 2, t
    raise RuntimeError("episode ran past max_steps without truncating")  # pragma: no cover


def _check_starts(lay: rooms.Layout, starts: Any) -> np.ndarray:
    if starts is None:
        return rooms.start_states(lay)
    arr = np.asarray(starts)
    if arr.ndim != 2 or arr.shape[1] != 3 or len(arr) == 0:
        raise ValueError(f"starts must be a non-empty (N, 3) array of (x, y, dir), got shape {arr.shape}")
    return np.array([rooms.check_start(lay, s) for s in arr], np.int64)


def evaluate_dynamic(policy: Policy, room: str | rooms.RoomSpec, obstacle_seeds: int | Sequence[int] = 10,
                     starts: Any = None, max_steps: int = MAX_STEPS,
                     batched_policy: Callable[[np.ndarray], Any] | None = None) -> RoomEvaluation:
    """Every start (default: all of them) under every obstacle seed (an int ``k``: the fixed first ``k``
    evaluation seeds) of a dynamic-obstacle room. With ``batched_policy`` (observations (B, n) -> B
    actions) the episodes run in the numpy twin (:mod:`hsp_lib.rl.roomgrid`), all at once, to the same
    outcomes; ``policy`` is then unused."""
    spec = rooms.get_room(room)
    if spec.kind != "dynamic":
        raise ValueError(f"evaluate_dynamic: room {spec.name!r} has no moving obstacles (use evaluate_crossing "
                         "for crossing rooms, hsp_lib.rl.evaluation for the empty room)")
    seeds = rooms.eval_obstacle_seeds(obstacle_seeds) if isinstance(obstacle_seeds, (int, np.integer)) \
        else [rooms.check_seed(s, "obstacle seed") for s in obstacle_seeds]
    if not seeds:
        raise ValueError("evaluate_dynamic: obstacle_seeds is empty")
    lay = rooms.empty_layout(spec)
    pool = _check_starts(lay, starts)
    opt_all = dict(zip(map(tuple, rooms.start_states(lay).tolist()), rooms.optimal_steps(lay).tolist()))
    pairs = [(s, seed) for s in pool.tolist() for seed in seeds]
    if batched_policy is not None:
        return _twin(spec, pairs, [opt_all[tuple(s)] for s, _ in pairs], batched_policy, max_steps)
    env = rooms.HSPDynamicObstaclesEnv(spec, max_steps=max_steps)
    rows = [(*s, seed, *run_episode(env, policy, seed, s, max_steps), opt_all[tuple(s)]) for s, seed in pairs]
    return _collect(spec, rows)


def _twin(spec: rooms.RoomSpec, pairs: list, optimal: list[int], batched_policy, max_steps: int) -> RoomEvaluation:
    from .roomgrid import rollout

    starts = np.array([s for s, _ in pairs], np.int64)
    seeds = np.array([seed for _, seed in pairs], np.int64)
    got = rollout(spec, starts, seeds, batched_policy, max_steps)
    return RoomEvaluation(spec.name, spec.kind, starts, seeds, got["outcome"], got["steps"], np.array(optimal, np.int64))


def evaluate_crossing(policy: Policy, room: str | rooms.RoomSpec, layouts: Sequence[rooms.Layout] | None = None,
                      starts: str = "all", max_steps: int = MAX_STEPS,
                      batched_policy: Callable[[np.ndarray], Any] | None = None) -> RoomEvaluation:
    """Each held-out layout (default :func:`rooms.eval_layouts`) from every start (``starts="all"``) or
    from minigrid's own start, the top-left cell facing right (``"corner"``); ``batched_policy`` as in
    :func:`evaluate_dynamic`."""
    spec = rooms.get_room(room)
    if spec.kind != "crossing":
        raise ValueError(f"evaluate_crossing: room {spec.name!r} is not a crossing room")
    if starts not in ("all", "corner"):
        raise ValueError(f"evaluate_crossing: starts {starts!r} must be 'all' or 'corner'")
    layouts = rooms.eval_layouts(spec) if layouts is None else list(layouts)
    pairs, optimal = [], []
    for lay in layouts:
        if lay.room != spec.name or lay.seed is None:
            raise ValueError(f"evaluate_crossing: a layout of room {lay.room!r} (seed {lay.seed}) is not a seeded "
                             f"layout of {spec.name!r}")
        pool = rooms.start_states(lay) if starts == "all" else np.array([[1, 1, 0]])
        opt = dict(zip(map(tuple, rooms.start_states(lay).tolist()), rooms.optimal_steps(lay).tolist()))
        pairs += [(s, lay.seed) for s in pool.tolist()]
        optimal += [opt[tuple(s)] for s in pool.tolist()]
    if batched_policy is not None:
        return _twin(spec, pairs, optimal, batched_policy, max_steps)
    env = rooms.HSPCrossingEnv(spec, max_steps=max_steps)
    rows = [(*s, seed, *run_episode(env, policy, seed, s, max_steps), o) for (s, seed), o in zip(pairs, optimal)]
    return _collect(spec, rows)


def _collect(spec: rooms.RoomSpec, rows: list[tuple]) -> RoomEvaluation:
    a = np.array(rows, np.int64)
    return RoomEvaluation(spec.name, spec.kind, a[:, :3], a[:, 3], a[:, 4], a[:, 5], a[:, 6])


# ----------------------------------------------------------------------------- policies
def decode(obs: np.ndarray, room: str | rooms.RoomSpec) -> tuple[rooms.Layout, tuple[int, int, int]]:
    """The static layout (walls) and the agent's ``(x, y, dir)`` read back from a flat observation."""
    spec = rooms.get_room(room)
    n = spec.size - 2
    img = np.asarray(obs).reshape(n, n, 3)
    walls = np.ones((spec.size, spec.size), bool)
    walls[1:-1, 1:-1] = img[:, :, 0] == rooms.WALL[0]
    agent = np.argwhere(img[:, :, 0] == AGENT[0])
    if len(agent) != 1:
        raise ValueError(f"observation holds {len(agent)} agent cells, expected 1")
    x, y = (int(v) + 1 for v in agent[0])
    return rooms.Layout(spec.name, spec.size, walls, (spec.size - 2, spec.size - 2)), (x, y, int(img[x - 1, y - 1, 2]))


def static_bfs_policy(room: str | rooms.RoomSpec) -> Policy:
    """A shortest path over the static walls read from the observation (forward first among equal
    actions), blind to the balls: in a crossing room it is optimal, among balls the yardstick."""
    tables: dict[str, tuple[dict, np.ndarray]] = {}

    def policy(obs: np.ndarray) -> int:
        lay, state = decode(obs, room)
        if lay.fingerprint not in tables:
            index = {tuple(s): i for i, s in enumerate(rooms.start_states(lay).tolist())}
            tables[lay.fingerprint] = (index, rooms.optimal_actions(lay))
        index, best = tables[lay.fingerprint]
        row = best[index[state]]
        return 2 if row[2] else int(np.flatnonzero(row)[0])

    return policy


def greedy_policy(net) -> Policy:
    """``argmax_a Q(obs, a)`` of a torch module taking a batch of flat observations."""
    import torch

    def policy(obs: np.ndarray) -> int:
        with torch.no_grad():
            return int(net(torch.from_numpy(np.asarray(obs)[None]).float()).argmax(1)[0])

    return policy
