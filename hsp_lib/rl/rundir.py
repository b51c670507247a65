"""A training run's folder: its name, its state and the checks that keep results of different training apart.

Every part of the kit that trains or reads runs (the trainer, the sweep, the study, notebooks 02, 03
and 08, the live run's default model) goes through this module, so a run folder means one thing
everywhere.

Name. ``<size>x<size>/<algorithm>/[<field>=<value>,.../]seed<k>`` (:func:`run_name`,
:func:`config_run_name`): the fields of a sweep's other axes appear only when they vary; a study puts
``<stage>/<reading>/`` in front (``prefix``).

Files. The trainer writes ``config.json`` (the :class:`~hsp_lib.rl.agent.DQNConfig`), ``log.csv``
(one row per episode), ``checkpoint.pt`` (resume), and when the run ends ``model.pt``,
``qvalues.csv.gz``, ``log.csv.gz`` and ``summary.json``. What git keeps of a finished run is
:data:`FINISHED_FILES` (notebook 02 keeps ``model.pt`` too).

State (:func:`run_state`). ``open``: not finished (nothing there, or a checkpoint to resume).
``finished``: every file of :data:`FINISHED_FILES`, the config asked for, a ``summary.json`` of all
``n_episodes``, and training of today's semantics. ``stale``: finished, but by training of other
semantics; its results are never mixed with today's (:class:`StaleRunError` where a caller needs
them). A folder holding another config is an error (:class:`RunFolderError`), never silently reused.

Semantics and bits. Two things can be meant by "the same training":

- *semantics*: the update's arithmetic and the data flow of training (what a config trains to, up
  to rounding). Its key is :data:`TRAINING_SEMANTICS`, written into every ``summary.json`` and
  checkpoint. It changes only when the training of some existing config changes; docstrings,
  refactors, new defaulted config fields and dependencies do not change it. The golden training
  logs (:mod:`hsp_lib.rl.golden`, ``tests/test_golden.py``) guard it: a change to the arithmetic fails
  them, and their writer refuses new golden logs under an unchanged key.
- *bits*: the exact log and weights. They also depend on the CPU, the ISA torch dispatches to, the
  thread count and the numeric packages, so each run records those (``summary.json``'s ``machine``,
  :func:`hsp_lib.kit.machine.machine_record`) beside the commit that trained it, and on the sequence
  of floating-point operations the update is computed with, its *arithmetic*
  (:data:`TRAINING_ARITHMETIC`, recorded beside the semantics key). The same config on the same
  machine under the same arithmetic gives the same bits (:func:`same_bits_expected`); on another CPU,
  or under another arithmetic of the same semantics, the same results up to rounding and, over seeds,
  the same distribution of results.

Runs finished before the key existed carry the byte fingerprint of the training modules instead
(``summary.json``'s ``code``). :data:`LEGACY_CODE` maps each such fingerprint to the semantics its
code has: the golden logs were made with that code and today's code passes them.
"""
from __future__ import annotations

import json
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, Literal

from .agent import DQNConfig

TRAINING_SEMANTICS = "hsp-train-1"
"""Key of today's training semantics. Bump it (``hsp-train-2``, ...) exactly when the arithmetic or the
data flow of training changes for some existing config, and write new golden logs
(``python -m hsp_lib.rl.golden write``); every finished run of the old key then counts as stale."""

