"""The obstacle-room study: does a start-position curriculum still help when walls and moving balls break
the squares around the goal? Its plan, its training through the sweep and its status.

    python -m hsp_lib.rl.obstacle_study --root results/obstacles/runs --status   # finished, open, CPU-hours
    python -m hsp_lib.rl.obstacle_study --root results/obstacles/runs --workers 2  # train / resume

**Cells.** :data:`ALGORITHMS` (DQN with uniform starts, HSP-DQN with distance levels on the paper's
schedule, HSP-gated with distance levels and the success gate, the reverse curriculum) x :data:`ROOMS`
(Dynamic-Obstacles 8x8 and 16x16, SimpleCrossing S9N1, the easy one, and S11N5, the hard one), under the
paper profile's reading (:data:`hsp_lib.rl.study.plan.PROFILE_READING`), ``seeds`` seeds per cell (5), and
``max_seeds`` (10) for a cell whose interval over its first ``seeds`` is wider than +-``ci_halfwidth``
points of greedy success (:func:`planned_runs`).

**Budgets** (:data:`EPISODES`, argued in ``docs/obstacles.md``): the paper's 8000 on ``dynamic-16x16`` (its
grid, inputs and 780 starts; Table 7's schedule) and on ``crossing-s11n5`` (optima up to 38 steps, thousands
of layouts); the paper's 8x8 budget, 3000, on ``dynamic-8x8`` and ``crossing-s9n1`` (42 start cells, 34
training layouts).

**Resume.** Every run goes through :func:`hsp_lib.rl.sweep.run`: finished runs are skipped, open ones resume
from their checkpoints, so the CLI (or notebook 10) can be stopped and started again.
"""
from __future__ import annotations

import argparse
import dataclasses
import heapq
import json
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .room_config import ROOM_ALGORITHMS, RoomConfig, room_config
from .rundir import config_run_name, is_finished
from .study.plan import PROFILE_READING, READINGS

ROOMS = ("dynamic-8x8", "dynamic-16x16", "crossing-s9n1", "crossing-s11n5")
"""The study's rooms: the two Dynamic-Obstacles rooms, an easy and a hard SimpleCrossing room."""
ALGORITHMS = ROOM_ALGORITHMS
"""DQN, HSP-DQN (distance levels), HSP-gated (distance levels) and the reverse curriculum."""
EPISODES = {"dynamic-8x8": 3000, "dynamic-16x16": 8000, "crossing-s9n1": 3000, "crossing-s11n5": 8000}
"""Training episodes per room (the module docstring and ``docs/obstacles.md`` argue them)."""
PRIOR_MS_PER_EPISODE = {"dynamic-8x8": 238.0, "dynamic-16x16": 427.0, "crossing-s9n1": 320.0, "crossing-s11n5": 431.0}
"""A room's training milliseconds per episode assumed for an open run before any run of the room has logged
20 episodes, on a 2-core machine shared with two other trainings: the readable reference step's measured
10-18 ms a step with an update (440, 720, 550 and 700 ms an episode) divided by 1.51, the smaller of the
fused step's two measured gains (``bench/room_step.py`` on dynamic-16x16, both side by side: 1.51x on a quiet
core, 5.18 against 3.42 ms a step; 1.77x with two trainings beside it), about 40 steps an episode (DQN under the profile's reading learns to avoid the balls and then times out at
50 steps in dynamic-8x8 within 500 episodes, and times out from episode 150 on in crossing-s9n1; HSP-DQN's
first level took 35-40 steps an episode there); dynamic-16x16's then divided by 1.08, the smallest of the sparse
first layer's measured gains there (1.08-1.38x, side by side) (:data:`~hsp_lib.rl.room_first_layer.SPARSE_FIRST_LAYER_ROOMS`);
then each room's divided by the smaller of the two measured gains of its step and greedy action as one call
each over the step composed in Python (``bench/room_step.py`` from epsilon 1.0 and from 0.001, side by side):
dynamic-8x8 1.22, dynamic-16x16 1.03, crossing-s9n1 1.14, crossing-s11n5 1.08 (290, 440, 365 and 465 ms an
episode before). Replaced by the logs' own rate as soon as a run has trained; a rough guide until then."""
PRIOR_EVAL_S = {"dynamic-8x8": 15.0, "dynamic-16x16": 120.0, "crossing-s9n1": 3.0, "crossing-s11n5": 10.0}
"""A room's final greedy evaluation in seconds (10 obstacle seeds; the held-out layouts), on the same machine."""
WORKER_COUNTS = (1, 2, 4, 8, 16)


