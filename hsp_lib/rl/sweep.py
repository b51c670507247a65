"""Sweeps of many training runs on Ray: local by default, a cluster when one machine is not enough.

    python -m hsp_lib.rl.sweep grid.yaml --root runs/study                 # local Ray, all cores
    python -m hsp_lib.rl.sweep --size 16 --algorithm dqn hsp-dqn --seeds 0 1 2 --set gamma=0.9,0.95 --root runs/g
    python -m hsp_lib.rl.sweep grid.yaml --root /shared/study --address head-node:6379   # or RAY_ADDRESS

Why Ray. A serious answer to the paper's question needs tens of 16x16 runs (readings of the open
choices x algorithms x seeds): overnight on a laptop, or minutes on a lab cluster. Ray is the usual
engine of RL research (RLlib and Tune run on it); the same code runs on the local cores (an embedded
Ray started inside the process, nothing to set up) and on a cluster (``ray start`` on each machine,
then ``--address``). Ray does the scheduling, resource accounting and retries (a task whose worker
process or machine dies is run again, ``max_retries`` / ``retry_exceptions``); this module only says
what to train.

The grid. A mapping of :class:`~hsp_lib.rl.agent.DQNConfig` fields (YAML or JSON file, or a dict):

    size: [8, 16]                        # a list is an axis: one run per value (a product over axes)
    algorithm: [dqn, hsp-dqn]
    seed: [0, 1, 2]
    gamma: [0.9, 0.95]
    n_episodes: {8: 3000, 16: 8000}      # a mapping keyed by grid size: the value for that size
    checkpoint_every: 500                # a scalar is fixed for every run
    hidden: [512, 256, 64]               # (``hidden`` is one value; a list of lists is an axis)

A grid with a ``room`` field is one of :class:`~hsp_lib.rl.room_config.RoomConfig` runs in the rooms with
obstacles (``room: [dynamic-8x8, crossing-s9n1]``; ``size`` follows the room, and a per-size mapping may be
keyed by room name instead); each trains in its task by :class:`~hsp_lib.rl.room_training.RoomTrainer`,
one run per task, named ``<room>/<algorithm>/[...]/seed<k>``.

Each run is named ``<size>x<size>/<algorithm>/[<field>=<value>,.../]seed<k>`` (the fields of the
other axes with more than one value; :func:`hsp_lib.rl.rundir.config_run_name`) and trains in ``<root>/<name>/`` as
:class:`~hsp_lib.rl.training.Trainer` writes it (config.json, log.csv, checkpoint.pt, model.pt,
summary.json), plus ``sweep_attempts.jsonl`` (one line per task attempt that trained it: node, pid,
the checkpoint it resumed from).

The unit of work. One Ray task trains one *population*: runs of the same grid size trained by
:func:`~hsp_lib.rl.training.train_population` in one worker process. A task asks Ray for
``cpus_per_task`` CPUs. By default a CPU sweep trains one run per task: on a CPU a population saves
processes, not compute, and a finished member keeps its share of every step until the population's
last member ends (``bench/population_tail.py``: 4.5x the cost per step in the tail of a 16x16
population of 4). On a GPU, where a population's members share the device's batched arithmetic, the
runs of each size are by default split into as many populations as the sweep has task slots (its CPUs
/ ``cpus_per_task``, and at most its GPUs / ``gpus_per_task``), so every slot holds one. ``population``
fixes the number of runs per task. A GPU sweep (``device="cuda"``, ``--device cuda``) asks Ray for
``gpus_per_task`` GPUs per task (default 1: one population per GPU), and Ray places each task on a GPU
of its own (``CUDA_VISIBLE_DEVICES``).

Where results go: a shared results folder. Workers write each run's folder under ``root`` themselves
(the driver writes nothing but the sweep's table), so a run's checkpoint survives its worker, its
machine and the driver: a retried task, or a sweep started again, resumes from it on whichever node
it lands. On one machine that is any folder; on a cluster ``root`` must be the same path on every
node (an NFS mount, say). Every task first checks that it sees the driver's marker file in ``root``
and otherwise fails with an error naming the folder and the node, instead of training into a folder
that nobody reads. (The alternative, results returned to the driver, would lose every checkpoint of
an unfinished run with its node or its driver, and with it the resume.)

Resume. Finished runs (:func:`hsp_lib.rl.rundir.run_state`: the committed files, the grid's config,
today's training semantics) are skipped; a run of other semantics is refused (``StaleRunError``); unfinished
ones resume from their checkpoint. A run folder
is locked (``flock``) while a task trains it, so a task retried while its predecessor is still being
torn down, or two sweeps on one folder, never train one run twice at once.
"""
from __future__ import annotations

