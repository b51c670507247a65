"""Golden training logs: the guard of the training semantics (:data:`~hsp_lib.rl.rundir.TRAINING_SEMANTICS`).

One case per reading of the study (:data:`~hsp_lib.rl.study.READINGS`) and algorithm: the reading's 8x8
config, seed 0, trained for its first episodes (:data:`CASE_EPISODES`, a few hundred updates each). The
committed golden log (``tests/golden/training/<case>.csv``, with ``golden.json`` naming the semantics key,
the arithmetic that computed it (:func:`~hsp_lib.rl.rundir.arithmetic_of`: absent, the reference
arithmetic), the configs and the machine it was made on) is compared with a fresh run of today's code
(:func:`compare`):

- the discrete columns (level, start, steps, reward, success) exactly, and epsilon to the log's 6 decimals;
- ``mean_loss`` within a relative tolerance (:data:`LOSS_RTOL`, widening per episode by :data:`LOSS_GROWTH`)
  that the last-bit differences of another CPU or ISA pass and a change to the update fails (a loss
  scale off by 1e-3 moves the first losses 40-100x more than the tolerance; ``tests/test_golden.py``
  shows both, the CPU side by running cases under another ISA of torch's).

So a refactor, a docstring or a faster kernel that only rounds differently (another arithmetic of the same
semantics) passes; a change to the
update, the epsilon schedule, the replay or the curriculum fails. When such a change is meant, bump
``TRAINING_SEMANTICS`` and write new golden logs::

    python -m hsp_lib.rl.golden check              # today's code against the golden logs
    python -m hsp_lib.rl.golden write              # refused unless every case agrees, or the key was bumped
"""
from __future__ import annotations

import argparse
import csv
import io
import json
import sys
import tempfile
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .agent import DQNConfig

REPO = Path(__file__).resolve().parents[2]
GOLDEN_DIR = REPO / "tests" / "golden" / "training"
ALGORITHMS = ("dqn", "hsp-dqn", "hsp-gated")
CASE_EPISODES = {"dqn": 12, "hsp-dqn": 20, "hsp-gated": 20}
LITERAL_EPISODES = 3
"""Episodes per case: DQN's early episodes run to the 50-step timeout, HSP's level-1 starts lie next to
the goal, so both cover a few hundred updates (the literal Keras reading (b) 64 times as many steps)."""
EXACT = ("level", "start_x", "start_y", "start_dir", "steps", "reward", "success")
COLUMNS = (*EXACT, "epsilon", "mean_loss")
LOSS_RTOL = 1e-5
"""Relative tolerance of ``mean_loss`` in the first episode with updates; it widens by
:data:`LOSS_GROWTH` per later episode with updates (up to 1)."""
LOSS_GROWTH = 10.0
"""How fast the tolerance widens: last-bit differences of another ISA grow about 2-10x per episode of
about 50 updates here (measured under ``ATEN_CPU_CAPABILITY=default`` against AVX-512), while a real change
shows at once (the loss scale off by 1e-3 moves the first episode's loss by 4e-4 to 1e-3)."""
CHAOS = 1e-3
"""Once the losses of two runs differ by this much (relative), their argmax actions may flip, so later
episodes are not compared (see :func:`compare`)."""
EPS_ATOL = 1.5e-6
"""Absolute tolerance of epsilon: the log rounds it to 6 decimals."""


def case_names() -> list[str]:
    from .study import READINGS

    return [f"{r}-{a}" for r in READINGS for a in ALGORITHMS]


def case_config(name: str) -> DQNConfig:
    """The config of one case (``"g-hsp-dqn"``): reading ``g``'s 8x8 config for the algorithm, seed 0."""
    from .study import READINGS, make_config

    reading, algo = name.split("-", 1)
    if reading not in READINGS or algo not in ALGORITHMS:
        raise ValueError(f"golden case {name!r}: expected <reading>-<algorithm> with a reading of "
                         f"{', '.join(READINGS)} and an algorithm of {', '.join(ALGORITHMS)}")
    episodes = LITERAL_EPISODES if READINGS[reading].fields.get("loss_reduction") == "keras_per_sample" else CASE_EPISODES[algo]
    return make_config(reading, 8, algo, 0, episodes)


