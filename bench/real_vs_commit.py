"""Real training of this checkout against another commit's, side by side in one process: CPU ms per env step.

    .venv/bin/python bench/real_vs_commit.py [--commit main] [--episodes 200] [--block 100]

The paper profile's 16x16 runs (DQN and HSP-DQN under the profile's reading, seed 0) train their first
``--episodes`` episodes twice in this process: with this checkout's ``hsp_lib`` and with ``--commit``'s
(taken from git into a temporary folder and imported as the package ``hsp_prev``). The two trainers step in
alternating blocks of ``--block`` ticks of the training loop (episodes, log rows, checkpoints and all, as
``Trainer.train`` runs them, on one torch thread with denormals flushed), each block timed by this
process's CPU time, so that the load of a shared machine falls on both alike. It prints CPU ms per env
step of each and their ratio, and whether the two trained the same log and weights bit for bit.
"""
import argparse
import csv
import importlib
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def load_previous(commit: str, root: str):
    """``--commit``'s ``hsp_lib`` as the package ``hsp_prev`` (its imports within the package are relative)."""
    archive = subprocess.run(["git", "-C", str(REPO), "archive", commit, "hsp_lib"], capture_output=True,
                             check=True).stdout
    subprocess.run(["tar", "x", "-C", root], input=archive, check=True)
    os.rename(os.path.join(root, "hsp_lib"), os.path.join(root, "hsp_prev"))
    sys.path.insert(0, root)
    return importlib.import_module("hsp_prev")


class Run:
    """One trainer of one code, stepped tick by tick as ``PopulationTrainer.train`` steps it."""

    def __init__(self, pkg: str, algorithm: str, episodes: int, out: str):
        study = importlib.import_module(f"{pkg}.rl.study")
        training = importlib.import_module(f"{pkg}.rl.training")
        self.out = out
        self.tr = training.Trainer(study.make_config(study.PROFILE_READING, 16, algorithm, 0, episodes), out)
        mb = self.tr.members[0]
        with open(os.path.join(out, "log.csv"), "w", newline="") as fh:
            csv.DictWriter(fh, training.LOG_FIELDS).writeheader()
        mb.last = episodes
        mb.log_fh = open(os.path.join(out, "log.csv"), "a", newline="")
        mb.log = csv.DictWriter(mb.log_fh, training.LOG_FIELDS)
        self.cpu, self.t0, self.flush_s = 0.0, time.perf_counter(), training.LOG_FLUSH_S
        self.flushed = time.perf_counter()

    def done(self) -> bool:
        mb = self.tr.members[0]
        return mb.episode >= mb.last

    def block(self, ticks: int) -> None:
        c0 = time.process_time()
        for _ in range(ticks):
            active = [m for m, mb in enumerate(self.tr.members) if mb.episode < mb.last]
            if not active:
                break
            self.tr.tick(active, self.t0)
            if time.perf_counter() - self.flushed > self.flush_s:
                self.flushed = time.perf_counter()
                self.tr.members[0].log_fh.flush()
        self.cpu += time.process_time() - c0

    def result(self) -> tuple[list[dict], dict]:
        self.tr.members[0].log_fh.close()
        with open(os.path.join(self.out, "log.csv")) as fh:
            rows = [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(fh)]
        return rows, self.tr.net.member_state(0)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--commit", default="main", help="the code to compare with (any git revision)")
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--block", type=int, default=100, help="ticks per timed block")
    ap.add_argument("--algorithms", default="dqn,hsp-dqn")
    a = ap.parse_args()
    import torch

    from hsp_lib.kit.machine import torch_settings

    with tempfile.TemporaryDirectory(prefix="hsp_prev_") as root, torch_settings(threads=1, flush_denormal=True):
        load_previous(a.commit, root)
        print(f"paper profile 16x16, seed 0, first {a.episodes} episodes; old = {a.commit}, new = this checkout; "
              f"blocks of {a.block} ticks interleaved; CPU ms per env step")
        for algo in a.algorithms.split(","):
            old = Run("hsp_prev", algo, a.episodes, tempfile.mkdtemp(dir=root))
            new = Run("hsp_lib", algo, a.episodes, tempfile.mkdtemp(dir=root))
            turn = 0
            while not (old.done() and new.done()):
                for run in ((old, new) if turn % 2 == 0 else (new, old)):
                    run.block(a.block)
                turn += 1
            (log_o, w_o), (log_n, w_n) = old.result(), new.result()
            same = log_o == log_n and all(torch.equal(w_o[k], w_n[k]) for k in w_o)
            steps_o, steps_n = old.tr.members[0].env_steps, new.tr.members[0].env_steps
            o, n = 1000 * old.cpu / steps_o, 1000 * new.cpu / steps_n
            print(f"{algo:7s}: {steps_n} env steps; old {o:.3f} ms/step, new {n:.3f} ms/step CPU, old/new {o / n:.2f}x; "
                  f"same log and weights bit for bit: {'yes' if same else 'NO'}", flush=True)


if __name__ == "__main__":
    main()
