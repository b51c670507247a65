"""The fused update and the acting pass as one C++ call each, against the same ops called one by one from Python.

    .venv/bin/python bench/one_call.py [--episodes 150] [--repeats 2]

The paper profile's 16x16 runs (DQN and HSP-DQN under the profile's reading, seed 0) are trained by
``Trainer.train`` from scratch for ``--episodes`` episodes, with ``Trainer.one_call`` off (the fused step op by
op from Python: ``PopulationNet.forward``, ``.backward``, ``.rmsprop``) and on (``PopulationNet.dqn_step`` and
``.q_values``: the same ATen calls and C++ loops in one call from Python), alternating ``--repeats`` times in
this one process on one torch thread, so that machine load hits both alike. Each row: ms per env step; each
run's log (less its wall-clock column) and final weights are hashed, and the bench fails unless the two ways
give the same bits. The last lines: op by op over one call per step, from the sums over the repeats (the only
kind of number this 2-core machine gives reliably).
"""
from __future__ import annotations

import argparse
import hashlib
import sys
import tempfile
import time
from pathlib import Path

import torch


def run(algorithm: str, episodes: int, one_call: bool) -> tuple[float, int, str]:
    """One fresh run: (wall s, env steps, hash of its log less wall_s and of its final weights)."""
    from hsp_lib.rl.study import PROFILE_READING, make_config
    from hsp_lib.rl.training import Trainer

    with tempfile.TemporaryDirectory(prefix="bench_one_call_") as tmp:
        tr = Trainer(make_config(PROFILE_READING, 16, algorithm, 0, episodes), tmp)
        tr.one_call = one_call
        t0 = time.perf_counter()
        tr.train(resume=False, progress=False)
        wall = time.perf_counter() - t0
        log = "\n".join(line.rsplit(",", 1)[0] for line in (Path(tmp) / "log.csv").read_text().splitlines())
        net = tr.net
        digest = hashlib.sha256(log.encode())
        for t in net.A + net.W + net.b + net.vA + net.vW + net.vb:
            digest.update(t.numpy().tobytes())
        return wall, tr.members[0].env_steps, digest.hexdigest()[:16]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=150)
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    from hsp_lib.rl import rmsprop_kernel

    if rmsprop_kernel.kernel() is None:
        print("the C++ loops could not be built here (no C++ compiler or ninja): nothing to compare")
        return 1
    sums: dict[tuple[str, bool], list[float]] = {}
    digests: dict[str, set[str]] = {}
    for rep in range(args.repeats):
        for algorithm in ("dqn", "hsp-dqn"):
            for one_call in (False, True):
                wall, steps, digest = run(algorithm, args.episodes, one_call)
                acc = sums.setdefault((algorithm, one_call), [0.0, 0])
                acc[0] += wall
                acc[1] += steps
                digests.setdefault(algorithm, set()).add(digest)
                print(f"{algorithm:8s} {'one call' if one_call else 'op by op':8s} repeat {rep}: "
                      f"{wall / steps * 1e3:6.3f} ms/step over {steps} steps, bits {digest}", flush=True)
    for algorithm in ("dqn", "hsp-dqn"):
        off, on = sums[(algorithm, False)], sums[(algorithm, True)]
        ms_off, ms_on = off[0] / off[1] * 1e3, on[0] / on[1] * 1e3
        same = len(digests[algorithm]) == 1
        print(f"{algorithm}: op by op {ms_off:.3f} ms/step, one call {ms_on:.3f} ms/step: {ms_off / ms_on:.2f}x; "
              f"same bits: {'yes' if same else 'NO'}")
    return 0 if all(len(d) == 1 for d in digests.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