TRAINING_ARITHMETIC = "fused-1"
"""Key of today's arithmetic of the update: how the trainer computes it, op by op (the forward pass over
``[s; s2]`` where there is no target network, RMSprop in ``torch._foreach`` calls). Another arithmetic
of the same semantics computes the same numbers up to rounding (it passes the golden logs within their
tolerances) but may differ in the last bits, so bits are promised only between runs of one arithmetic.
Bump it (``fused-2``, ...) when the trainer's op sequence changes in a way that can change a result's
bits without changing its semantics."""
REFERENCE_ARITHMETIC = "reference-1"
"""The readable reference arithmetic: two forward passes per update and RMSprop exactly as
``torch.optim.RMSprop`` computes it, tensor by tensor
(:meth:`~hsp_lib.rl.popnet.PopulationNet.rmsprop_reference`). Every run, checkpoint and golden log
that records no arithmetic was made with it; ``PopulationTrainer(arithmetic=REFERENCE_ARITHMETIC)``
still trains with it (bit for bit the committed runs, on their machine)."""
ARITHMETICS = (TRAINING_ARITHMETIC, REFERENCE_ARITHMETIC)
"""The arithmetics the trainer can compute with."""

LEGACY_CODE: dict[str, str] = {
    "b4e22facaed1b4e4": "hsp-train-1",
}
"""Byte fingerprints (sha256 of the seven training modules and ``environment.txt``, first 16 hex digits)
written by runs finished before :data:`TRAINING_SEMANTICS` existed, and the semantics of the code they
name. ``b4e22facaed1b4e4`` is the training code of every committed run of notebooks 02 and 08: the golden
logs were written by exactly that code, and today's training reproduces them. The study's archived runs
(fingerprint ``ace4846e6856b742``, an earlier update) have no entry and stay stale."""

FINISHED_FILES = ("config.json", "summary.json", "log.csv.gz", "qvalues.csv.gz")
"""The files of a finished run that git keeps (the weights are in ``qvalues.csv.gz`` as far as any
evaluation needs them; ``model.pt`` is optional)."""

ROOM_TRAINING_SEMANTICS = "hsp-room-train-1"
"""Key of the semantics of the room trainer (:class:`~hsp_lib.rl.room_training.RoomTrainer`, the runs in the
rooms with obstacles): a code path of its own (observation replay, a dense network), keyed apart from
:data:`TRAINING_SEMANTICS` so that neither trainer's change marks the other's runs stale."""

ROOM_FINISHED_FILES = ("config.json", "summary.json", "log.csv.gz", "evaluation.csv.gz")
"""The files of a finished room run that git keeps: the greedy evaluation stands in for the Q-table (the
observation of an obstacle room is not a function of the agent's cell)."""

RunState = Literal["open", "finished", "stale"]


class RunFolderError(ValueError):
    """A run folder that cannot be used as it is (another config, unreadable files)."""


class StaleRunError(RunFolderError):
    """A finished run trained under other training semantics than today's."""


# ----------------------------------------------------------------------------- names
def grid_name(size: int) -> str:
    """``16`` -> ``"16x16"``."""
    return f"{int(size)}x{int(size)}"


def format_value(value: Any) -> str:
    """A config value as it appears in a run name (``0.95``, ``True``, ``512-256-64``)."""
    if isinstance(value, list | tuple):
        return "-".join(map(str, value))
    return str(value)


def run_name(size: int, algorithm: str, seed: int | None = None, axes: Mapping[str, Any] | None = None,
             prefix: str = "") -> str:
    """``run_name(16, "hsp-dqn", 0)`` -> ``"16x16/hsp-dqn/seed0"``; with ``axes`` (other fields that vary
    in a sweep) ``"16x16/dqn/gamma=0.9,target_update=500/seed0"``; with ``prefix`` (a study's
    ``stage/reading``) in front. Without a seed, the group the seeds share (``"16x16/hsp-dqn"``)."""
    parts = [prefix.strip("/")] if prefix else []
    parts += [grid_name(size), algorithm]
    if axes:
        parts.append(",".join(f"{k}={format_value(v)}" for k, v in axes.items()))
    if seed is not None:
        parts.append(f"seed{int(seed)}")
    return "/".join(parts)


