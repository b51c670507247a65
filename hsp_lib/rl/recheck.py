"""A skeptical reader's check: retrain committed runs and say how each compares with what was committed.

    python -m hsp_lib.rl.recheck results/study/runs/8x8/g/8x8/dqn/seed3          # runs you pick
    python -m hsp_lib.rl.recheck --random 2 --root results/study/runs --size 8    # or k at random

Each run is retrained from its ``config.json`` into a temporary folder with today's code, computing
with the arithmetic the run records (:func:`~hsp_lib.rl.rundir.arithmetic_of`; today's where it names
one the trainer no longer has, or ``mixed`` for a run resumed under another). Then:

- **bits**: whether the retrained log (every column but wall time) and Q-values equal the committed ones,
  and whether that was to be expected (:func:`~hsp_lib.rl.rundir.same_bits_expected`): the committed
  run's recorded machine (CPU, ISA, numeric packages) is this machine's and its arithmetic the one
  retrained with (``same CPU``), the machine is another (``other CPU``), the machine is this one but
  the arithmetic could not be repeated (``other arithmetic``), or no machine was recorded (``unknown``;
  runs finished before machines were recorded).
- **distribution**: the retrained run's greedy success from every start, placed among the committed
  per-seed values of its cell (the other seeds of the same folder's parent): its quantile, and whether
  it lies within the cell's range. Across CPUs this is what reproduces, never one seed's number.

A run whose bits differ where the same bits were expected is a defect, and the exit status says so (1).
"""
from __future__ import annotations

import argparse
import gzip
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..kit.machine import machine_record
from . import evaluation as ev
from .rundir import (
    ARITHMETICS,
    BIT_KEYS,
    TRAINING_ARITHMETIC,
    arithmetic_of,
    is_finished,
    read_config,
    read_summary,
    same_bits_expected,
)
from .training import Trainer, read_qvalues


@dataclass
class Recheck:
    run: str
    same_bits: bool
    expected: str  # "same CPU", "other CPU", "other arithmetic" or "unknown"
    success_pct: float
    committed_pct: float
    cell_n: int
    cell_quantile: float
    in_cell_range: bool

    @property
    def defect(self) -> bool:
        return self.expected == "same CPU" and not self.same_bits

    def line(self) -> str:
        bits = "same bits" if self.same_bits else "bits differ"
        return (f"{self.run}: {bits} (machine: {self.expected}); greedy success retrained {self.success_pct:.1f}% "
                f"vs committed {self.committed_pct:.1f}%; among the cell's {self.cell_n} committed seeds at quantile "
                f"{self.cell_quantile:.2f}, {'inside' if self.in_cell_range else 'OUTSIDE'} their range"
                + ("  <- DEFECT: same machine, different bits" if self.defect else ""))


def _log_rows(path: Path) -> list[str]:
    """The log's lines without the wall-time column (the only column that may differ between two runs)."""
    with gzip.open(path, "rt") if path.suffix == ".gz" else open(path) as fh:
        lines = fh.read().splitlines()
    head = lines[0].split(",")
    keep = [i for i, c in enumerate(head) if c != "wall_s"]
    return [",".join(p for i, p in enumerate(line.split(",")) if i in keep) for line in lines]


def _greedy_pct(q: np.ndarray, size: int, max_steps: int) -> float:
    return 100 * float(ev.evaluate_table(q.argmax(1), size, max_steps).success.mean())


def retrain_arithmetic(summary: dict) -> str:
    """The arithmetic a run is retrained with: the one it records, if the trainer still has it."""
    recorded = arithmetic_of(summary)
    return recorded if recorded in ARITHMETICS else TRAINING_ARITHMETIC


def _expected(summary: dict) -> str:
    then = summary.get("machine")
    if not isinstance(then, dict):
        return "unknown"
    now = machine_record()
    if not all(then.get(k) == now.get(k) for k in BIT_KEYS):
        return "other CPU"
    return "same CPU" if same_bits_expected(summary, now, retrain_arithmetic(summary)) else "other arithmetic"


def recheck(run_dir: str | Path) -> Recheck:
    """Retrain one committed run and compare it (see the module docstring)."""
    run_dir = Path(run_dir)
    cfg = read_config(run_dir)
    if not is_finished(run_dir, cfg):
        raise ValueError(f"{run_dir}: not a finished run (nothing committed to compare with)")
    committed_q = read_qvalues(run_dir / "qvalues.csv.gz", cfg.size)
    summary = read_summary(run_dir)
    with tempfile.TemporaryDirectory(prefix="hsp-recheck-") as tmp:
        Trainer(cfg, tmp, arithmetic=retrain_arithmetic(summary)).train(resume=False, progress=False)
        q = read_qvalues(Path(tmp) / "qvalues.csv.gz", cfg.size)
        same = _log_rows(Path(tmp) / "log.csv") == _log_rows(run_dir / "log.csv.gz") and np.array_equal(q, committed_q)
    cell = []
    for sibling in sorted(run_dir.parent.glob("seed*")):
        if (sibling / "qvalues.csv.gz").exists() and (sibling / "summary.json").exists():
            cell.append(_greedy_pct(read_qvalues(sibling / "qvalues.csv.gz", cfg.size), cfg.size, cfg.max_steps))
    pct = _greedy_pct(q, cfg.size, cfg.max_steps)
    values = np.asarray(cell, float)
    quantile = float(((values < pct).sum() + 0.5 * (values == pct).sum()) / len(values))
    return Recheck(str(run_dir), same, _expected(summary), pct,
                   _greedy_pct(committed_q, cfg.size, cfg.max_steps), len(values), quantile,
                   bool(values.min() <= pct <= values.max()))


def pick(root: str | Path, k: int, seed: int = 0, size: int | None = None) -> list[Path]:
    """``k`` finished runs under ``root`` at random (seeded), optionally of one grid size."""
    dirs = sorted(p.parent for p in Path(root).glob("**/seed*/summary.json")
                  if (p.parent / "qvalues.csv.gz").exists() and (size is None or f"/{size}x{size}/" in f"/{p.parent}/"))
    if len(dirs) < k:
        raise ValueError(f"{root}: {len(dirs)} finished runs{f' of size {size}' if size else ''}, fewer than {k}")
    rng = np.random.default_rng(seed)
    return [dirs[i] for i in sorted(rng.choice(len(dirs), size=k, replace=False))]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m hsp_lib.rl.recheck", description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="*", help="run folders to retrain")
    ap.add_argument("--random", type=int, default=0, metavar="K", help="retrain K runs picked at random under --root")
    ap.add_argument("--root", default="results/study/runs", help="where --random picks (default: %(default)s)")
    ap.add_argument("--size", type=int, default=None, help="--random picks runs of this grid size only")
    ap.add_argument("--seed", type=int, default=0, help="seed of the random pick (default: %(default)s)")
    args = ap.parse_args(argv)
    try:
        dirs = [Path(r) for r in args.runs] + (pick(args.root, args.random, args.seed, args.size) if args.random else [])
        if not dirs:
            ap.error("name run folders or --random K")
        results = []
        for d in dirs:
            r = recheck(d)
            print(r.line(), flush=True)
            results.append(r)
    except (ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    inside = sum(r.in_cell_range for r in results)
    print(f"{len(results)} runs: {sum(r.same_bits for r in results)} with the same bits, {inside} inside their cell's "
          f"committed range, {sum(r.defect for r in results)} defects")
    return 1 if any(r.defect for r in results) else 0


if __name__ == "__main__":
    sys.exit(main())
