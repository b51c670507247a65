"""The sparse first layer's RMSprop step in one pass against its gradient stored first, side by side.

    .venv/bin/python bench/first_layer_step.py [--steps 100] [--repeats 6]

Dynamic-16x16's first layer (588 inputs, 512 units) with a minibatch of 64 observations of nine balls each:
``sparse_first_rmsprop_`` (the gradient row by row, each row stepped at once) against ``sparse_first_grad_``
then ``rmsprop_all_`` (the gradient written out, then stepped), alternately ``--repeats`` times of ``--steps``
steps each, in this one process on one torch thread. It checks that the two give the same weights and
squares, and prints ms per step of each and their ratio.
"""
from __future__ import annotations

import argparse
import time

import torch


def main() -> None:
    from hsp_lib.rl import rmsprop_kernel
    from hsp_lib.rl.popnet import rmsprop_dense_
    from hsp_lib.rl.room_first_layer import base_observation

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=6)
    a = ap.parse_args()
    torch.set_num_threads(1)
    torch.set_flush_denormal(True)
    k = rmsprop_kernel.kernel()
    if k is None:
        raise SystemExit("first_layer_step: the C++ kernel could not be built here")
    base = base_observation("dynamic-16x16")
    d, h = base.numel(), 512
    gen = torch.Generator().manual_seed(0)
    x = base.repeat(64, 1)
    cells = torch.randint(0, d // 3, (64, 9), generator=gen)
    x.scatter_(1, cells * 3, 6.0).scatter_(1, cells * 3 + 1, 2.0)
    g = torch.randn(64, h, generator=gen) * 1e-3
    w0, v0 = torch.randn(d, h, generator=gen) * 0.05, torch.rand(d, h, generator=gen) * 1e-6
    state = {"one pass": (w0.clone(), v0.clone()), "stored": (w0.clone(), v0.clone())}

    def one_pass() -> None:
        w, v = state["one pass"]
        k.sparse_first_rmsprop_(w, v, base, g.sum(0), g, x, 1e-4, 0.9, 1e-7)

    def stored() -> None:
        w, v = state["stored"]
        rmsprop_dense_([w], [v], [k.sparse_first_grad_(base, g.sum(0), g, x)], 1e-4, 0.9, 1e-7, k)

    ways = {"one pass": one_pass, "stored": stored}
    total = dict.fromkeys(ways, 0.0)
    for rep in range(a.repeats):
        for name in (list(ways) if rep % 2 else list(ways)[::-1]):
            t = time.perf_counter()
            for _ in range(a.steps):
                ways[name]()
            total[name] += time.perf_counter() - t
    same = all(torch.equal(p, q) for p, q in zip(state["one pass"], state["stored"]))
    n = a.steps * a.repeats
    for name, s in total.items():
        print(f"{name:9s}: {1e3 * s / n:.3f} ms per step")
    print(f"stored / one pass: {total['stored'] / total['one pass']:.2f}x; the same weights and squares: {same}")


if __name__ == "__main__":
    main()
