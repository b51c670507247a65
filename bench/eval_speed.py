"""Roll out one fixed policy from every start state on the numpy twin and on the minigrid env.

    python bench/eval_speed.py [--size 16] [--repeats 3]

The policy is a fixed linear map of the observation (deterministic, so both back ends must give
identical episodes; the script checks that before printing times). Prints the best-of-N wall time of
each back end and their ratio, measured side by side in this one run.
"""
import argparse
import os
import time

# Single-threaded BLAS: on a 2-core machine a threaded matmul that waits for a busy core costs more than it saves.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from hsp_lib.rl import gridworld as gw
from hsp_lib.rl.fastgrid import rollout


def make_policy(size, seed=0):
    w = np.random.default_rng(seed).normal(size=(gw.obs_size(size), 3))

    def policy(obs):
        return np.argmax(np.atleast_2d(obs).astype(np.float64) @ w, axis=1)

    return policy


def minigrid_rollout(size, starts, policy):
    env = gw.HSPEmptyEnv(size=size)
    steps, success = np.zeros(len(starts), int), np.zeros(len(starts), bool)
    for i, s in enumerate(starts):
        obs, _ = env.reset(options={"start_state": s})
        while True:
            obs, r, term, trunc, _ = env.step(int(policy(obs)[0]))
            if term or trunc:
                steps[i], success[i] = env.step_count, term
                break
    return {"steps": steps, "success": success}


def best_of(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", type=int, default=16, choices=gw.SIZES)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    starts = gw.start_states(a.size)
    policy = make_policy(a.size)
    t_twin, twin = best_of(lambda: rollout(a.size, starts, policy), a.repeats)
    t_mg, mg = best_of(lambda: minigrid_rollout(a.size, starts, policy), a.repeats)
    assert (twin["steps"] == mg["steps"]).all() and (twin["success"] == mg["success"]).all(), "back ends disagree"
    print(f"{len(starts)} start states, {a.size}x{a.size}, fixed linear policy, {int(twin['steps'].sum())} env steps, "
          f"{int(twin['success'].sum())} successes (identical on both back ends)")
    print(f"numpy twin  : {t_twin * 1e3:9.1f} ms")
    print(f"minigrid env: {t_mg * 1e3:9.1f} ms")
    print(f"ratio minigrid / twin: {t_mg / t_twin:.1f}x")


if __name__ == "__main__":
    main()
