"""The room trainer's fused step against its readable reference, side by side in one process.

    .venv/bin/python bench/room_step.py [--room dynamic-16x16] [--episodes 40] [--repeats 2] [--eps-start E]

The obstacle study's DQN run of ``--room`` (seed 0, the profile's reading: no target network, so the fused
step applies) trains its first ``--episodes`` episodes with :class:`~hsp_lib.rl.room_training.RoomTrainer`
(no final evaluation), ``--repeats`` times, on one torch thread, alternately with:

- ``one call``: the fused step as one call of the kernel (``room_step_``) and the greedy action as one call
  (``room_act_``);
- ``fused``: the same step composed in Python from its torch operations and the kernel's loops
  (``RoomTrainer._fused_step_torch``, the same bits), the network's forward pass acting;
- where the room's first layer is sparse (:data:`~hsp_lib.rl.room_first_layer.SPARSE_FIRST_LAYER_ROOMS`):
  ``fused stored``, that step with the first layer's gradient written out and then stepped (against its step in
  one pass, ``sparse_first_rmsprop_``; the same bits), and ``fused dense``, the one-call step with its first
  layer as a dense product;
- ``reference``: ``reference=True`` (autograd and ``torch.optim.RMSprop``).

It prints ms per episode and per env step of each and their ratios per step. The steps train the same numbers
up to rounding, so their episodes drift apart after a while: per step is the fair unit. ``--eps-start`` starts
epsilon elsewhere than the config's 1.0 (its floor, 0.001, makes every step act greedily, as late in a run).
"""
from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time

import torch


class _Without:
    """The kernel module without some of its functions (this bench only)."""

    def __init__(self, module, *names: str):
        self._module, self._names = module, names

    def __getattr__(self, attr: str):
        if attr in self._names:
            raise AttributeError(attr)
        return getattr(self._module, attr)


def main() -> None:
    from hsp_lib.rl import obstacle_study, rmsprop_kernel, room_training
    from hsp_lib.rl.room_training import RoomTrainer

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--room", default="dynamic-16x16", choices=obstacle_study.ROOMS)
    ap.add_argument("--episodes", type=int, default=40)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--eps-start", type=float, default=None,
                    help="start epsilon here rather than at the config's 1.0 (e.g. its floor, 0.001: every step then "
                         "acts greedily, as late in a run)")
    a = ap.parse_args()
    torch.set_num_threads(1)
    cfg = next(c for name, c in obstacle_study.study_runs(obstacle_study.ObstaclePlan()).items()
               if name.startswith(f"{a.room}/dqn/"))
    if a.eps_start is not None:
        cfg = dataclasses.replace(cfg, eps_start=a.eps_start)
    sparse_rooms = room_training.SPARSE_FIRST_LAYER_ROOMS
    rows = ("one call", "fused", "fused stored", "fused dense", "reference") if a.room in sparse_rooms \
        else ("one call", "fused", "reference")  # the sparse first layer's rows only where it is taken
    totals = {name: [0.0, 0, 0] for name in rows}
    without = {"fused": ("room_step_", "room_act_"), "fused stored": ("room_step_", "room_act_", "sparse_first_rmsprop_")}
    kernel = rmsprop_kernel.kernel()
    if kernel is None:
        raise SystemExit("bench/room_step.py: the C++ kernel could not be built here (no compiler or ninja, or "
                         "HSP_RMSPROP_KERNEL=0); its rows need it")
    for _ in range(a.repeats):
        for name in totals:
            # "fused dense": the fused step with the first layer as a dense product (this process only)
            room_training.SPARSE_FIRST_LAYER_ROOMS = frozenset() if name == "fused dense" else sparse_rooms
            # "fused": the kernel without its one-call step and acting pass, so Python composes the step and the
            # network's forward pass acts; "fused stored": also without
            # its one-pass first-layer step, so the gradient is stored first
            rmsprop_kernel.kernel = (lambda name=name: _Without(kernel, *without[name])) if name in without \
                else (lambda: kernel)
            with tempfile.TemporaryDirectory(prefix="bench_room_") as tmp:
                tr = RoomTrainer(cfg, tmp, reference=name == "reference")
                t0 = time.perf_counter()
                tr.train(resume=False, stop_after=a.episodes)
                wall = time.perf_counter() - t0
            for i, v in enumerate((wall, tr.env_steps, tr.episode)):
                totals[name][i] += v
    for name, (wall, steps, episodes) in totals.items():
        print(f"{a.room} {name:12s}: {1e3 * wall / episodes:.0f} ms/episode, {1e3 * wall / steps:.2f} ms/step "
              f"({steps} env steps, {episodes} episodes)")
    per = {k: v[0] / v[1] for k, v in totals.items()}
    print(f"reference / one call per env step: {per['reference'] / per['one call']:.2f}x")
    print(f"fused from Python / one call per env step: {per['fused'] / per['one call']:.2f}x")
    if a.room in sparse_rooms:
        print(f"one call with a dense first layer / with the sparse one per env step: "
              f"{per['fused dense'] / per['one call']:.2f}x")
        print(f"fused with the first layer's gradient stored / stepped in one pass per env step: "
              f"{per['fused stored'] / per['fused']:.2f}x")


if __name__ == "__main__":
    main()
