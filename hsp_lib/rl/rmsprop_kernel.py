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
torch operations compute it (the same bits). Each call
checks its tensors and refuses (``False``, or None) where they do not suit it, touching
nothing; the caller then takes its torch operations.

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
from typing import Any

import torch

SOURCE = r"""
#include <torch/extension.h>
#include <algorithm>
#include <cmath>
#include <vector>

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

static bool fits(const torch::Tensor& t, at::ScalarType type) {
  return t.device().is_cpu() && t.scalar_type() == type && t.is_contiguous();
}

// rmsprop_ of each (w, v, g) triple; false, and nothing stepped, unless every tensor fits and sizes match.
bool rmsprop_all_(std::vector<torch::Tensor> w, std::vector<torch::Tensor> v, std::vector<torch::Tensor> g,
                  double lr, double rho, double eps, double decay) {
  if (w.size() != v.size() || w.size() != g.size()) return false;
  for (size_t k = 0; k < w.size(); ++k) {
    if (!fits(w[k], at::kFloat) || !fits(v[k], at::kFloat) || !fits(g[k], at::kFloat)) return false;
    if (v[k].numel() != w[k].numel() || g[k].numel() != w[k].numel()) return false;
  }
  for (size_t k = 0; k < w.size(); ++k) rmsprop_(w[k], v[k], g[k], lr, rho, eps, decay);
  return true;
}

// A channel whose gradient is zero outside some rows: w, v of shape (R, H) (any shape of R * H elements),
// rows (L) int64 into R, g (L, H). First v *= rho everywhere (a zero gradient), then the step with decay 1
// of each listed row; a row listed more than once takes its last listing's gradient (as index_copy_ does).
// False, and nothing stepped, unless every tensor fits.
bool rmsprop_rows_(torch::Tensor w, torch::Tensor v, torch::Tensor rows, torch::Tensor g, double lr, double rho,
                   double eps) {
  if (!fits(w, at::kFloat) || !fits(v, at::kFloat) || !fits(g, at::kFloat) || !fits(rows, at::kLong)) return false;
  const int64_t L = rows.numel();
  if (L == 0 || g.numel() % L != 0 || v.numel() != w.numel()) return false;
  const int64_t H = g.numel() / L;
  if (H == 0 || w.numel() % H != 0) return false;
  const int64_t R = w.numel() / H;
  const int64_t* I = rows.data_ptr<int64_t>();
  for (int64_t l = 0; l < L; ++l) if (I[l] < 0 || I[l] >= R) return false;
  float* W = w.data_ptr<float>();
  float* V = v.data_ptr<float>();
  const float* G = g.data_ptr<float>();
  const float r = (float)rho, c = (float)(1.0 - rho), m = (float)(-lr), e = (float)eps;
  const float tiny = 1.17549435e-38f;
  const int64_t n = v.numel();
  for (int64_t i = 0; i < n; ++i) V[i] = V[i] * r;
  std::vector<char> seen(R, 0);
  for (int64_t l = L - 1; l >= 0; --l) {
    const int64_t row = I[l];
    if (seen[row]) continue;
    seen[row] = 1;
    float* Wr = W + row * H;
    float* Vr = V + row * H;
    const float* Gr = G + l * H;
    for (int64_t j = 0; j < H; ++j) {
      const float gj = Gr[j];
      const float vj = std::fma(c * gj, gj, Vr[j] * 1.0f);
      Vr[j] = vj;
      Wr[j] = Wr[j] + (m * gj) / (std::sqrt(std::max(vj, tiny)) + e);
    }
  }
  return true;
}

// The row loops below, kept apart from the functions that call them: inside a function that also handles
// tensors (which may throw) GCC 12 leaves them scalar; on their own they are vectorized. Each element's products
// and sums are the same float32 operations in the same order either way (no contraction, no reassociation).
static void __attribute__((noinline)) row3_(float* out, const float* q, const float* r0, const float* r1,
                                            const float* r2, float d0, float d1, float d2, int64_t H) {
  for (int64_t j = 0; j < H; ++j) {
    float t = q[j] + r0[j] * d0;
    t = t + r1[j] * d1;
    out[j] = t + r2[j] * d2;
  }
}

static void __attribute__((noinline)) scale_row_(float* out, const float* s, float p, int64_t H) {
  for (int64_t j = 0; j < H; ++j) out[j] = p * s[j];
}

static void __attribute__((noinline)) add_scaled_row_(float* out, const float* g, float d, int64_t H) {
  for (int64_t j = 0; j < H; ++j) out[j] = out[j] + g[j] * d;
}

// The first layer's pre-activation in the empty room: z[n, b, :] = ((room[n] + A0[i] * d0) + A1[i] * d1) + A2[i] * d2,
// i = flat[n * B + b] a row of A_k viewed as (N * cells, H), d_k = delta[n * B + b, k]: each product and sum
// rounded to float32 in that order, as torch's separate mul and add compute them. room (N, H); flat (N * B).
// An undefined tensor (None in Python) unless every tensor fits.
torch::Tensor first_layer(torch::Tensor room, torch::Tensor a0, torch::Tensor a1, torch::Tensor a2,
                          torch::Tensor flat, torch::Tensor delta, int64_t bsz) {
  if (!fits(room, at::kFloat) || !fits(a0, at::kFloat) || !fits(a1, at::kFloat) || !fits(a2, at::kFloat)
      || !fits(flat, at::kLong) || !fits(delta, at::kFloat) || room.dim() != 2 || bsz <= 0) return torch::Tensor();
  const int64_t N = room.size(0), H = room.size(1);
  if (flat.numel() != N * bsz || delta.numel() != 3 * N * bsz || a0.numel() % H != 0
      || a1.numel() != a0.numel() || a2.numel() != a0.numel()) return torch::Tensor();
  const int64_t R = a0.numel() / H;
  const int64_t* I = flat.data_ptr<int64_t>();
  for (int64_t l = 0; l < N * bsz; ++l) if (I[l] < 0 || I[l] >= R) return torch::Tensor();
  torch::Tensor z = torch::empty({N, bsz, H}, room.options());
  float* Z = z.data_ptr<float>();
  const float* Q = room.data_ptr<float>();
  const float* P0 = a0.data_ptr<float>();
  const float* P1 = a1.data_ptr<float>();
  const float* P2 = a2.data_ptr<float>();
  const float* D = delta.data_ptr<float>();
  for (int64_t n = 0; n < N; ++n) {
    for (int64_t b = 0; b < bsz; ++b) {
      const int64_t l = n * bsz + b;
      const float d0 = D[3 * l], d1 = D[3 * l + 1], d2 = D[3 * l + 2];
      const float* r0 = P0 + I[l] * H;
      const float* r1 = P1 + I[l] * H;
      const float* r2 = P2 + I[l] * H;
      const float* q = Q + n * H;
      row3_(Z + l * H, q, r0, r1, r2, d0, d1, d2, H);
    }
  }
  return z;
}

// A dense first-layer channel's gradient: gk[n, c, :] = base[c] * gsum[n, :], then for each sample in order
// (n, then b) gk[n, cell[n, b], :] += g[n, b, :] * delta[n, b], each product and sum rounded to float32 (as
// torch's product and index_add_ compute them). base (cells); gsum (N, H); g (N, B, H); cell, delta (N, B),
// any strides. An undefined tensor (None in Python) unless every tensor fits.
torch::Tensor dense_grad(torch::Tensor base, torch::Tensor gsum, torch::Tensor g, torch::Tensor cell,
                         torch::Tensor delta) {
  if (!fits(base, at::kFloat) || !fits(gsum, at::kFloat) || !fits(g, at::kFloat) || !cell.device().is_cpu()
      || cell.scalar_type() != at::kLong || !delta.device().is_cpu() || delta.scalar_type() != at::kFloat
      || g.dim() != 3 || gsum.dim() != 2 || cell.dim() != 2 || delta.dim() != 2) return torch::Tensor();
  const int64_t N = g.size(0), B = g.size(1), H = g.size(2), C = base.numel();
  if (gsum.size(0) != N || gsum.size(1) != H || cell.size(0) != N || cell.size(1) != B || delta.size(0) != N
      || delta.size(1) != B) return torch::Tensor();
  auto ci = cell.accessor<int64_t, 2>();
  auto di = delta.accessor<float, 2>();
  for (int64_t n = 0; n < N; ++n)
    for (int64_t b = 0; b < B; ++b) if (ci[n][b] < 0 || ci[n][b] >= C) return torch::Tensor();
  torch::Tensor gk = torch::empty({N, C, H}, g.options());
  float* K = gk.data_ptr<float>();
  const float* P = base.data_ptr<float>();
  const float* S = gsum.data_ptr<float>();
  const float* G = g.data_ptr<float>();
  for (int64_t n = 0; n < N; ++n)
    for (int64_t c = 0; c < C; ++c) {
      float* out = K + (n * C + c) * H;
      const float* sn = S + n * H;
      scale_row_(out, sn, P[c], H);
    }
  for (int64_t n = 0; n < N; ++n)
    for (int64_t b = 0; b < B; ++b) {
      float* out = K + (n * C + ci[n][b]) * H;
      const float* gb = G + (n * B + b) * H;
      add_scaled_row_(out, gb, di[n][b], H);
    }
  return gk;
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
    """The compiled module, built on first call: its ``rmsprop_(w, v, g, lr, rho, eps, decay)`` (``decay`` what
    ``v`` is multiplied by first: ``rho``, or 1 for squares already decayed), ``rmsprop_all_(ws, vs, gs, lr, rho,
    eps, decay)``, ``rmsprop_rows_(w, v, rows, g, lr, rho, eps)``, ``first_layer(room, a0, a1, a2, flat,
    delta, bsz)`` and ``dense_grad(base, gsum, g, cell, delta)`` (see the source); None where it cannot be built or ``HSP_RMSPROP_KERNEL=0``."""
    if os.environ.get("HSP_RMSPROP_KERNEL", "1") == "0":
        return None
    try:
        from torch.utils.cpp_extension import load_inline

        return load_inline(_name(), cpp_sources=SOURCE,
                           functions=["rmsprop_", "rmsprop_all_", "rmsprop_rows_", "first_layer", "dense_grad"],
                           extra_cflags=["-O3", "-march=native", "-ffp-contract=off", "-fno-math-errno"])
    except Exception:  # no compiler, no ninja, a failed build: the torch step computes the same numbers
        return None


def usable(tensors: list[torch.Tensor]) -> bool:
    """Whether the kernel can step these tensors (contiguous float32 on the CPU)."""
    return all(t.device.type == "cpu" and t.dtype == torch.float32 and t.is_contiguous() for t in tensors)
