"""Checks of notebook profiles (``notebooks/profiles/*.yaml``) and notebook parameter values, up front,
with one clear error naming the file (or ``-p``), the field and the problem.

What is valid (the rule the runner applies to profile files and ``-p name=value`` alike):

- Values are YAML, read by :func:`strict_yaml`, with stricter scalars than PyYAML's YAML 1.1: an
  integer is written in decimal without leading zeros (``16``, ``-3``, ``0``; not ``0x10``, ``0o20``,
  ``010``, ``1_000`` or ``1:30``, which YAML 1.1 reads as 16, 16, 8, 1000 and 90), a float has a
  point or an exponent (``0.5``, ``2.``, ``1e-3``; an integer is also accepted where a float is
  declared); ``.inf``, ``.nan`` and the like stay strings, so a float parameter rejects them;
  booleans are ``true``/``false`` only (``yes``, ``on``, ``True`` stay strings). No tags
  (``!!python/...``) are accepted.
- A profile is a mapping with ``results_dir`` (a string), ``timeout_s`` (a positive integer, seconds
  per cell) and ``notebooks`` (a mapping of notebook name to a mapping with ``parameters``, a
  mapping, and ``expected_minutes``, a number >= 0).
- After the type check every parameter's value must make sense (:data:`RULES`: ranges, choices,
  list lengths), so a negative tile size or an unknown algorithm fails before the notebook starts.
"""
from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import yaml

REPO = Path(__file__).resolve().parents[2]


def shown_path(path: Path) -> str:
    """``path`` as an error shows it: relative to the repository when it lies inside it."""
    path = Path(path)
    resolved = path.resolve()
    return str(resolved.relative_to(REPO)) if resolved.is_relative_to(REPO) else str(path)


class StrictLoader(yaml.SafeLoader):
    """SafeLoader with YAML 1.2 core-schema scalars (decimal ints, decimal/scientific floats, true/false)."""


StrictLoader.yaml_implicit_resolvers = {
    k: [(tag, rx) for tag, rx in v if tag not in ("tag:yaml.org,2002:int", "tag:yaml.org,2002:float",
                                                   "tag:yaml.org,2002:bool")]
    for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()}
StrictLoader.add_implicit_resolver("tag:yaml.org,2002:bool", re.compile(r"^(?:true|false)$"), list("tf"))
StrictLoader.add_implicit_resolver("tag:yaml.org,2002:int", re.compile(r"^[-+]?(?:0|[1-9][0-9]*)$"),
                                   list("-+0123456789"))
StrictLoader.add_implicit_resolver("tag:yaml.org,2002:float",
                                   re.compile(r"^[-+]?(?:(?:[0-9]+\.[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?"
                                              r"|[0-9]+[eE][-+]?[0-9]+)$"),
                                   list("-+0123456789."))


def strict_yaml(text: str) -> Any:
    """Parse ``text`` with :class:`StrictLoader` (raises ``yaml.YAMLError``)."""
    return yaml.load(text, Loader=StrictLoader)  # noqa: S506 (a SafeLoader subclass)


def read_profile(path: Path, error=ValueError) -> dict:
    """The profile at ``path``, checked (raises ``error`` naming the file and the field)."""
    name = shown_path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise error(f"{name}: not a text file ({e.reason} at byte {e.start})") from None
    try:
        data = strict_yaml(text)
    except yaml.YAMLError as e:
        raise error(f"{name}: not valid YAML ({str(e).splitlines()[0]})") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise error(f"{name}: a profile is a mapping (results_dir, timeout_s, notebooks), got a "
                    f"{type(data).__name__}")
    if "results_dir" in data and not isinstance(data["results_dir"], str):
        raise error(f"{name}: results_dir must be a string (a folder), got {data['results_dir']!r}")
    t = data.get("timeout_s")
    if "timeout_s" in data and (isinstance(t, bool) or not isinstance(t, int) or t <= 0):
        raise error(f"{name}: timeout_s must be a positive integer (seconds per cell), got {t!r}")
    nbs = data.get("notebooks")
    if nbs is not None and not isinstance(nbs, dict):
        raise error(f"{name}: notebooks must be a mapping of notebook name to its settings, got a "
                    f"{type(nbs).__name__}")
    for nb, entry in (nbs or {}).items():
        if entry is None:
            continue
        if not isinstance(entry, dict):
            raise error(f"{name}: notebook {nb}: must be a mapping (parameters, expected_minutes), "
                        f"got {entry!r}")
        if "parameters" in entry and not isinstance(entry["parameters"] or {}, dict):
            raise error(f"{name}: notebook {nb}: parameters must be a mapping of name to value, got a "
                        f"{type(entry['parameters']).__name__}")
        t = entry.get("timeout_s", 1)
        if isinstance(t, bool) or not isinstance(t, int) or t <= 0:
            raise error(f"{name}: notebook {nb}: timeout_s must be a positive integer (seconds per cell), got {t!r}")
        m = entry.get("expected_minutes", 0)
        if isinstance(m, bool) or not isinstance(m, (int, float)) or not math.isfinite(m) or m < 0:
            raise error(f"{name}: notebook {nb}: expected_minutes must be a number >= 0, got {m!r}")
    return data