@dataclass
class ObstaclePlan:
    """What the study trains (notebook 10's parameters)."""

    rooms: tuple[str, ...] = ROOMS
    algorithms: tuple[str, ...] = ALGORITHMS
    seeds: int = 5
    """Seeds per cell at first (seeds 0 .. seeds-1)."""
    max_seeds: int = 10
    """Seeds of a cell whose interval over its first ``seeds`` is wider than +-``ci_halfwidth``."""
    ci_halfwidth: float = 10.0
    """Points of greedy success."""
    episodes: Mapping[str, int] = field(default_factory=lambda: dict(EPISODES))
    """Training episodes per room."""
    eval_obstacle_seeds: int = 10
    """Fixed obstacle seeds of each dynamic run's final evaluation (every start under each)."""
    reading: str = PROFILE_READING
    """The reading of the paper's open training choices (:data:`hsp_lib.rl.study.plan.READINGS`)."""
    checkpoint_every: int = 250

    def __post_init__(self) -> None:
        self.rooms, self.algorithms = tuple(self.rooms), tuple(self.algorithms)
        for name, values, known in (("rooms", self.rooms, ROOMS), ("algorithms", self.algorithms, ALGORITHMS)):
            bad = [v for v in values if v not in known]
            if bad or not values:
                raise ValueError(f"obstacle plan: {name} {list(values)}: each must be one of {', '.join(known)}")
        if self.reading not in READINGS:
            raise ValueError(f"obstacle plan: reading {self.reading!r} is not one of {', '.join(READINGS)}")
        for name in ("seeds", "max_seeds", "eval_obstacle_seeds", "checkpoint_every"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"obstacle plan: {name} = {v!r} must be a positive integer")
        if self.max_seeds < self.seeds:
            raise ValueError(f"obstacle plan: max_seeds = {self.max_seeds} is below seeds = {self.seeds}")
        missing = [r for r in self.rooms if r not in self.episodes]
        if missing:
            raise ValueError(f"obstacle plan: episodes has no budget for room {missing[0]!r}")
        for r in self.rooms:
            v = self.episodes[r]
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"obstacle plan: episodes[{r!r}] = {v!r} must be a positive integer")

    def as_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["rooms"], d["algorithms"], d["episodes"] = list(self.rooms), list(self.algorithms), dict(self.episodes)
        return d


def make_config(plan: ObstaclePlan, room: str, algorithm: str, seed: int) -> RoomConfig:
    """One run's config: the paper's values, the plan's reading, the room's budget."""
    return room_config(room, algorithm=algorithm, seed=seed, n_episodes=int(plan.episodes[room]),
                       checkpoint_every=plan.checkpoint_every, eval_obstacle_seeds=plan.eval_obstacle_seeds,
                       **dict(READINGS[plan.reading].fields))


def study_runs(plan: ObstaclePlan, seeds: Mapping[tuple[str, str], int] | None = None) -> dict[str, RoomConfig]:
    """``name -> RoomConfig`` of every cell (``<room>/<algorithm>/seed<k>``), room by room; ``seeds`` per
    ``(room, algorithm)`` overrides ``plan.seeds``."""
    runs: dict[str, RoomConfig] = {}
    for room in plan.rooms:
        for alg in plan.algorithms:
            for seed in range((seeds or {}).get((room, alg), plan.seeds)):
                cfg = make_config(plan, room, alg, seed)
                runs[config_run_name(cfg)] = cfg
    return runs


def planned_runs(plan: ObstaclePlan, root: str | Path) -> dict[str, RoomConfig]:
    """The plan's runs, with ``max_seeds`` for each cell whose first ``seeds`` are finished and whose
    greedy success interval is wider than +-``ci_halfwidth`` points (:func:`seeds_needed`)."""
    from .obstacle_analysis import collect, seeds_needed

    runs = study_runs(plan)
    extra = seeds_needed(collect(runs, root), plan)
    return study_runs(plan, extra) if extra else runs


# ----------------------------------------------------------------------------- training
def train(runs: Mapping[str, RoomConfig], root: str | Path, workers: int = 1, address: str | None = None,
          progress: bool = True):
    """Train (or resume) ``runs`` under ``root`` through :func:`hsp_lib.rl.sweep.run`, one run per task."""
    from . import sweep

    return sweep.run(dict(runs), root, address=address, cpus=workers, population=1, progress=progress,
                     table_name="obstacle_sweep")


# ----------------------------------------------------------------------------- status and cost
def _log_rate(run_dir: Path) -> tuple[int, float] | None:
    """(episodes logged, wall seconds at the last one) of a run's ``log.csv`` (or ``log.csv.gz``)."""
    for name in ("log.csv", "log.csv.gz"):
        path = run_dir / name
        if path.exists():
            try:
                log = pd.read_csv(path, usecols=["episode", "wall_s"])
            except (OSError, ValueError):
                return None
            if len(log):
                return int(log.episode.iloc[-1]), float(log.wall_s.iloc[-1])
    return None


