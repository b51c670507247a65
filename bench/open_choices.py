"""How the paper's open training choices change learning speed: greedy success after N episodes.

    .venv/bin/python bench/open_choices.py [--size 8] [--episodes 500] [--seed 0]

Trains plain DQN with each combination of ``loss_reduction`` (sum / mean) and ``target_update``
(0 = none / 500) for the same episodes and seed, then evaluates the greedy policy from every start
state. Prints one line per variant. These are the numbers notebook 02 quotes for its choice of the
paper profile (8x8, 500 episodes, seed 0). About 2 minutes per variant on one core.
"""
import argparse
import tempfile
import time

from hsp_lib.rl import evaluation as ev
from hsp_lib.rl.agent import DQNConfig
from hsp_lib.rl.training import Trainer

VARIANTS = [
    ("sum, no target network", dict(loss_reduction="sum", target_update=0)),
    ("sum, target every 500", dict(loss_reduction="sum", target_update=500)),
    ("mean, no target network", dict(loss_reduction="mean", target_update=0)),
    ("mean, target every 500", dict(loss_reduction="mean", target_update=500)),
]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", type=int, default=8)
    ap.add_argument("--episodes", type=int, default=500)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    print(f"plain DQN, {a.size}x{a.size}, {a.episodes} episodes, seed {a.seed}; greedy success from every start state")
    for name, kw in VARIANTS:
        cfg = DQNConfig(size=a.size, algorithm="dqn", n_episodes=a.episodes, seed=a.seed, checkpoint_every=a.episodes, **kw)
        t0 = time.perf_counter()
        tr = Trainer(cfg, tempfile.mkdtemp(prefix="open_choices_"))
        tr.train(progress=False, resume=False)
        df = ev.evaluate(tr.net, a.size)
        print(f"{name:26s} greedy success {100 * df.success.mean():6.2f}%   env steps {tr.env_steps:7d}   "
              f"{time.perf_counter() - t0:6.1f} s")


if __name__ == "__main__":
    main()
