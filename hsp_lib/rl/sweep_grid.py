"""A sweep's grid: a mapping of config fields to values, lists making axes, expanded to named runs
(the rules are in :mod:`hsp_lib.rl.sweep`'s docstring); from a YAML/JSON file and the command line's flags."""
from __future__ import annotations

import argparse
import dataclasses
import difflib
import itertools
import json
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from .agent import DQNConfig
from .room_config import RoomConfig
from .rundir import config_from_dict, config_run_name

FIELDS = [f.name for f in dataclasses.fields(DQNConfig)]
ROOM_FIELDS = [f.name for f in dataclasses.fields(RoomConfig)]


def _check_field(name: str, source: str, room: bool = False) -> None:
    known = ROOM_FIELDS if room else FIELDS
    if name not in known:
        close = difflib.get_close_matches(name, ROOM_FIELDS, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        what = "RoomConfig" if room else "DQNConfig"
        raise ValueError(f"{source}: unknown {what} field {name!r}{hint}; known fields: {', '.join(known)}")


def _is_axis(name: str, value: Any) -> bool:
    if name == "hidden":
        return isinstance(value, list | tuple) and len(value) > 0 and all(isinstance(v, list | tuple) for v in value)
    return isinstance(value, list | tuple)


def expand(grid: Mapping[str, Any], source: str = "grid") -> dict[str, DQNConfig]:
    """The runs of a grid, ``name -> DQNConfig``, in grid order (see :mod:`hsp_lib.rl.sweep`)."""
    if not isinstance(grid, Mapping):
        raise ValueError(f"{source}: a grid is a mapping of DQNConfig fields to values, not {type(grid).__name__}")
    if not grid:
        raise ValueError(f"{source}: empty grid (no fields, so no runs)")
    room_grid = "room" in grid
    for name in grid:
        _check_field(str(name), source, room_grid)
    axes = {k: list(v) for k, v in grid.items() if _is_axis(k, v)}
    for k, v in axes.items():
        if not v:
            raise ValueError(f"{source}: axis {k!r} is an empty list: the grid has no runs")
    fixed = {k: v for k, v in grid.items() if k not in axes}
    sizes = axes.get("room" if room_grid else "size", [fixed.get("room" if room_grid else "size", DQNConfig.size)])
    for k, v in fixed.items():
        if isinstance(v, Mapping):
            missing = [s for s in sizes if s not in v and str(s) not in v]
            if missing:
                raise ValueError(f"{source}: field {k!r} is given per grid size but has no value for size {missing[0]}")
    named = [k for k, v in axes.items() if len(v) > 1 and k not in ("size", "algorithm", "seed", "room")]
    configs: dict[str, DQNConfig] = {}
    keys = list(axes)
    for values in itertools.product(*(axes[k] for k in keys)):
        point = dict(zip(keys, values))
        key = "room" if room_grid else "size"
        size = point.get(key, fixed.get(key, DQNConfig.size))
        d = {k: (v.get(size, v.get(str(size))) if isinstance(v, Mapping) else v) for k, v in fixed.items()}
        d.update(point)
        if room_grid and "size" not in d:
            from .rooms import get_room

            try:
                d["size"] = get_room(d["room"]).size
            except ValueError as exc:
                raise ValueError(f"{source}: run {point}: {exc}") from None
        try:
            cfg = config_from_dict(d, source=source)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{source}: run {point}: {exc}") from None
        configs[config_run_name(cfg, named)] = cfg
    return configs


def varying_fields(configs: Iterable[DQNConfig]) -> list[str]:
    """The DQNConfig fields whose value differs between the given configs, in field order."""
    dicts = [c.to_dict() for c in configs]
    return [k for k in ROOM_FIELDS if len({json.dumps(d.get(k)) for d in dicts}) > 1]


def as_runs(configs_or_grid: Any, source: str = "grid") -> dict[str, DQNConfig]:
    """Accept a grid mapping, a ``name -> DQNConfig`` dict or a list of configs; ``name -> DQNConfig``."""
    if isinstance(configs_or_grid, Mapping) and configs_or_grid and all(
            isinstance(v, DQNConfig) for v in configs_or_grid.values()):
        runs = dict(configs_or_grid)
    elif isinstance(configs_or_grid, Mapping):
        runs = expand(configs_or_grid, source)
    elif isinstance(configs_or_grid, list | tuple):
        if not all(isinstance(c, DQNConfig) for c in configs_or_grid):
            raise ValueError(f"{source}: a list of runs must hold DQNConfig objects")
        named = [k for k in varying_fields(configs_or_grid) if k not in ("size", "algorithm", "seed", "room")]
        runs = {}
        for c in configs_or_grid:
            name = config_run_name(c, named)
            if name in runs:
                raise ValueError(f"{source}: two runs would share the folder {name!r} (identical configs?)")
            runs[name] = c
    else:
        raise ValueError(f"{source}: expected a grid mapping, a dict of DQNConfig or a list of DQNConfig, "
                         f"not {type(configs_or_grid).__name__}")
    if not runs:
        raise ValueError(f"{source}: empty grid (no runs)")
    for name in runs:
        if name.startswith("/") or ".." in Path(name).parts:
            raise ValueError(f"{source}: run name {name!r} must be a relative folder inside the sweep root")
    return runs


def load_grid(path: str | Path) -> dict[str, Any]:
    """A grid from a YAML or JSON file (JSON is YAML), with errors naming the file."""
    import yaml

    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no such grid file") from None
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not valid YAML/JSON ({exc})") from None
    if data is None:
        raise ValueError(f"{path}: empty grid (the file holds no fields)")
    if not isinstance(data, dict):
        raise ValueError(f"{path}: a grid file holds a mapping of DQNConfig fields, not a {type(data).__name__}")
    return data


def _parse_value(text: str) -> Any:
    import yaml

    return yaml.safe_load(text)


def grid_from_args(args: argparse.Namespace) -> dict[str, Any]:
    grid: dict[str, Any] = load_grid(args.grid) if args.grid else {}
    if args.size:
        grid["size"] = args.size
    if args.algorithm:
        grid["algorithm"] = args.algorithm
    if args.seeds:
        grid["seed"] = args.seeds
    for item in args.set or []:
        field, eq, value = item.partition("=")
        if not eq:
            raise ValueError(f"--set {item!r}: expected FIELD=VALUE or FIELD=V1,V2,...")
        field = field.strip()
        _check_field(field, f"--set {item!r}")
        parts = [_parse_value(v) for v in value.split(",")]
        grid[field] = parts if len(parts) > 1 else parts[0]
    return grid