import argparse
import contextlib
import dataclasses
import fcntl
import json
import math
import os
import socket
import sys
import time
import uuid
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pandas as pd

from ..kit.interrupts import interrupt_on_signals
from ..kit.record import markdown_table
from .agent import DQNConfig
from .raysession import probe, ray_session  # noqa: F401  (the sweep's Ray connection; importable from here)
from .room_config import RoomConfig
from .rundir import config_from_dict, format_value, is_finished
from .sweep_grid import FIELDS, ROOM_FIELDS, as_runs, expand, grid_from_args, load_grid, varying_fields  # noqa: F401
from .training import population_key

MARKER = ".hsp-sweep-{}"  # written by the driver in root for one sweep; every task checks it sees it
ATTEMPTS = "sweep_attempts.jsonl"
LOCK = ".sweep.lock"


class SweepError(RuntimeError):
    """A sweep that could not complete: the runs that failed and why (printed without a traceback)."""


# ----------------------------------------------------------------------------- run folders (named, checked and judged by .rundir)
@contextlib.contextmanager
def _locked(dirs: list[Path], timeout_s: float):
    """Hold an exclusive ``flock`` on every run folder (sorted order: no deadlock between tasks)."""
    handles = []
    try:
        for d in sorted(dirs):
            d.mkdir(parents=True, exist_ok=True)
            fh = open(d / LOCK, "a+")
            handles.append(fh)
            t0 = time.monotonic()
            while True:
                try:
                    fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    break
                except BlockingIOError:
                    if time.monotonic() - t0 > timeout_s:
                        raise SweepError(f"{d}: locked by another process for {timeout_s:.0f} s "
                                         "(another sweep training the same folder?)") from None
                    time.sleep(0.2)
        yield
    finally:
        for fh in handles:
            fh.close()  # closing releases the lock; a killed process releases it too


def _checkpoint_episode(run_dir: Path) -> int | None:
    from .training import load_torch_file

    ckpt = run_dir / "checkpoint.pt"
    if not ckpt.exists():
        return None
    try:
        return int(load_torch_file(ckpt)["episode"])
    except (ValueError, KeyError, TypeError):
        return None


def _train_task(names: list[str], cfg_dicts: list[dict], root: str, marker: str, device: str,
                lock_timeout_s: float) -> list[dict]:
    """One Ray task: train a population of same-size runs in this worker (skipping finished ones)."""
    from ..kit.interrupts import stop_on_signals
    from ..kit.machine import keep_freed_memory
    from .training import train_population

    keep_freed_memory()  # this worker process is the sweep's own: a process-wide allocator setting is safe here
    node = socket.gethostname()
    if not (Path(root) / MARKER.format(marker)).exists():
        raise SweepError(f"results folder {root} is not the driver's on node {node}: on a cluster the sweep "
                         "root must be the same shared folder (e.g. an NFS mount) at the same path on every node")
    configs = [config_from_dict(d) for d in cfg_dicts]
    dirs = [Path(root) / n for n in names]
    with _locked(dirs, lock_timeout_s):
        todo = [i for i, (c, d) in enumerate(zip(configs, dirs)) if not is_finished(d, c)]
        for i in todo:
            attempt = {"time": time.strftime("%Y-%m-%dT%H:%M:%S"), "node": node, "pid": os.getpid(),
                       "checkpoint_episode": _checkpoint_episode(dirs[i])}
            with open(dirs[i] / ATTEMPTS, "a") as fh:
                fh.write(json.dumps(attempt) + "\n")
        if todo:  # a cancel (SIGINT) or SIGTERM: the trainer saves each run where it is, then raises
            with stop_on_signals() as stop:
                if isinstance(configs[todo[0]], RoomConfig):  # a room run trains alone (populations())
                    from .room_training import train_room_runs

                    train_room_runs([configs[i] for i in todo], [dirs[i] for i in todo], stop=stop)  # type: ignore[misc]
                else:
                    train_population([configs[i] for i in todo], [dirs[i] for i in todo], progress=False,
                                     device=device, stop=stop)
    return [{"name": n, "node": node, "pid": os.getpid(), "trained": i in todo} for i, n in enumerate(names)]