def train_case(name: str, trainer: Callable[[DQNConfig, Path], Any] | None = None,
               arithmetic: str | None = None) -> list[dict[str, str]]:
    """Train one case in a temporary folder; its log rows (the :data:`COLUMNS` as the log writes them).
    ``trainer(cfg, folder)`` trains a config into a folder (default: :class:`~hsp_lib.rl.training.Trainer`
    with ``arithmetic``, default today's)."""
    from .rundir import TRAINING_ARITHMETIC

    cfg = case_config(name)
    with tempfile.TemporaryDirectory(prefix="hsp-golden-") as tmp:
        if trainer is None:
            from .training import Trainer

            Trainer(cfg, tmp, arithmetic=arithmetic or TRAINING_ARITHMETIC).train(resume=False, progress=False)
        else:
            trainer(cfg, Path(tmp))
        with open(Path(tmp) / "log.csv", newline="") as fh:
            return [{k: row[k] for k in COLUMNS} for row in csv.DictReader(fh)]


def read_golden(name: str, folder: Path = GOLDEN_DIR) -> list[dict[str, str]]:
    path = folder / f"{name}.csv"
    try:
        with open(path, newline="") as fh:
            return list(csv.DictReader(fh))
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no golden log for case {name!r} (write them: python -m hsp_lib.rl.golden write)") from None


def golden_meta(folder: Path = GOLDEN_DIR) -> dict[str, Any]:
    path = folder / "golden.json"
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: missing (write the golden logs: python -m hsp_lib.rl.golden write)") from None


@dataclass
class Mismatch:
    episode: int
    column: str
    golden: str
    today: str

    def __str__(self) -> str:
        return f"episode {self.episode}: {self.column} golden {self.golden!r}, today {self.today!r}"


def _rel(a: str, b: str) -> float:
    x, y = float(a), float(b)
    diff = abs(x - y)
    return 0.0 if diff <= 2e-8 else diff / max(abs(x), 1e-12)  # the log rounds the loss to 8 decimals


@dataclass
class Comparison:
    """The result of :func:`compare`: the disagreements and how many episodes were compared."""

    mismatches: list[Mismatch]
    compared: int
    episodes: int

    def __bool__(self) -> bool:  # true when the logs disagree
        return bool(self.mismatches)


def compare(golden: list[dict[str, str]], today: list[dict[str, str]], rtol: float = LOSS_RTOL) -> Comparison:
    """Two logs of one case, episode by episode: the discrete columns exactly, epsilon to the log's
    rounding, ``mean_loss`` within ``rtol`` in the first episode with updates and ``LOSS_GROWTH`` times
    more per later one. Where the losses have drifted apart by :data:`CHAOS`, comparing stops after that
    episode: from there on another CPU's rounding may legitimately flip an argmax. On the CPU that made
    the golden logs, every episode is compared (the bits are the same)."""
    out: list[Mismatch] = []
    if len(golden) != len(today):
        out.append(Mismatch(min(len(golden), len(today)) + 1, "episodes", str(len(golden)), str(len(today))))
    j, compared = 0, 0
    for i, (g, t) in enumerate(zip(golden, today), 1):
        compared = i
        for col in EXACT:
            if g[col] != t[col]:
                out.append(Mismatch(i, col, g[col], t[col]))
        if abs(float(g["epsilon"]) - float(t["epsilon"])) > EPS_ATOL:
            out.append(Mismatch(i, "epsilon", g["epsilon"], t["epsilon"]))
        if (g["mean_loss"] == "") != (t["mean_loss"] == ""):
            out.append(Mismatch(i, "mean_loss", g["mean_loss"], t["mean_loss"]))
        elif g["mean_loss"]:
            dev = _rel(g["mean_loss"], t["mean_loss"])
            if dev > min(1.0, rtol * LOSS_GROWTH ** j):
                out.append(Mismatch(i, "mean_loss", g["mean_loss"], t["mean_loss"]))
            j += 1
            if dev > CHAOS:
                break
    return Comparison(out, compared, len(golden))