# ----------------------------------------------------------------------------- parameter values
ALGORITHMS = ("dqn", "hsp-dqn", "hsp-gated")
ROOM_ALGORITHMS = (*ALGORITHMS, "reverse")  # the obstacle rooms add the reverse curriculum (hsp_lib.rl.room_config)


def _int_in(lo, hi=None):
    return lambda v: lo <= v and (hi is None or v <= hi), f"an integer >= {lo}" if hi is None else f"an integer {lo}..{hi}"


def _num_in(lo, hi, lo_open=False, hi_open=False):
    def ok(v):
        return math.isfinite(v) and (lo < v if lo_open else lo <= v) and (hi is None or (v < hi if hi_open else v <= hi))
    lb, rb = "(" if lo_open else "[", ")" if hi_open else "]"
    return ok, f"a finite number in {lb}{lo}, {'inf' if hi is None else hi}{rb}"


def _one_of(*choices):
    return lambda v: v in choices, f"one of {list(choices)}"


def _each(rule, n=None):
    ok1, what = rule
    return (lambda v: (n is None or len(v) == n) and all(ok1(x) for x in v),
            f"a list of {n if n is not None else 'any number of'} values, each {what}")


READING_KEYS = ("a", "b", "c", "d", "e", "f", "g", "h")  # tests check these are hsp_lib.rl.study.READINGS' keys
TRAIN_RECIPES = ("shipped", "single", "widened")  # tests check these are hsp_lib.vision.detector.TRAIN_RECIPES
_RUN = re.compile(r"^(8x8|16x16)/(dqn|hsp-dqn|hsp-gated)$")
_POS = _int_in(1)
_NONNEG = _int_in(0)
_PROB = _num_in(0, 1)