def _cost(cfg: DQNConfig) -> float:
    """Rough relative cost of a run (for longest-first ordering): episodes x cells, DQN's longer episodes."""
    return cfg.n_episodes * cfg.size ** 2 * (2 if cfg.algorithm == "dqn" else 1)


def populations(runs: Mapping[str, DQNConfig], slots: int, population: int | None = None) -> list[list[str]]:
    """Split runs into populations that can train together (same :func:`~hsp_lib.rl.training.population_key`:
    grid size, widths, optimiser constants, Keras per-sample or not): ``population`` runs each, or by default
    as many populations per key as there are task slots; most expensive first."""
    by_size: dict[tuple, list[str]] = {}
    for name, cfg in runs.items():
        key = ("room", name) if isinstance(cfg, RoomConfig) else population_key(cfg)  # room runs: one per task
        by_size.setdefault(key, []).append(name)
    out = []
    for names in by_size.values():
        names.sort(key=lambda n: -_cost(runs[n]))
        per = population or math.ceil(len(names) / max(1, slots))
        n_pop = math.ceil(len(names) / per)
        out += [names[i::n_pop] for i in range(n_pop)]  # round robin: populations of similar cost
    out.sort(key=lambda p: -sum(_cost(runs[n]) for n in p))
    return out


# ----------------------------------------------------------------------------- progress
class _Episodes:
    """Episodes done so far per run: the episode number of the last complete row of its ``log.csv``
    (the trainer flushes the log every :data:`~hsp_lib.rl.training.LOG_FLUSH_S` seconds)."""

    def __init__(self, dirs: dict[str, Path]):
        self.dirs = dirs

    def count(self, name: str) -> int:
        try:
            with open(self.dirs[name] / "log.csv", "rb") as fh:
                fh.seek(0, os.SEEK_END)
                fh.seek(max(0, fh.tell() - 4096))
                tail = fh.read()
        except OSError:
            return 0
        rows = tail.split(b"\n")[:-1]  # complete lines only
        try:
            return int(rows[-1].split(b",", 1)[0]) if rows else 0
        except ValueError:  # the header: no episode yet
            return 0


# ----------------------------------------------------------------------------- the sweep
@dataclasses.dataclass
class SweepResult:
    runs: dict[str, DQNConfig]
    dirs: dict[str, Path]
    summaries: dict[str, dict]
    table: pd.DataFrame
    trained: list[str]
    """The runs a task trained in this call (the others were finished before it)."""
    wall_s: float


