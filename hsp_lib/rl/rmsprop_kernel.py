"""RMSprop's step in one pass over each tensor: a small C++ loop, built by torch's own extension tooling.

The step of :meth:`~hsp_lib.rl.popnet.PopulationNet.rmsprop` is memory-bound: at the 16x16 network's
449,539 weights, torch operations read and write the weights, squares, gradients and temporaries about
fifteen times per update. The loop here reads each once and writes the weights and squares once,
computing per element the float32 operations of torch's RMSprop in their order (``addcmul``'s fused
multiply-add included), with the square root correctly rounded::

    v = fma((1 - rho) * g, g, v * rho)              # v.mul_(rho).addcmul_(g, g, value=1 - rho)
    w = w + (-lr * g) / (sqrt(max(v, tiny)) + eps)  # w.addcdiv_(g, sqrt(v) + eps, value=-lr)

(torch's own float32 ``sqrt`` on the CPU may differ from the correctly rounded root by an ulp, so this
differs from :meth:`~hsp_lib.rl.popnet.PopulationNet.rmsprop_reference` in the last bits of some
weights: the fused arithmetic of :data:`~hsp_lib.rl.rundir.TRAINING_ARITHMETIC`). It is compiled on first
use (:func:`kernel`: one to three minutes, once per machine; the build is kept in torch's extension
folder, ``TORCH_EXTENSIONS_DIR`` or ``~/.cache/torch_extensions``) with the machine's own vector
instructions, and used for contiguous float32 CPU tensors only. Where it cannot be built (no C++
compiler or no ``ninja``) or ``HSP_RMSPROP_KERNEL=0``, ``rmsprop`` computes the same numbers in torch
operations, slower (``tests/test_speed.py`` checks the two agree bit for bit).
"""
from __future__ import annotations

import functools
import hashlib
import os
import platform
from typing import Any

import torch

SOURCE = r"""
#include <torch/extension.h>
#include <algorithm>
#include <cmath>

// One RMSprop step of w (weights), v (square averages) with gradient g, in place; float32, contiguous.
// decay: what v is multiplied by first (rho; 1 for squares already decayed).
void rmsprop_(torch::Tensor w, torch::Tensor v, torch::Tensor g, double lr, double rho, double eps, double decay) {
  float* W = w.data_ptr<float>();
  float* V = v.data_ptr<float>();
  const float* G = g.data_ptr<float>();
  const float r = (float)decay, c = (float)(1.0 - rho), m = (float)(-lr), e = (float)eps;
  const float tiny = 1.17549435e-38f;  // the smallest normal float: sqrt(tiny) + eps == eps
  const int64_t n = w.numel();
  for (int64_t i = 0; i < n; ++i) {
    const float gi = G[i];
    const float vi = std::fma(c * gi, gi, V[i] * r);
    V[i] = vi;
    W[i] = W[i] + (m * gi) / (std::sqrt(std::max(vi, tiny)) + e);
  }
}
"""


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
    """The compiled module (its ``rmsprop_(w, v, g, lr, rho, eps, decay)``, ``decay`` what ``v`` is multiplied
    by first: ``rho``, or 1 for squares already decayed), built on first call; None where it cannot be
    built or ``HSP_RMSPROP_KERNEL=0``."""
    if os.environ.get("HSP_RMSPROP_KERNEL", "1") == "0":
        return None
    try:
        from torch.utils.cpp_extension import load_inline

        return load_inline(_name(), cpp_sources=SOURCE, functions=["rmsprop_"],
                           extra_cflags=["-O3", "-march=native", "-ffp-contract=off", "-fno-math-errno"])
    except Exception:  # no compiler, no ninja, a failed build: the torch step computes the same numbers
        return None


def usable(tensors: list[torch.Tensor]) -> bool:
    """Whether the kernel can step these tensors (contiguous float32 on the CPU)."""
    return all(t.device.type == "cpu" and t.dtype == torch.float32 and t.is_contiguous() for t in tensors)