def status_table(runs: Mapping[str, RoomConfig], root: str | Path) -> pd.DataFrame:
    """One row per run: state (finished / open, the episodes done), the wall seconds it took or is
    projected to take, and where the projection comes from: the run's own log, the logs of the room's other
    runs (their mean seconds per episode), or :data:`PRIOR_MS_PER_EPISODE` before any has trained."""
    root = Path(root)
    rows: list[tuple] = []
    rates: dict[str, list[float]] = {}
    for name, cfg in runs.items():
        got = _log_rate(root / name)
        if got and got[0] > 0:
            rates.setdefault(cfg.room, []).append(got[1] / got[0])
        rows.append((name, cfg, got))
    out = []
    for name, cfg, got in rows:
        done = is_finished(root / name, cfg)
        episodes = cfg.n_episodes if done else (got[0] if got else 0)
        if done:
            summary = json.loads((root / name / "summary.json").read_text())
            spent, left, source = float(summary["wall_s"]) + float(summary.get("eval_wall_s", 0.0)), 0.0, "finished"
        else:
            if got and got[0] >= 20:
                per, source = got[1] / got[0], "its log"
            elif cfg.room in rates:
                per, source = float(np.mean(rates[cfg.room])), "the room's logs"
            else:
                per, source = PRIOR_MS_PER_EPISODE[cfg.room] / 1000, "prior"
            spent = got[1] if got else 0.0
            left = per * (cfg.n_episodes - episodes) + PRIOR_EVAL_S[cfg.room]
        out.append({"run": name, "room": cfg.room, "algorithm": cfg.algorithm, "seed": cfg.seed,
                    "state": "finished" if done else "open", "episodes": episodes, "n_episodes": cfg.n_episodes,
                    "cpu_h_spent": spent / 3600, "cpu_h_left": left / 3600, "projection": source})
    return pd.DataFrame(out)


def makespan_h(hours: list[float], workers: int) -> float:
    """Wall hours of runs of ``hours`` each on ``workers`` workers, longest first to the least loaded."""
    load = [0.0] * max(1, workers)
    for h in sorted(hours, reverse=True):
        heapq.heapreplace(load, load[0] + h)
    return max(load)


def status_text(table: pd.DataFrame, workers: tuple[int, ...] = WORKER_COUNTS) -> str:
    """Per room and algorithm the finished and open runs, then the totals: CPU-hours spent and projected,
    and the open runs' wall time on N workers (one run per worker, as fast as one worker alone)."""
    g = table.groupby(["room", "algorithm"], sort=False)
    cells = pd.DataFrame({"finished": g.state.apply(lambda s: int((s == "finished").sum())),
                          "open": g.state.apply(lambda s: int((s == "open").sum())),
                          "episodes_done": g.episodes.sum(), "episodes_planned": g.n_episodes.sum(),
                          "cpu_h_left": g.cpu_h_left.sum().round(2)}).reset_index()
    from ..kit.record import markdown_table

    open_ = table[table.state == "open"]
    lines = [markdown_table(cells), "",
             f"total: {int((table.state == 'finished').sum())} of {len(table)} runs finished "
             f"({table.cpu_h_spent.sum():.2f} CPU-h spent), {len(open_)} open, projected {open_.cpu_h_left.sum():.1f} CPU-h "
             f"more (projections from {', '.join(f'{k}: {v}' for k, v in open_.projection.value_counts().items()) or 'none'})"]
    if len(open_):
        walls = ", ".join(f"{n}: {makespan_h(list(open_.cpu_h_left), n):.1f} h" for n in workers)
        lines.append(f"open runs' wall time on N workers (one run per worker, each as fast as one worker alone; "
                     f"two trainings on two cores run at about half speed each): {walls}")
    return "\n".join(lines)


# ----------------------------------------------------------------------------- CLI
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m hsp_lib.rl.obstacle_study", description=__doc__.split("\n\n")[0])
    ap.add_argument("--root", default="results/obstacles/runs", help="the study's run folders")
    ap.add_argument("--status", action="store_true", help="print finished and open runs and the projected cost; train nothing")
    ap.add_argument("--workers", type=int, default=1, help="CPUs of the local Ray (one run per CPU at a time)")
    ap.add_argument("--address", default=None, help="a Ray cluster (host:port) to train on instead")
    ap.add_argument("--rooms", nargs="+", default=list(ROOMS), help="rooms to train")
    ap.add_argument("--algorithms", nargs="+", default=list(ALGORITHMS), help="algorithms to train")
    ap.add_argument("--seeds", type=int, default=5, help="seeds per cell at first")
    ap.add_argument("--max-seeds", type=int, default=10, help="seeds of a cell whose interval is wider than +-10 points")
    args = ap.parse_args(argv)
    try:
        plan = ObstaclePlan(rooms=tuple(args.rooms), algorithms=tuple(args.algorithms), seeds=args.seeds,
                            max_seeds=args.max_seeds)
        runs = planned_runs(plan, args.root)
        if args.status:
            print(f"obstacle study under {args.root}: {len(runs)} runs planned "
                  f"({len(plan.rooms)} rooms x {len(plan.algorithms)} algorithms, {plan.seeds}+ seeds, reading {plan.reading})")
            print(status_text(status_table(runs, args.root)))
            return 0
        train(runs, args.root, args.workers, args.address)
        runs = planned_runs(plan, args.root)  # cells that asked for more seeds
        train(runs, args.root, args.workers, args.address)
        print(status_text(status_table(runs, args.root)))
    except (ValueError, FileNotFoundError, ConnectionError, RuntimeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