def config_run_name(cfg: DQNConfig, named: Iterable[str] = (), prefix: str = "") -> str:
    """The name of the run of ``cfg``; ``named``: the config fields to spell out (a sweep's other axes)."""
    axes = {k: getattr(cfg, k) for k in named}
    room = getattr(cfg, "room", None)
    if room is not None:  # a RoomConfig: the room's name in place of the grid size
        parts = [prefix.strip("/")] if prefix else []
        rest = run_name(cfg.size, cfg.algorithm, cfg.seed, axes=axes).split("/", 1)[1]
        return "/".join([*parts, room, rest])
    return run_name(cfg.size, cfg.algorithm, cfg.seed, axes=axes, prefix=prefix)


# ----------------------------------------------------------------------------- configs
def config_diff(saved: DQNConfig, wanted: DQNConfig) -> dict[str, tuple[Any, Any]]:
    """``field -> (saved, wanted)`` for every field where the two configs differ."""
    a, b = saved.to_dict(), wanted.to_dict()
    return {k: (a.get(k), b.get(k)) for k in [*a, *(k for k in b if k not in a)] if a.get(k) != b.get(k)}


def check_config(saved: DQNConfig, wanted: DQNConfig, where: str | Path, what: str = "folder") -> None:
    """A :class:`RunFolderError` naming ``where`` and every differing field unless the configs are equal."""
    if saved != wanted:
        raise RunFolderError(f"{where}: made with a different config {config_diff(saved, wanted)} ({what}, now); "
                             "delete it or use another folder")


def read_json(path: Path) -> dict[str, Any]:
    """A JSON object from ``path`` (a :class:`RunFolderError` naming the file if it is not one)."""
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise RunFolderError(f"{path}: missing") from None
    except (OSError, ValueError) as exc:
        raise RunFolderError(f"{path}: not readable JSON ({exc}); delete the run folder to retrain it") from None
    if not isinstance(data, dict):
        raise RunFolderError(f"{path}: holds a {type(data).__name__}, not a JSON object")
    return data


def config_from_dict(data: Mapping[str, Any], source: str = "config") -> DQNConfig:
    """A config dict as a :class:`DQNConfig`, or as a :class:`~hsp_lib.rl.room_config.RoomConfig` when it
    names a ``room``."""
    if isinstance(data, Mapping) and "room" in data:
        from .room_config import RoomConfig

        return RoomConfig.from_dict(dict(data), source=source)
    return DQNConfig.from_dict(data, source=source)  # type: ignore[arg-type]


def finished_files(cfg: DQNConfig) -> tuple[str, ...]:
    """:data:`ROOM_FINISHED_FILES` for a room run, else :data:`FINISHED_FILES`."""
    return ROOM_FINISHED_FILES if hasattr(cfg, "room") else FINISHED_FILES


def semantics_key(cfg: DQNConfig) -> str:
    """The semantics key today's training of ``cfg`` writes (:data:`ROOM_TRAINING_SEMANTICS` for a room run)."""
    return ROOM_TRAINING_SEMANTICS if hasattr(cfg, "room") else TRAINING_SEMANTICS


def read_config(run_dir: str | Path) -> DQNConfig:
    """The run's ``config.json`` as a :class:`DQNConfig` (a :class:`~hsp_lib.rl.room_config.RoomConfig` when it
    names a room; errors name the file and the field)."""
    path = Path(run_dir) / "config.json"
    data = read_json(path)
    try:
        return config_from_dict(data, source=str(path))
    except (TypeError, ValueError) as exc:
        raise RunFolderError(str(exc)) from None