RULES: dict[str, tuple] = {
    # name: (check(value) -> bool, what it must be); the same name means the same thing in every notebook
    "tile_size": _int_in(1, 256), "seed": _NONNEG, "eval_seed": _NONNEG, "sim_seed": _NONNEG,
    "example_state": _each(_NONNEG, 3),
    "sizes": (lambda v: len(v) > 0 and all(x in (8, 16) for x in v), "a non-empty list of grid sizes, each 8 or 16"),
    "algorithms": (lambda v: len(v) > 0 and all(x in ALGORITHMS for x in v), f"a non-empty list, each one of {list(ALGORITHMS)}"),
    "room_algorithms": (lambda v: len(v) > 0 and all(x in ROOM_ALGORITHMS for x in v),
                        f"a non-empty list, each one of {list(ROOM_ALGORITHMS)}"),
    "skip_runs": (lambda v: all(_RUN.match(x) for x in v), "a list of 'SIZExSIZE/algorithm' names, e.g. '16x16/hsp-gated'"),
    "seeds": (lambda v: len(v) > 0 and all(x >= 0 for x in v), "a non-empty list of integers >= 0"),
    "episodes_8": _POS, "episodes_16": _POS, "gamma": _num_in(0, 1, lo_open=True), "target_update": _NONNEG,
    "learning_starts": _NONNEG, "loss_reduction": _one_of("sum", "mean", "keras_batched", "keras_per_sample"), "gate_threshold": _PROB,
    "eps_decay_per": _one_of("episode", "update"),
    "gate_window": _POS, "workers": _int_in(1, 64), "checkpoint_every": _POS, "zone_goals": _int_in(1, 196),
    "train_recipe": _one_of(*TRAIN_RECIPES), "n_train_images": _POS, "train_steps": _POS,
    "train_time_limit_s": _num_in(0, None), "evaluate": _one_of("trained", "shipped"), "n_eval_images": _POS,
    "n_latency_frames": _POS, "real_finetune_steps": _NONNEG,
    "heading_step_deg": _num_in(0, 360, lo_open=True), "box_jitter": _num_in(0, 0.5), "colour_tol": _num_in(0, 255),
    "ref_rank": _int_in(0, 8), "scan_pick": _one_of("first", "middle"), "bilateral_d": _int_in(1, 31),
    "sigma_color": _num_in(0, None, lo_open=True), "n_detector_headings": _POS,
    "robot_id": _int_in(0, 254), "sim_time_scale": _num_in(0, 1000, lo_open=True),
    "p_loss": _num_in(0, 1, hi_open=True), "p_ack_loss": _num_in(0, 1, hi_open=True),
    "p_corrupt": _num_in(0, 1, hi_open=True), "p_drop_frame": _num_in(0, 1, hi_open=True),
    "p_black_frame": _num_in(0, 1, hi_open=True),
    "linear_counts": (lambda v: len(v) > 0 and all(1 <= x <= 9999 for x in v), "a non-empty list of counts 1..9999"),
    "turn_counts": (lambda v: len(v) > 0 and all(1 <= x <= 9999 for x in v), "a non-empty list of counts 1..9999"),
    "repeats": _POS, "table3_reading": _one_of("unit", "small"),
    "sim_pose": (lambda v: len(v) == 3 and all(math.isfinite(x) for x in v), "3 finite numbers (x cm, y cm, heading degrees)"),
    "target_cm": (lambda v: len(v) == 2 and all(math.isfinite(x) for x in v), "2 finite numbers (x cm, y cm)"),
    "heading_method": _one_of("robust", "paper"), "planner": _one_of("greedy", "repair"),
    "turn_tolerance_deg": _num_in(0, 180), "position_tolerance_cm": _num_in(0, None),
    "reply_timeout_s": _num_in(0, 60, lo_open=True),
    # the floor-plane calibration's hidden camera (notebook 06 calibrates it, notebook 07 drives through it)
    "floor_camera_seed": _NONNEG, "floor_tilt_max_deg": _num_in(0, 30), "sim_camera_model": _one_of("hidden", "perfect"),
    "grid_step": _one_of("floor", "box"), "n_compare_scenes": _NONNEG,
    # notebook 08, the open-choice study (reading keys as in hsp_lib.rl.study.READINGS)
    "readings_8": (lambda v: len(v) > 0 and all(x in READING_KEYS for x in v), f"a non-empty list, each one of {list(READING_KEYS)}"),
    "readings_16": _each(_one_of(*READING_KEYS)),
    "literal_reading": _one_of("", *READING_KEYS), "literal_partner": _one_of("", *READING_KEYS),
    "stages": (lambda v: len(v) > 0 and all(x in ("8x8", "8x8-short", "16x16") for x in v),
               "a non-empty list, each one of ['8x8', '8x8-short', '16x16']"),
    "seeds_8": _POS, "literal_seeds": _POS, "literal_episodes": _POS, "seeds_16": _POS, "seeds_16_max": _POS,
    "min_readings_16": _int_in(1, len(READING_KEYS)), "rule_out_margin_floors": _num_in(0, 100), "ci_halfwidth_16": _num_in(0, 100, lo_open=True),
    "population": _POS, "n_boot": _int_in(100, 1_000_000),
    # notebook 10, the obstacle rooms (and the distance levels on the empty room)
    "distance_seeds": _POS, "distance_episodes": _POS,
}


def check_values(nb: str, values: dict, error=ValueError, where: dict[str, str] | None = None) -> None:
    """Every value of ``values`` (already of its declared type) within its rule in :data:`RULES`;
    raises ``error`` naming where the value came from, the value and what it must be. ``where`` maps a
    parameter to its source and field (``"notebooks/profiles/paper.yaml: notebooks.<nb>.parameters.<name>"``,
    ``"command line: -p <name> (for <nb>)"``); without an entry the notebook and the parameter are named.
    Parameters without a rule (paths, free text) are only type-checked."""
    where = where or {}
    for k, v in values.items():
        if k in RULES and isinstance(v, (int, float, str, list)):
            ok, what = RULES[k]
            try:
                good = bool(ok(v))
            except TypeError:
                good = False
            if not good:
                raise error(f"{where.get(k) or f'{nb}: parameter {k!r}'}: must be {what}, got {v!r}")