def run(configs_or_grid: Any, root: str | Path, address: str | None = None, cpus: int | None = None,
        cpus_per_task: float = 1, population: int | None = None, max_retries: int = 3, device: str = "cpu",
        gpus_per_task: float = 0, progress: bool = True, connect_timeout_s: float = 10.0,
        lock_timeout_s: float = 300.0, table_name: str | None = "sweep", ship_code: bool | None = None,
        poll_s: float = 1.0, grace_s: float = 120.0) -> SweepResult:
    """Train every run of a sweep on Ray into ``root/<name>/``; the sweep's results table.

    ``configs_or_grid``: a grid mapping (see the module docstring), a ``name -> DQNConfig`` dict or a
    list of configs. ``address``: a Ray cluster (``host:port``, ``ray://host:10001``, ``auto``; default
    ``RAY_ADDRESS``); none (or ``"local"``) starts Ray inside this process with ``cpus`` CPUs (default:
    all) and stops it after; a Ray this process already started is used as it is. ``cpus`` on a cluster caps the CPUs
    the sweep uses at once. ``max_retries``: times Ray reruns a task whose worker died or that raised
    an ``OSError`` (each retry resumes from the checkpoints). Finished runs are skipped; the table
    (one row per run) is written to ``root/<table_name>.csv`` and ``.md`` unless ``table_name`` is None.

    Ctrl-C or SIGTERM while the runs train (handled in the main thread even where the process inherited
    SIGINT ignored, as a shell's background command does) asks every running task to stop: each ends the episodes under way
    and saves its runs' checkpoints there (:meth:`~hsp_lib.rl.training.PopulationTrainer.train`), waited
    for up to ``grace_s`` seconds (a second Ctrl-C stops at once); a new sweep resumes from them.
    """
    t_start = time.perf_counter()
    gpus_per_task = check_device(device, gpus_per_task, address)
    runs = as_runs(configs_or_grid)
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    dirs = {n: root / n for n in runs}
    done = {n for n in runs if is_finished(dirs[n], runs[n])}
    todo = {n: c for n, c in runs.items() if n not in done}
    trained: list[str] = []
    failures: dict[str, str] = {}
    if todo:
        with ray_session(address, cpus, connect_timeout_s, ship_code) as ray:
            total_cpus = ray.cluster_resources().get("CPU", 1)
            usable = min(total_cpus, cpus) if cpus else total_cpus
            slots = max(1, int(usable // cpus_per_task))
            if gpus_per_task:
                gpus = ray.cluster_resources().get("GPU", 0)
                if gpus < gpus_per_task:
                    raise SweepError(f"device {device!r}: the Ray cluster has {gpus:g} GPUs, a task asks for {gpus_per_task:g}")
                slots = max(1, min(slots, int(gpus // gpus_per_task)))
            marker = uuid.uuid4().hex
            marker_file = root / MARKER.format(marker)
            marker_file.write_text(f"{socket.gethostname()} {os.getpid()}\n")
            task = ray.remote(_train_task).options(
                num_cpus=cpus_per_task, num_gpus=gpus_per_task, max_retries=max_retries,
                retry_exceptions=[OSError], name="hsp-sweep-population")
            queue = populations(todo, slots, 1 if population is None and device == "cpu" else population)
            try:
                trained, failures = _drive(ray, task, queue, runs, dirs, done, str(root.resolve()), marker, device,
                                           lock_timeout_s, slots, progress, poll_s, grace_s)
            finally:
                marker_file.unlink(missing_ok=True)
    summaries = {n: json.loads((dirs[n] / "summary.json").read_text()) for n in runs if n not in failures}
    table = results_table({n: runs[n] for n in runs if n not in failures}, dirs, summaries)
    if table_name:
        table.to_csv(root / f"{table_name}.csv", index=False)
        (root / f"{table_name}.md").write_text(table_markdown(table) + "\n")
    if failures:
        lines = "\n".join(f"  {n}: {e}" for n, e in failures.items())
        raise SweepError(f"{len(failures)} of {len(runs)} runs failed (the others are in {root}; "
                         f"run the sweep again to retry):\n{lines}")
    return SweepResult(runs, dirs, summaries, table, trained, round(time.perf_counter() - t_start, 3))


def check_device(device: str, gpus_per_task: float = 0, address: str | None = None) -> float:
    """The GPUs a task of a sweep on ``device`` asks Ray for: ``gpus_per_task``, or 1 for a CUDA device
    when it is 0; a ValueError for another device, or for CUDA on a local sweep of a machine without it
    (a cluster's workers may have GPUs the driver lacks)."""
    if device == "cpu":
        return gpus_per_task
    if not device.startswith("cuda"):
        raise ValueError(f"device {device!r}: use 'cpu' or 'cuda'")
    if address is None and not os.environ.get("RAY_ADDRESS"):
        import torch

        if not torch.cuda.is_available():
            raise ValueError(f"device {device!r}: no CUDA device on this machine (torch {torch.__version__}); "
                             "train on 'cpu', or on a Ray cluster with GPUs (--address)")
    return gpus_per_task or 1


def _drive(ray, task, queue, runs, dirs, done, root, marker, device, lock_timeout_s, slots, progress, poll_s,
           grace_s) -> tuple[list[str], dict[str, str]]:
    """Submit the populations (at most ``slots`` at once), follow them, one progress bar for all."""
    from tqdm.auto import tqdm

    counter = _Episodes(dirs)
    total_eps = sum(c.n_episodes for c in runs.values())
    finished_eps = sum(runs[n].n_episodes for n in done)
    open_runs = [n for n in runs if n not in done]
    bar = tqdm(total=total_eps, initial=finished_eps + sum(counter.count(n) for n in open_runs), unit="ep",
               desc="sweep", disable=not progress, mininterval=1, dynamic_ncols=True)
    pending: dict[Any, list[str]] = {}
    trained: list[str] = []
    failures: dict[str, str] = {}
    finished: set[str] = set()  # runs of completed tasks

    def refresh() -> None:
        complete = [n for n in open_runs if n in finished or (dirs[n] / "model.pt").exists()]
        eps = finished_eps + sum(runs[n].n_episodes if n in complete else counter.count(n) for n in open_runs)
        bar.set_postfix_str(f"runs {len(done) + len(complete)}/{len(runs)}", refresh=False)
        bar.update(max(0, eps - bar.n))

    with interrupt_on_signals():  # after Ray's start, which installs its own SIGTERM handler in the driver
        try:
            refresh()
            while queue or pending:
                while queue and len(pending) < slots:
                    names = queue.pop(0)
                    ref = task.remote(names, [runs[n].to_dict() for n in names], root, marker, device, lock_timeout_s)
                    pending[ref] = names
                ready, _ = ray.wait(list(pending), num_returns=1, timeout=poll_s)
                for ref in ready:
                    names = pending.pop(ref)
                    try:
                        for r in ray.get(ref):
                            if r["trained"]:
                                trained.append(r["name"])
                    except Exception as exc:  # RayTaskError (its cause), WorkerCrashedError after the retries
                        cause = getattr(exc, "cause", None) or exc
                        first = (str(cause).strip().splitlines() or [""])[0]
                        for n in names:
                            if not is_finished(dirs[n], runs[n]):
                                failures[n] = f"{type(cause).__name__}: {first}"
                    finished.update(n for n in names if n not in failures)
                refresh()
        except KeyboardInterrupt:
            bar.close()
            _stop_tasks(ray, list(pending), grace_s)
            n_done = len(done) + sum(is_finished(dirs[n], runs[n]) for n in open_runs)
            saved = [f"{n} at episode {_checkpoint_episode(dirs[n])}" for n in open_runs
                     if not is_finished(dirs[n], runs[n]) and _checkpoint_episode(dirs[n])]
            print(f"sweep interrupted: {n_done} of {len(runs)} runs finished"
                  + (f"; checkpoints of {'; '.join(saved)}" if saved else "")
                  + "; run it again to resume the others from their checkpoints", file=sys.stderr)
            raise
    bar.close()
    return trained, failures


def _stop_tasks(ray, refs: list, grace_s: float) -> None:
    """Ask running tasks to stop (each saves its checkpoints, :func:`_train_task`); wait up to ``grace_s``;
    force what is left (and everything on a second Ctrl-C)."""
    for ref in refs:
        ray.cancel(ref, force=False)  # a KeyboardInterrupt (SIGINT handler) in the task's worker
    if refs:
        print(f"sweep: stopping {len(refs)} task(s); each saves its runs where they are "
              "(Ctrl-C again to stop at once, losing what is not saved)", file=sys.stderr, flush=True)
    left = refs
    try:
        _, left = ray.wait(refs, num_returns=len(refs), timeout=grace_s)
    except KeyboardInterrupt:
        pass
    for ref in left:  # only tasks still running: cancelling a finished one can trip Ray's task manager
        with contextlib.suppress(Exception):
            ray.cancel(ref, force=True)


def results_table(runs: Mapping[str, DQNConfig], dirs: Mapping[str, Path], summaries: Mapping[str, dict]) -> pd.DataFrame:
    """One row per run: the config values that vary (size and algorithm always), seed, greedy success
    over all start states, path length over the BFS optimum, training steps and wall time."""
    from .evaluation import evaluate, over_optimal
    from .training import load_model

    vary = [k for k in varying_fields(runs.values()) if k not in ("size", "algorithm", "seed", "room")]
    rows = []
    for name, cfg in runs.items():
        if isinstance(cfg, RoomConfig):
            rows.append(_room_row(name, cfg, dirs[name], summaries[name], vary))
            continue
        net, _ = load_model(dirs[name], cfg.size)
        ev = evaluate(net, cfg.size, cfg.max_steps)
        s = summaries[name]
        ratio = over_optimal(ev)
        row = {"run": name, "size": cfg.size, "algorithm": cfg.algorithm}
        row.update({k: format_value(getattr(cfg, k)) if k == "hidden" else getattr(cfg, k) for k in vary})
        row.update({
            "seed": cfg.seed, "episodes": int(s["episodes"]),
            "success_pct": round(100 * float(ev.success.mean()), 2),
            "succeeded": int(ev.success.sum()), "starts": len(ev),
            "path_ratio": round(ratio, 4) if math.isfinite(ratio) else None,
            "train_steps": int(s["env_steps"]), "wall_s": round(float(s["wall_s"]), 1),
        })
        rows.append(row)
    return pd.DataFrame(rows)


def _room_row(name: str, cfg: RoomConfig, run_dir: Path, summary: Mapping[str, Any], vary: list[str]) -> dict[str, Any]:
    """A room run's row: its greedy evaluation (``evaluation.csv.gz``) as rates, beside the empty rooms' columns."""
    from .room_training import read_evaluation

    ev = read_evaluation(run_dir, cfg)
    rates = ev.rates()
    ratio = rates["path_over_optimum"]
    row: dict[str, Any] = {"run": name, "size": cfg.size, "algorithm": cfg.algorithm, "room": cfg.room}
    row.update({k: format_value(getattr(cfg, k)) if k == "hidden" else getattr(cfg, k) for k in vary})
    row.update({
        "seed": cfg.seed, "episodes": int(summary["episodes"]),
        "success_pct": round(100 * rates["success_rate"], 2),
        "succeeded": int((ev.outcome == 0).sum()), "starts": len(ev.outcome),
        "collision_pct": round(100 * rates["collision_rate"], 2), "timeout_pct": round(100 * rates["timeout_rate"], 2),
        "path_ratio": round(ratio, 4) if math.isfinite(ratio) else None,
        "train_steps": int(summary["env_steps"]), "wall_s": round(float(summary["wall_s"]), 1),
    })
    return row


COLUMN_FORMATS = {"success_pct": "{:.2f}", "collision_pct": "{:.2f}", "timeout_pct": "{:.2f}", "path_ratio": "{:.3f}", "wall_s": "{:.1f}"}


def table_markdown(table: pd.DataFrame) -> str:
    """The results table as Markdown: integers as integers, fixed decimals for the measured columns."""
    shown = table.copy()
    for col, fmt in COLUMN_FORMATS.items():
        if col in shown:
            shown[col] = [fmt.format(v) if v is not None and v == v else "" for v in shown[col]]
    return markdown_table(shown, floatfmt="g")


# ----------------------------------------------------------------------------- CLI
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m hsp_lib.rl.sweep", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("grid", nargs="?", help="grid file (YAML or JSON mapping of DQNConfig fields); flags override it")
    ap.add_argument("--root", required=True, help="the sweep's results folder (shared by every node on a cluster)")
    ap.add_argument("--size", type=int, nargs="+", help="grid sizes (axis)")
    ap.add_argument("--algorithm", nargs="+", help="algorithms (axis): dqn hsp-dqn hsp-gated")
    ap.add_argument("--seeds", type=int, nargs="+", help="seeds (axis)")
    ap.add_argument("--set", action="append", metavar="FIELD=V[,V...]", help="any DQNConfig field; several values make an axis")
    ap.add_argument("--address", default=None,
                    help="Ray cluster: host:port, ray://host:10001, auto (the cluster this machine runs), or local "
                         "(a Ray of the sweep's own; the default when RAY_ADDRESS is not set)")
    ap.add_argument("--cpus", type=int, default=None, help="CPUs for the sweep (local Ray: its size; cluster: a cap)")
    ap.add_argument("--cpus-per-task", type=float, default=1, help="CPUs each population task asks for")
    ap.add_argument("--population", type=int, default=None,
                    help="runs per task (default: 1 on a CPU; on a GPU one population per task slot)")
    ap.add_argument("--device", default="cpu", help="where each population trains: cpu, or cuda (one GPU per task)")
    ap.add_argument("--gpus-per-task", type=float, default=0, help="GPUs each task asks for (default: 1 with --device cuda)")
    ap.add_argument("--max-retries", type=int, default=3, help="Ray reruns of a task whose worker died")
    ap.add_argument("--connect-timeout", type=float, default=10.0, help="seconds to wait for the cluster's head")
    ap.add_argument("--dry-run", action="store_true", help="print the runs and their state, train nothing")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    try:
        runs = as_runs(grid_from_args(args), source=args.grid or "flags")
        if args.dry_run:
            for n, c in runs.items():
                episode = _checkpoint_episode(Path(args.root) / n)
                state = ("finished" if is_finished(Path(args.root) / n, c)
                         else f"resume from episode {episode}" if episode else "to train")
                print(f"{n}  ({c.n_episodes} episodes, {state})")
            return 0
        result = run(runs, args.root, address=args.address, cpus=args.cpus, cpus_per_task=args.cpus_per_task,
                     population=args.population, max_retries=args.max_retries, progress=not args.no_progress,
                     device=args.device, gpus_per_task=args.gpus_per_task,
                     connect_timeout_s=args.connect_timeout)
    except (ValueError, FileNotFoundError, ConnectionError, SweepError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130  # the sweep printed what was finished; the checkpoints are kept
    print(table_markdown(result.table))
    print(f"{len(result.runs)} runs ({len(result.trained)} trained now) in {result.wall_s / 60:.1f} min; "
          f"table: {Path(args.root) / 'sweep.csv'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