def write_json(path: Path, data: Mapping[str, Any]) -> None:
    """Write a JSON object atomically (a reader never sees half a file)."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2) + "\n")
    os.replace(tmp, path)


# ----------------------------------------------------------------------------- semantics
def semantics_of(record: Mapping[str, Any]) -> str | None:
    """The training semantics a ``summary.json`` or checkpoint names (its ``semantics``, else the one
    :data:`LEGACY_CODE` gives its byte fingerprint ``code``); None when it names none that is known."""
    key = record.get("semantics")
    if isinstance(key, str) and key:
        return key
    code = record.get("code")
    return LEGACY_CODE.get(code) if isinstance(code, str) else None


def arithmetic_of(record: Mapping[str, Any]) -> str:
    """The arithmetic a ``summary.json``, checkpoint or golden ``golden.json`` names: its ``arithmetic``,
    else :data:`REFERENCE_ARITHMETIC` (what everything made before the key existed was computed with)."""
    key = record.get("arithmetic")
    return key if isinstance(key, str) and key else REFERENCE_ARITHMETIC


BIT_KEYS = ("cpu", "isa", "packages")
"""The fields of :func:`hsp_lib.kit.machine.machine_record` that decide the bits besides the arithmetic."""


def same_bits_expected(record: Mapping[str, Any], machine: Mapping[str, Any], arithmetic: str) -> bool:
    """Whether training like ``record``'s (a ``summary.json`` or ``golden.json``: its ``machine`` and
    arithmetic) gives the same bits as training on ``machine`` with ``arithmetic``: the same CPU, ISA and
    numeric packages, and the same arithmetic."""
    then = record.get("machine")
    if not isinstance(then, Mapping):
        return False
    return all(then.get(k) == machine.get(k) for k in BIT_KEYS) and arithmetic_of(record) == arithmetic


# ----------------------------------------------------------------------------- state
def run_state(run_dir: str | Path, cfg: DQNConfig) -> RunState:
    """``open``, ``finished`` or ``stale`` (see the module docstring); a :class:`RunFolderError` when the
    folder holds a run of another config or an unreadable ``config.json`` / ``summary.json``."""
    run_dir = Path(run_dir)
    if (run_dir / "config.json").exists():
        check_config(read_config(run_dir), cfg, run_dir)
    if not all((run_dir / f).exists() for f in finished_files(cfg)):
        return "open"
    summary = read_json(run_dir / "summary.json")
    if summary.get("episodes") != cfg.n_episodes:
        return "open"
    return "finished" if semantics_of(summary) == semantics_key(cfg) else "stale"


def is_finished(run_dir: str | Path, cfg: DQNConfig) -> bool:
    """Whether the run is finished under today's semantics; a :class:`StaleRunError` if it is stale."""
    state = run_state(run_dir, cfg)
    if state == "stale":
        summary = read_json(Path(run_dir) / "summary.json")
        named = summary.get("semantics") or f"code fingerprint {summary.get('code')!r}"
        raise StaleRunError(f"{run_dir}: trained under other training semantics ({named}; today's "
                            f"{semantics_key(cfg)!r}); results of different training are never mixed: delete "
                            "the run folder (or use another root) to retrain it")
    return state == "finished"


def split_runs(runs: Mapping[str, DQNConfig], root: str | Path) -> tuple[list[str], list[str]]:
    """``(finished, open)`` run names under ``root`` (a stale or foreign run folder is an error)."""
    finished: list[str] = []
    todo: list[str] = []
    for name, cfg in runs.items():
        (finished if is_finished(Path(root) / name, cfg) else todo).append(name)
    return finished, todo


def read_summary(run_dir: str | Path) -> dict[str, Any]:
    """The run's ``summary.json``."""
    return read_json(Path(run_dir) / "summary.json")


__all__ = ["TRAINING_SEMANTICS", "ROOM_TRAINING_SEMANTICS", "ROOM_FINISHED_FILES", "config_from_dict",
           "finished_files", "semantics_key", "TRAINING_ARITHMETIC", "REFERENCE_ARITHMETIC", "ARITHMETICS", "BIT_KEYS",
           "arithmetic_of", "same_bits_expected", "LEGACY_CODE", "FINISHED_FILES", "RunState", "RunFolderError", "StaleRunError",
           "grid_name", "format_value", "run_name", "config_run_name", "config_diff", "check_config", "read_json",
           "read_config", "write_json", "semantics_of", "run_state", "is_finished", "split_runs", "read_summary"]
