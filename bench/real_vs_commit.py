"""Real training of this checkout against another commit's, side by side in one process: CPU ms per env step.

    .venv/bin/python bench/real_vs_commit.py [--commit main] [--episodes 200] [--block 100]

The paper profile's 16x16 runs (DQN and HSP-DQN under the profile's reading, seed 0) train their first
``--episodes`` episodes twice in this process: with this checkout's ``hsp_lib`` and with ``--commit``'s
(taken from git into a temporary folder and imported as the package ``hsp_prev``). Each trains with its own
``Trainer.train`` (episodes, log rows, checkpoints and all) in a thread of its own; the two take turns every
``--block`` ticks of the training loop (one runs while the other waits), so that the load of a shared
machine falls on both alike, and each thread's CPU time is what it costs. It prints CPU ms per env
step of each and their ratio, and whether the two trained the same log and weights bit for bit.
"""
import argparse
import csv
import importlib
import os
import subprocess
import sys
import tempfile
import threading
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


def train_side_by_side(trainers: list, block: int) -> list[float]:
    """Each trainer's ``train()`` in a thread of its own, the two taking turns every ``block`` ticks (one runs
    while the other waits); each thread's CPU seconds in its ``train()``."""
    turn = threading.Condition()
    state = {"turn": 0, "done": [False] * len(trainers)}
    cpu = [0.0] * len(trainers)

    def hand_over(i: int) -> None:
        with turn:
            other = 1 - i
            if not state["done"][other]:
                state["turn"] = other
                turn.notify_all()
                turn.wait_for(lambda: state["turn"] == i)

    def wrap(i: int, tr) -> None:
        tick, count = tr.tick, [0]

        def timed_tick(active, t0):
            tick(active, t0)
            count[0] += 1
            if count[0] % block == 0:
                hand_over(i)

        tr.tick = timed_tick

    def work(i: int, tr) -> None:
        with turn:
            turn.wait_for(lambda: state["turn"] == i)
        c0 = time.thread_time()
        tr.train(resume=False, progress=False)
        cpu[i] = time.thread_time() - c0
        with turn:
            state["done"][i] = True
            state["turn"] = 1 - i
            turn.notify_all()

    threads = []
    for i, tr in enumerate(trainers):
        wrap(i, tr)
        threads.append(threading.Thread(target=work, args=(i, tr)))
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return cpu


def trained(out: str) -> tuple[list[dict], dict]:
    """A finished run's log (without the wall-time column) and final weights."""
    import torch

    with open(os.path.join(out, "log.csv")) as fh:
        rows = [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(fh)]
    return rows, torch.load(os.path.join(out, "model.pt"))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--commit", default="main", help="the code to compare with (any git revision)")
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--block", type=int, default=100, help="ticks per turn")
    ap.add_argument("--algorithms", default="dqn,hsp-dqn")
    a = ap.parse_args()
    import torch

    torch.set_num_threads(1)  # what each train() sets and restores: no other value while the other one runs
    with tempfile.TemporaryDirectory(prefix="hsp_prev_") as root:
        load_previous(a.commit, root)
        print(f"paper profile 16x16, seed 0, first {a.episodes} episodes; old = {a.commit}, new = this checkout; "
              f"turns of {a.block} ticks; CPU ms per env step")
        for r, algo in enumerate(a.algorithms.split(",")):
            pkgs = ("hsp_prev", "hsp_lib") if r % 2 == 0 else ("hsp_lib", "hsp_prev")
            outs, trainers = [], []
            for pkg in pkgs:
                study = importlib.import_module(f"{pkg}.rl.study")
                training = importlib.import_module(f"{pkg}.rl.training")
                outs.append(tempfile.mkdtemp(dir=root))
                cfg = study.make_config(study.PROFILE_READING, 16, algo, 0, a.episodes)
                trainers.append(training.Trainer(cfg, outs[-1]))
            cpu = dict(zip(pkgs, train_side_by_side(trainers, a.block)))
            steps = dict(zip(pkgs, (tr.env_steps for tr in trainers)))
            (log_a, w_a), (log_b, w_b) = (trained(o) for o in outs)
            same = log_a == log_b and all(torch.equal(w_a[k], w_b[k]) for k in w_a)
            o, n = (1000 * cpu[p] / steps[p] for p in ("hsp_prev", "hsp_lib"))
            print(f"{algo:7s}: {steps['hsp_lib']} env steps; old {o:.3f} ms/step, new {n:.3f} ms/step CPU, "
                  f"old/new {o / n:.2f}x; same log and weights bit for bit: {'yes' if same else 'NO'}", flush=True)

if __name__ == "__main__":
    main()
