"""Checks of what a run folder holds (``config.json``, ``model.pt``) before it is used: one clear error
naming the file, the field and the problem, nothing silently accepted.

:func:`check_fields` checks a config dictionary against a dataclass's field annotations (ints are
ints, not booleans or strings; floats are finite numbers; tuples of ints are lists of positive
ints); :func:`check_state_dict` checks a loaded state_dict's values (tensors, floating point, finite,
the expected shapes). ``DQNConfig.from_dict`` and ``training.load_model`` call them.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any

import torch


def _kind_error(v: Any, annotation: str) -> str | None:
    """What is wrong with ``v`` for a field annotated ``annotation`` (None if nothing)."""
    t = annotation.replace(" ", "")
    if t == "bool":
        return None if isinstance(v, bool) else "must be true or false"
    if t == "int":
        return None if isinstance(v, int) and not isinstance(v, bool) else "must be an integer"
    if t == "float":
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            return "must be a number"
        return None if math.isfinite(v) else "must be finite (not NaN or infinity)"
    if t == "str":
        return None if isinstance(v, str) else "must be a string"
    if t.startswith("tuple[int"):
        if not isinstance(v, (list, tuple)) or not v:
            return "must be a non-empty list of positive integers"
        if any(isinstance(h, bool) or not isinstance(h, int) or h <= 0 for h in v):
            return "must be a non-empty list of positive integers"
        return None
    return None                                                  # annotations the checker does not know


def check_fields(cls, d: Any, source: str) -> None:
    """Raise ValueError naming ``source`` and the field if ``d`` is not a JSON object whose values have
    the types of ``cls``'s fields (unknown names are left to the caller)."""
    if not isinstance(d, dict):
        raise ValueError(f"{source}: must be a JSON object of {cls.__name__} fields, got {type(d).__name__}")
    for f in dataclasses.fields(cls):
        if f.name in d:
            why = _kind_error(d[f.name], str(f.type))
            if why:
                raise ValueError(f"{source}: field {f.name!r} = {d[f.name]!r} {why}")


def check_state_dict(state: dict, expected: dict, source: str) -> None:
    """Every value a finite floating-point tensor of the expected shape (keys checked by the caller)."""
    for k, v in state.items():
        if not isinstance(v, torch.Tensor):
            raise ValueError(f"{source}: entry {k!r} is a {type(v).__name__}, not a tensor")
        if not v.is_floating_point():
            raise ValueError(f"{source}: tensor {k!r} has dtype {v.dtype}, not floating point")
        if k in expected and tuple(v.shape) != tuple(expected[k].shape):
            continue                                             # the caller's shape message says more
        if not torch.isfinite(v).all():
            n = int((~torch.isfinite(v)).sum())
            raise ValueError(f"{source}: tensor {k!r} holds {n} NaN or infinite value(s) of {v.numel()}")