def max_loss_deviation(golden: list[dict[str, str]], today: list[dict[str, str]]) -> float:
    """The largest relative difference of ``mean_loss`` over the episodes both logs have."""
    dev = 0.0
    for g, t in zip(golden, today):
        if g["mean_loss"] and t["mean_loss"]:
            x, y = float(g["mean_loss"]), float(t["mean_loss"])
            dev = max(dev, abs(x - y) / max(abs(x), 1e-12))
    return dev


def _csv_text(rows: list[dict[str, str]]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, COLUMNS, lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


def write(names: Iterable[str] | None = None, folder: Path = GOLDEN_DIR, force: bool = False) -> list[str]:
    """Write the golden logs of today's code. Refused (ValueError) when golden logs of today's semantics
    key exist and today's code disagrees with one of them: that is a change of semantics, and needs a new
    key first (or ``force``, to replace logs made wrongly)."""
    from ..kit.machine import code_commit, machine_record
    from .rundir import TRAINING_ARITHMETIC, TRAINING_SEMANTICS

    names = list(names or case_names())
    runs = {n: train_case(n) for n in names}
    meta_path = folder / "golden.json"
    if meta_path.exists() and not force:
        old = json.loads(meta_path.read_text())
        if old.get("semantics") == TRAINING_SEMANTICS:
            bad = [n for n in names if (folder / f"{n}.csv").exists() and compare(read_golden(n, folder), runs[n])]
            if bad:
                raise ValueError(f"{meta_path}: today's training disagrees with the golden logs of {', '.join(bad)} "
                                 f"under the same semantics key {TRAINING_SEMANTICS!r}: if the change is meant, bump "
                                 "TRAINING_SEMANTICS in hsp_lib/rl/rundir.py first; otherwise fix the change")
    folder.mkdir(parents=True, exist_ok=True)
    for n, rows in runs.items():
        (folder / f"{n}.csv").write_text(_csv_text(rows))
    meta = {"semantics": TRAINING_SEMANTICS, "arithmetic": TRAINING_ARITHMETIC, "made_by": code_commit(),
            "machine": machine_record(),
            "episodes": {n: case_config(n).n_episodes for n in names}, "loss_rtol": LOSS_RTOL,
            "cases": {n: case_config(n).to_dict() for n in sorted(set(case_names()) | set(names))
                      if (folder / f"{n}.csv").exists()}}
    meta_path.write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n")
    return names


def check(names: Iterable[str] | None = None, folder: Path = GOLDEN_DIR) -> dict[str, Comparison]:
    """Today's code against the golden logs: ``case -> mismatches`` (all empty: same semantics)."""
    return {n: compare(read_golden(n, folder), train_case(n)) for n in (names or case_names())}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m hsp_lib.rl.golden", description=__doc__.split("\n\n")[0])
    ap.add_argument("command", choices=["check", "write"])
    ap.add_argument("cases", nargs="*", help="case names (<reading>-<algorithm>); default: all")
    ap.add_argument("--force", action="store_true", help="write even where today's code disagrees under the same key")
    args = ap.parse_args(argv)
    try:
        if args.command == "write":
            written = write(args.cases or None, force=args.force)
            print(f"wrote {len(written)} golden logs to {GOLDEN_DIR}")
            return 0
        result = check(args.cases or None)
    except (ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    bad = {n: c for n, c in result.items() if c}
    for n, c in result.items():
        state = "ok" if not c else f"{len(c.mismatches)} mismatches, first: {c.mismatches[0]}"
        print(f"{n:14s} {state} (episodes compared {c.compared} of {c.episodes})")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
