"""The obstacle rooms' first layer computed from what an observation changes in the empty room.

A room's observation is the empty room (every cell empty, the goal in its corner) with a few cells changed: the
agent, the balls of a dynamic room, the walls of a crossing layout. With ``base`` that empty room's observation
and ``d = x - base`` (zero in all but a few entries), the first layer of the dense network is

    W1 @ x + b1 = (W1 @ base + b1) + sum over j with d_j != 0 of W1[:, j] * d_j
    dL/dW1 = sum_m outer(g_m, x_m) = outer(sum_m g_m, base) + sum_m sum over j with d_mj != 0 of outer(g_m, e_j) d_mj

The same numbers as the dense products up to rounding, at a few columns of ``W1`` per sample instead of all of
them (dynamic-16x16: 18 of 588). :func:`first_layer` and :func:`first_layer_grad_t` compute them in one pass
each (:mod:`~hsp_lib.rl.rmsprop_kernel`'s ``sparse_first_`` and ``sparse_first_grad_``) where that kernel is
built, else in torch operations with the same float32 products and sums in the same order (the same bits,
slower; ``tests/test_obstacles.py`` checks the two agree). :func:`first_layer_step_` takes RMSprop's step of the
layer with that gradient in the same pass, without storing it (``sparse_first_rmsprop_``), or else computes the
gradient with :func:`first_layer_grad_t` and steps it with :func:`~hsp_lib.rl.popnet.rmsprop_dense_`: the same bits.
"""
from __future__ import annotations

from typing import Any

import numpy as np
import torch

from . import rooms
from .popnet import rmsprop_dense_

SPARSE_FIRST_LAYER_ROOMS = frozenset({"dynamic-16x16"})
"""The rooms whose fused step computes the first layer this way: dynamic-16x16, where an observation changes
18 of its 588 entries (8 balls and the agent) and the step ran 1.08-1.38x faster per env step than with the
dense product, side by side on a quiet core (``bench/room_step.py``; this machine's speed drifts). Not the smaller rooms: dynamic-8x8 (10 of 108 entries) gained
nothing, and crossing-s11n5 (70 of 243: its crossing walls) ran 1.15-1.27x slower than the dense product.
Fixed per room, so a run's arithmetic does not depend on its data."""


def base_observation(room: str | rooms.RoomSpec) -> torch.Tensor:
    """The flat float32 observation of ``room``'s empty layout (no agent, no balls, no inner walls)."""
    return torch.from_numpy(rooms.base_obs(rooms.empty_layout(room)).astype(np.float32))


def first_layer(zb: torch.Tensor, w1t: torch.Tensor, x: torch.Tensor, base: torch.Tensor,
                kernel: Any | None) -> torch.Tensor:
    """The pre-activation (M, H) of observations ``x`` (M, D): ``zb`` (H, the layer at ``base``) plus, for each
    sample and each entry ``j`` where it differs from ``base`` in increasing order, ``w1t[j] * (x[m, j] - base[j])``
    (``w1t``: the layer's weights transposed, (D, H))."""
    if kernel is not None:
        z = kernel.sparse_first_(zb, w1t, x, base)
        if z is not None:
            return z
    d = x - base
    z = zb.expand(x.shape[0], -1).clone()
    nz = d != 0
    for j in torch.nonzero(nz.any(0)).flatten().tolist():  # column by column: each sample's sum in increasing j
        rows = torch.nonzero(nz[:, j]).flatten()
        z[rows] = z[rows] + w1t[j] * d[rows, j].unsqueeze(1)
    return z


def first_layer_grad_t(base: torch.Tensor, gsum: torch.Tensor, g: torch.Tensor, x: torch.Tensor,
                       kernel: Any | None) -> torch.Tensor:
    """The first layer's weight gradient, transposed (D, H): ``base[j] * gsum`` for every ``j``, then for each
    sample in order and each entry ``j`` where ``x[m]`` differs from ``base``, plus ``g[m] * (x[m, j] - base[j])``.
    ``g`` (M, H): dL/dz of the samples ``x`` (M, D); ``gsum``: ``g.sum(0)``."""
    if kernel is not None:
        gt = kernel.sparse_first_grad_(base, gsum, g, x)
        if gt is not None:
            return gt
    d = x - base
    gt = base.unsqueeze(1) * gsum.unsqueeze(0)
    for m in range(x.shape[0]):  # sample by sample: each entry's sum in increasing m
        js = torch.nonzero(d[m]).flatten()
        gt[js] = gt[js] + g[m] * d[m, js].unsqueeze(1)
    return gt


def first_layer_step_(w1t: torch.Tensor, v1t: torch.Tensor, base: torch.Tensor, gsum: torch.Tensor, g: torch.Tensor,
                      x: torch.Tensor, lr: float, rho: float, eps: float, kernel: Any | None) -> None:
    """RMSprop's step (:func:`~hsp_lib.rl.popnet.rmsprop_dense_`, ``eps`` outside the root) of the first layer's
    weights ``w1t`` and square averages ``v1t`` (both transposed, (D, H), in place) with the gradient of
    :func:`first_layer_grad_t`: in one pass over the layer where ``kernel`` has ``sparse_first_rmsprop_`` and the
    tensors suit it, else that gradient stored and then stepped (the same numbers)."""
    if kernel is not None and hasattr(kernel, "sparse_first_rmsprop_") and \
            kernel.sparse_first_rmsprop_(w1t, v1t, base, gsum, g, x, lr, rho, eps):
        return
    rmsprop_dense_([w1t], [v1t], [first_layer_grad_t(base, gsum, g, x, kernel)], lr, rho, eps, kernel)
