"""The room trainer's fused step against its readable reference, side by side in one process.

    .venv/bin/python bench/room_step.py [--room dynamic-16x16] [--episodes 40] [--repeats 2]

The obstacle study's DQN run of ``--room`` (seed 0, the profile's reading: no target network, so the fused
step applies) trains its first ``--episodes`` episodes with :class:`~hsp_lib.rl.room_training.RoomTrainer`
(no final evaluation), alternately with the fused step as one call of the kernel (``room_step_``), the same step
composed in Python from its torch operations and the kernel's loops (``RoomTrainer._fused_step_torch``, the same
bits), that step with its first layer's RMSprop step taken from a stored gradient (where the room's first layer is sparse, :data:`~hsp_lib.rl.room_first_layer.SPARSE_FIRST_LAYER_ROOMS`:
the step of that layer in one pass, ``sparse_first_rmsprop_``, against the gradient written out first; the same
bits), the one-call step with its first layer as a dense product and with
``reference=True`` (autograd and ``torch.optim.RMSprop``), ``--repeats`` times, on one torch thread. It prints ms per episode and per env step of
each and their ratio per step. The two train the same numbers up to rounding, so their episodes drift apart
after a while: per step is the fair unit.
"""
from __future__ import annotations

import argparse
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
    a = ap.parse_args()
    torch.set_num_threads(1)
    cfg = next(c for name, c in obstacle_study.study_runs(obstacle_study.ObstaclePlan()).items()
               if name.startswith(f"{a.room}/dqn/"))
    sparse_rooms = room_training.SPARSE_FIRST_LAYER_ROOMS
    rows = ("one call", "fused", "fused stored", "fused dense", "reference") if a.room in sparse_rooms \
        else ("one call", "fused", "reference")  # the sparse first layer's rows only where it is taken
    totals = {name: [0.0, 0, 0] for name in rows}
    without = {"fused": ("room_step_",), "fused stored": ("room_step_", "sparse_first_rmsprop_")}
    kernel = rmsprop_kernel.kernel()
    if kernel is None:
        raise SystemExit("bench/room_step.py: the C++ kernel could not be built here (no compiler or ninja, or "
                         "HSP_RMSPROP_KERNEL=0); its rows need it")
    for _ in range(a.repeats):
        for name in totals:
            # "fused dense": the fused step with the first layer as a dense product (this process only)
            room_training.SPARSE_FIRST_LAYER_ROOMS = frozenset() if name == "fused dense" else sparse_rooms
            # "fused": the kernel without its one-call step, so Python composes the step; "fused stored": also without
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
