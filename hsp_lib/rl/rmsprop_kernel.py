"""The update's small C++ loops, built by torch's own extension tooling: RMSprop's step in one pass over each
tensor, and the first layer's pass over the agent's cells.

The step of :meth:`~hsp_lib.rl.popnet.PopulationNet.rmsprop` is memory-bound: at the 16x16 network's
449,539 weights, torch operations read and write the weights, squares, gradients and temporaries about
fifteen times per update. The loop here reads each once and writes the weights and squares once,
computing per element the float32 operations of torch's RMSprop in their order (``addcmul``'s fused
multiply-add included), with the square root correctly rounded::

    v = fma((1 - rho) * g, g, v * rho)              # v.mul_(rho).addcmul_(g, g, value=1 - rho)
    w = w + (-lr * g) / (sqrt(max(v, tiny)) + eps)  # w.addcdiv_(g, sqrt(v) + eps, value=-lr)

(torch's own float32 ``sqrt`` on the CPU may differ from the correctly rounded root by an ulp, so this
differs from :meth:`~hsp_lib.rl.popnet.PopulationNet.rmsprop_reference` in the last bits of some
weights: the fused arithmetic of :data:`~hsp_lib.rl.rundir.TRAINING_ARITHMETIC`). ``rmsprop_all_`` steps a
list of tensors in one call, ``rmsprop_rows_`` a first-layer channel whose gradient is zero outside some
rows (``v`` decays everywhere, the rows step). ``first_layer`` computes the first layer's pre-activation
from the room term and the agent cell's three rows of weights, with the float32 products and sums of
:meth:`~hsp_lib.rl.popnet.PopulationNet._first`'s torch loop in their order (the same bits), and
``dense_grad`` a dense channel's weight gradient as :meth:`~hsp_lib.rl.popnet.PopulationNet.backward`'s
torch operations compute it (the same bits). ``dqn_step_`` and ``room_step_`` are the empty rooms' and the
obstacle rooms' whole fused updates, their trainers' ATen calls in their order (the same bits, without Python
between the ops). Each call checks its tensors and refuses (``False``, or None) where they do not suit it,
touching nothing; the caller then takes its torch operations. The C++ is in ``hsp_lib/rl/kernels``
(:data:`SOURCE_FILES`); those files are part of this module's code for the results' provenance
(:data:`hsp_lib.kit.provenance.COMPILED_SOURCES`).

It is compiled on first use (:func:`kernel`: one to three minutes, once per machine; the build is kept in
torch's extension folder, ``TORCH_EXTENSIONS_DIR`` or ``~/.cache/torch_extensions``) with the machine's own
vector instructions and without contracting products and sums into fused multiply-adds, and used for
contiguous float32 CPU tensors only. Where it cannot be built (no C++ compiler or no ``ninja``) or
``HSP_RMSPROP_KERNEL=0``, the update computes the same numbers in torch operations, slower
(``tests/test_speed.py`` checks the two agree bit for bit).
"""
from __future__ import annotations

import functools
import hashlib
import os
import platform
from pathlib import Path
from typing import Any

import torch

SOURCE_FILES = ("rmsprop.cpp", "population.cpp", "room.cpp")
"""The kernel's C++ sources in ``hsp_lib/rl/kernels``, compiled as one translation unit in this order (the
first holds the includes and the helpers the others call): RMSprop's loops, the empty rooms' population step,
the obstacle rooms' step."""
SOURCE = "\n".join((Path(__file__).with_name("kernels") / f).read_text() for f in SOURCE_FILES)
"""The kernel's whole source (its hash names the build, :func:`_name`)."""


def _name() -> str:
    """The extension's name: the source and this CPU's instruction set (it is built with ``-march=native``)."""
    flags = ""
    try:
        with open("/proc/cpuinfo") as fh:
            flags = next((line for line in fh if line.startswith("flags")), "")
    except OSError:
        pass
    key = hashlib.sha256((SOURCE + platform.machine() + flags + torch.__version__).encode()).hexdigest()[:12]
    return f"hsp_rmsprop_{key}"


@functools.lru_cache(maxsize=1)
def kernel() -> Any | None:
    """The compiled module, built on first call: its ``rmsprop_(w, v, g, lr, rho, eps, decay)`` (``decay`` what
    ``v`` is multiplied by first: ``rho``, or 1 for squares already decayed), ``rmsprop_all_(ws, vs, gs, lr, rho,
    eps, decay)``, ``rmsprop_rows_(w, v, rows, g, lr, rho, eps)``, ``first_layer(room, a0, a1, a2, flat,
    delta, bsz)``, ``dense_grad(base, gsum, g, cell, delta)``, ``q_values_``, ``dqn_step_``, ``sparse_first_`` and
    ``sparse_first_grad_``, ``sparse_first_rmsprop_``, ``room_step_`` and ``room_act_`` (see the sources);
    None where it cannot be built or ``HSP_RMSPROP_KERNEL=0``."""
    if os.environ.get("HSP_RMSPROP_KERNEL", "1") == "0":
        return None
    try:
        from torch.utils.cpp_extension import load_inline

        return load_inline(_name(), cpp_sources=SOURCE,
                           functions=["rmsprop_", "rmsprop_all_", "rmsprop_rows_", "first_layer", "dense_grad", "q_values_",
                                      "dqn_step_", "sparse_first_", "sparse_first_grad_", "sparse_first_rmsprop_",
                                      "room_step_", "room_act_"],
                           extra_cflags=["-O3", "-march=native", "-ffp-contract=off", "-fno-math-errno"])
    except Exception:  # no compiler, no ninja, a failed build: the torch step computes the same numbers
        return None


def usable(tensors: list[torch.Tensor]) -> bool:
    """Whether the kernel can step these tensors (contiguous float32 on the CPU)."""
    return all(t.device.type == "cpu" and t.dtype == torch.float32 and t.is_contiguous() for t in tensors)
