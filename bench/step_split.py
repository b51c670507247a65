"""Where a real training step's time goes: the gradient update against everything else, DQN beside HSP-DQN.

    .venv/bin/python bench/step_split.py [--episodes-dqn 120] [--episodes-hsp 600] [--repeats 2] [--matmuls]

The paper profile's 16x16 runs (the profile's reading, seed 0) are trained by ``Trainer.train`` from scratch,
alternating DQN and HSP-DQN ``--repeats`` times in this one process (one torch thread), so machine load hits
both alike. The default budgets give both about the same number of env steps (HSP-DQN's first episodes start
next to the goal and are short). Each row: ms per env step in all, ms per update (``Trainer.update``, timed
around each call) and the rest per env step (acting, the env, replay, logs, checkpoints). The last lines are
HSP-DQN over DQN per step and per update, from the sums over the repeats: two numbers measured side by side,
the only kind this 2-core machine gives reliably. ``--matmuls`` also times ``torch.bmm`` and ``torch.baddbmm``
(wrapped in this process only), the dense layers' products, and prints their share of a step.
"""
from __future__ import annotations

import argparse
import tempfile
import time

import torch

MATMUL = [0.0]
"""Seconds spent in ``torch.bmm`` and ``torch.baddbmm`` (the dense layers' products) since the last reset."""


def _timed_matmuls() -> None:
    """Wrap ``torch.bmm`` and ``torch.baddbmm`` (this bench process only) to add their time to :data:`MATMUL`."""
    for name in ("bmm", "baddbmm"):
        f = getattr(torch, name)

        def timed(*args, _f=f, **kwargs):
            t = time.perf_counter()
            out = _f(*args, **kwargs)
            MATMUL[0] += time.perf_counter() - t
            return out

        setattr(torch, name, timed)


def split(algorithm: str, episodes: int) -> tuple[float, float, int, int, float]:
    """One fresh run: (wall s, s inside updates, env steps, updates, s inside the dense layers' products)."""
    from hsp_lib.rl.study import PROFILE_READING, make_config
    from hsp_lib.rl.training import Trainer

    with tempfile.TemporaryDirectory(prefix="bench_split_") as tmp:
        tr = Trainer(make_config(PROFILE_READING, 16, algorithm, 0, episodes), tmp)
        inside = [0.0, 0]
        update = tr.update
        MATMUL[0] = 0.0

        def timed(*args, **kwargs):
            t = time.perf_counter()
            out = update(*args, **kwargs)
            inside[0] += time.perf_counter() - t
            inside[1] += 1
            return out

        tr.update = timed  # type: ignore[method-assign]
        t0 = time.perf_counter()
        summary = tr.train(resume=False, progress=False)
        return time.perf_counter() - t0, inside[0], int(summary["env_steps"]), int(inside[1]), MATMUL[0]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes-dqn", type=int, default=120)
    ap.add_argument("--episodes-hsp", type=int, default=600)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--matmuls", action="store_true",
                    help="also time torch.bmm/baddbmm (the dense layers' products; acting's included) inside the runs")
    a = ap.parse_args()
    torch.set_num_threads(1)
    if a.matmuls:
        _timed_matmuls()
    totals = {"dqn": [0.0, 0.0, 0, 0, 0.0], "hsp-dqn": [0.0, 0.0, 0, 0, 0.0]}
    for r in range(a.repeats):
        for algo, eps in (("dqn", a.episodes_dqn), ("hsp-dqn", a.episodes_hsp)):
            wall, upd, steps, n, mm = split(algo, eps)
            for i, v in enumerate((wall, upd, steps, n, mm)):
                totals[algo][i] += v
            print(f"repeat {r}: {algo:7s} {eps:4d} episodes, {steps} env steps: {1e3 * wall / steps:.2f} ms/step in all, "
                  f"update {1e3 * upd / n:.2f} ms x {n}, rest {1e3 * (wall - upd) / steps:.2f} ms/step"
                  + (f"; dense products {1e3 * mm / steps:.2f} ms/step" if a.matmuls else ""))
    per = {k: (1e3 * v[0] / v[2], 1e3 * v[1] / v[3], 1e3 * (v[0] - v[1]) / v[2]) for k, v in totals.items()}
    print(f"HSP-DQN / DQN: per env step {per['hsp-dqn'][0] / per['dqn'][0]:.2f}x, per update "
          f"{per['hsp-dqn'][1] / per['dqn'][1]:.2f}x, rest per step {per['hsp-dqn'][2] / per['dqn'][2]:.2f}x")
    print(f"update share of a step: DQN {100 * totals['dqn'][1] / totals['dqn'][0]:.0f}%, "
          f"HSP-DQN {100 * totals['hsp-dqn'][1] / totals['hsp-dqn'][0]:.0f}%")
    if a.matmuls:
        print(f"dense products' share of a step (torch.bmm and baddbmm, acting's included): DQN "
              f"{100 * totals['dqn'][4] / totals['dqn'][0]:.0f}%, HSP-DQN {100 * totals['hsp-dqn'][4] / totals['hsp-dqn'][0]:.0f}%")


if __name__ == "__main__":
    main()
