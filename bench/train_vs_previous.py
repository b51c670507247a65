"""The population trainer against the single-run trainer it replaced, side by side in one run.

    .venv/bin/python bench/train_vs_previous.py [--steps 1000] [--repeats 3] [--commit 764a0b7]

The previous trainer (``hsp_lib/training.py`` with autograd and ``torch.optim.RMSprop``) is taken from
git at ``--commit`` into a temporary folder; both train the 16x16 paper network with a target network
every 500 updates, mean loss, epsilon fixed at 1.0, one update per step, one torch thread; rounds are
interleaved so that machine load affects both alike.
"""
import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
import torch  # noqa: E402

torch.set_num_threads(1)
REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "bench"))
import train_throughput as current  # noqa: E402


def _forget_hsp_lib() -> None:
    for k in [k for k in sys.modules if k == "hsp_lib" or k.startswith("hsp_lib.")]:
        del sys.modules[k]


def previous_steps_per_s(old_root: str, steps: int) -> float:
    _forget_hsp_lib()
    sys.path.insert(0, old_root)
    try:
        from hsp_lib.agent import DQNConfig  # type: ignore[import-not-found]
        from hsp_lib.training import Trainer  # type: ignore[import-not-found]

        cfg = DQNConfig(size=16, algorithm="dqn", n_episodes=10 ** 6, eps_decay=1.0, eps_min=1.0, seed=0,
                        target_update=500, loss_reduction="mean")
        tr = Trainer(cfg, tempfile.mkdtemp(prefix="bench_prev_"))
        while tr.env_steps < 200:
            tr.run_episode()
        n0, t0 = tr.env_steps, time.perf_counter()
        while tr.env_steps - n0 < steps:
            tr.run_episode()
        return (tr.env_steps - n0) / (time.perf_counter() - t0)
    finally:
        sys.path.remove(old_root)
        _forget_hsp_lib()


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--commit", default="764a0b7", help="a commit with the single-run trainer (hsp_lib/training.py)")
    a = ap.parse_args()
    old_root = tempfile.mkdtemp(prefix="hsp_prev_")
    archive = subprocess.run(["git", "-C", str(REPO), "archive", a.commit, "hsp_lib"], capture_output=True, check=True).stdout
    subprocess.run(["tar", "x", "-C", old_root], input=archive, check=True)
    prev, one, eight = [], [], []
    for _ in range(a.repeats):
        prev.append(previous_steps_per_s(old_root, a.steps))
        one.append(current.kit_agent_steps_per_s(a.steps, 1))
        eight.append(current.kit_agent_steps_per_s(a.steps // 2, 8))
    p, o, e = max(prev), max(one), max(eight)
    print(f"{a.steps} env steps with one update each, 16x16, best of {a.repeats} interleaved rounds")
    print(f"previous single-run trainer ({a.commit}): {p:6.1f} steps/s        runs {[round(v, 1) for v in prev]}")
    print(f"population trainer, N=1             : {o:6.1f} steps/s        runs {[round(v, 1) for v in one]}   {o / p:.2f}x")
    print(f"population trainer, N=8             : {e:6.1f} agent-steps/s  runs {[round(v, 1) for v in eight]}   {e / p:.2f}x")


if __name__ == "__main__":
    main()
