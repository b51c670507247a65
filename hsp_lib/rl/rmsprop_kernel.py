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

// The first layer's room term b1 + W1 @ base (N, H) from the channels' weights A (N, cells, H) (PopulationNet.room).
static torch::Tensor room_(const std::vector<torch::Tensor>& A, const torch::Tensor& b0,
                           const std::vector<torch::Tensor>& base, const std::vector<torch::Tensor>& nz,
                           const std::vector<bool>& dense) {
  torch::Tensor z = b0;
  for (size_t k = 0; k < 3; ++k) {
    if (dense[k]) z = z + at::matmul(base[k], A[k]);
    else if (nz[k].numel()) z = z + at::matmul(base[k].index_select(0, nz[k]), A[k].index_select(1, nz[k]));
  }
  return z;
}

// Q-values (N, bsz, outputs) from the room term z1 and the samples' rows flat and deltas table (PopulationNet._first,
// .forward); each layer's pre-activation and activation appended to acts and hs where given.
static torch::Tensor forward_(const std::vector<torch::Tensor>& A, const std::vector<torch::Tensor>& W,
                              const std::vector<torch::Tensor>& b, const torch::Tensor& z1, const torch::Tensor& flat,
                              const torch::Tensor& table, int64_t bsz, std::vector<torch::Tensor>* acts,
                              std::vector<torch::Tensor>* hs) {
  torch::Tensor z = first_layer(z1, A[0], A[1], A[2], flat, table, bsz);
  TORCH_CHECK(z.defined(), "forward_: first_layer refused tensors it was checked to suit");
  if (acts) acts->push_back(z);
  torch::Tensor h = at::relu(z);
  if (hs) hs->push_back(h);
  const size_t L = W.size();
  for (size_t i = 0; i < L; ++i) {
    z = at::baddbmm(b[i + 1].unsqueeze(1), h, W[i].transpose(1, 2));
    if (i < L - 1) {
      if (acts) acts->push_back(z);
      h = at::relu(z);
      if (hs) hs->push_back(h);
    }
  }
  return z;
}

// Whether the network's tensors suit the calls below: three first-layer channels A (N, cells, H) with their
// squares, L >= 1 dense layers W with L + 1 biases b, contiguous float32 on the CPU; the room's int64 nz.
static bool net_fits(const std::vector<torch::Tensor>& A, const std::vector<torch::Tensor>& W,
                     const std::vector<torch::Tensor>& b, const std::vector<torch::Tensor>& base,
                     const std::vector<torch::Tensor>& nz, const std::vector<bool>& dense) {
  const size_t L = W.size();
  if (A.size() != 3 || base.size() != 3 || nz.size() != 3 || dense.size() != 3 || L == 0 || b.size() != L + 1)
    return false;
  for (const auto* ts : {&A, &W, &b, &base})
    for (const auto& t : *ts) if (!fits(t, at::kFloat)) return false;
  for (size_t k = 0; k < 3; ++k)
    if (!fits(nz[k], at::kLong) || A[k].dim() != 3 || A[k].sizes() != A[0].sizes()) return false;
  return true;
}

// Whether the samples' cells of PopulationNet.cells_of (cell (N, bsz), flat (N * bsz), table (N, bsz, 3)) suit a
// network of N members of C cells: contiguous, int64 / float32, every index in range.
static bool cells_fit(const torch::Tensor& cell, const torch::Tensor& flat, const torch::Tensor& table, int64_t N,
                      int64_t C, int64_t bsz) {
  if (!fits(cell, at::kLong) || !fits(flat, at::kLong) || !fits(table, at::kFloat) || cell.dim() != 2
      || cell.size(0) != N || cell.size(1) != bsz || flat.numel() != N * bsz || table.numel() != 3 * N * bsz)
    return false;
  const int64_t* I = flat.data_ptr<int64_t>();
  const int64_t* CI = cell.data_ptr<int64_t>();
  for (int64_t l = 0; l < N * bsz; ++l) if (I[l] < 0 || I[l] >= N * C || CI[l] < 0 || CI[l] >= C) return false;
  return true;
}

// The acting pass (Trainer.tick): the room term at the current weights (N, H) and the Q-values (N, bsz, outputs)
// of the samples given by cell, flat, table, the ops of PopulationNet.room and .forward in their order. Empty
// (None in Python) unless every tensor fits.
std::vector<torch::Tensor> q_values_(std::vector<torch::Tensor> A, std::vector<torch::Tensor> W,
                                     std::vector<torch::Tensor> b, std::vector<torch::Tensor> base,
                                     std::vector<torch::Tensor> nz, std::vector<bool> dense, torch::Tensor cell,
                                     torch::Tensor flat, torch::Tensor table) {
  if (!net_fits(A, W, b, base, nz, dense) || cell.dim() != 2
      || !cells_fit(cell, flat, table, A[0].size(0), A[0].size(1), cell.size(1)) || cell.size(1) == 0) return {};
  torch::NoGradGuard no_grad;
  torch::Tensor room = room_(A, b[0], base, nz, dense);
  return {room, forward_(A, W, b, room, flat, table, cell.size(1), nullptr, nullptr)};
}

// One gradient update of a population without target networks, every member due, every sample counted: the ops
// of the trainer's fused step (Trainer._batched_step, PopulationNet.forward, .backward and .rmsprop) in their
// order, each the same ATen call on tensors of the same shapes and strides (so the same bits), called from here
// rather than from Python. A, W, b and vA, vW, vb: the weights and squares (stepped in place); base, nz, dense:
// the room per channel; room: the first layer's room term at these weights (empty: computed here); cell, flat,
// table: PopulationNet.cells_of of [s; s2] (N, 2B); a, r, done (N, B); gamma, scale (N). The squared errors'
// sums (N); an undefined tensor (None in Python), with nothing touched, unless every tensor fits. eps_in_sqrt: the
// denominator sqrt(v + eps), RMSprop as PopulationNet.rmsprop_reference computes it, op by op.
torch::Tensor dqn_step_(std::vector<torch::Tensor> A, std::vector<torch::Tensor> W, std::vector<torch::Tensor> b,
                        std::vector<torch::Tensor> vA, std::vector<torch::Tensor> vW, std::vector<torch::Tensor> vb,
                        std::vector<torch::Tensor> base, std::vector<torch::Tensor> nz, std::vector<bool> dense,
                        torch::Tensor room, torch::Tensor cell, torch::Tensor flat, torch::Tensor table,
                        torch::Tensor a, torch::Tensor r, torch::Tensor done, torch::Tensor gamma, torch::Tensor scale,
                        torch::Tensor offsets, double lr, double rho, double eps, bool eps_in_sqrt) {
  if (!net_fits(A, W, b, base, nz, dense)) return torch::Tensor();
  const size_t L = W.size();
  if (vA.size() != 3 || vW.size() != L || vb.size() != L + 1) return torch::Tensor();
  for (const auto* ts : {&vA, &vW, &vb})
    for (const auto& t : *ts) if (!fits(t, at::kFloat)) return torch::Tensor();
  for (size_t k = 0; k < 3; ++k) if (vA[k].numel() != A[k].numel()) return torch::Tensor();
  for (size_t i = 0; i < L; ++i) if (vW[i].numel() != W[i].numel()) return torch::Tensor();
  for (size_t i = 0; i <= L; ++i) if (vb[i].numel() != b[i].numel()) return torch::Tensor();
  const int64_t N = A[0].size(0), C = A[0].size(1), H = A[0].size(2), B = a.dim() == 2 ? a.size(1) : 0, B2 = 2 * B;
  if (B == 0 || !fits(a, at::kLong) || !fits(r, at::kFloat) || !fits(done, at::kFloat) || !fits(gamma, at::kFloat)
      || !fits(scale, at::kFloat) || !fits(offsets, at::kLong) || !cells_fit(cell, flat, table, N, C, B2)
      || a.size(0) != N || r.numel() != N * B || done.numel() != N * B || gamma.numel() != N || scale.numel() != N
      || offsets.dim() != 2 || offsets.size(0) < N || offsets.size(1) != 1
      || (room.numel() != 0 && (!fits(room, at::kFloat) || room.numel() != N * H)))
    return torch::Tensor();
  const int64_t* AI = a.data_ptr<int64_t>();
  for (int64_t l = 0; l < N * B; ++l) if (AI[l] < 0 || AI[l] >= W[L - 1].size(1)) return torch::Tensor();
  torch::NoGradGuard no_grad;
  // forward over [s; s2] (PopulationNet.room, ._first, .forward)
  std::vector<torch::Tensor> acts, hs;
  torch::Tensor z1 = room.numel() == 0 ? room_(A, b[0], base, nz, dense) : room;
  torch::Tensor z = forward_(A, W, b, z1, flat, table, B2, &acts, &hs);
  // the target and dL/dQ (Trainer._batched_step), on the first B samples of each member (PopulationNet.head)
  auto deltas = table.unbind(-1);
  torch::Tensor cellh = cell.slice(1, 0, B);
  for (auto& t : acts) t = t.slice(1, 0, B);
  for (auto& t : hs) t = t.slice(1, 0, B);
  torch::Tensor q_all = z.slice(1, 0, B);
  torch::Tensor q_next = std::get<0>(z.slice(1, B, B2).max(2));
  torch::Tensor y = r + gamma.unsqueeze(1) * q_next * (1 - done);
  torch::Tensor au = a.unsqueeze(2);
  torch::Tensor q = q_all.gather(2, au).squeeze(2);
  torch::Tensor err = q - y;
  torch::Tensor g = at::zeros_like(q_all).scatter_(2, au, (scale.unsqueeze(1) * err).unsqueeze(2));
  // backward (PopulationNet.backward, fused)
  std::vector<torch::Tensor> gW(L), gb(L + 1), gA(3), where(3);
  for (int64_t i = (int64_t)L - 1; i >= 0; --i) {
    gW[i] = at::bmm(g.transpose(1, 2), hs[i]);
    gb[i + 1] = g.sum(1);
    g = at::bmm(g, W[i]);
    g = at::threshold_backward(g, acts[i], 0);
  }
  torch::Tensor gsum = g.sum(1);
  gb[0] = gsum;
  torch::Tensor same = (cellh.unsqueeze(2) == cellh.unsqueeze(1)).to(at::kFloat);
  for (size_t k = 0; k < 3; ++k) {
    torch::Tensor dk = deltas[k].slice(1, 0, B);
    if (dense[k]) {
      gA[k] = dense_grad(base[k], gsum, g, cellh, dk);
      TORCH_CHECK(gA[k].defined(), "dqn_step_: dense_grad refused tensors it was checked to suit");
      continue;
    }
    torch::Tensor contrib = g * dk.unsqueeze(2);
    torch::Tensor rows = at::bmm(same, contrib);
    where[k] = cellh;
    const int64_t m = nz[k].numel();
    if (m) {
      torch::Tensor rm = base[k].index_select(0, nz[k]).view({1, -1, 1}) * gsum.unsqueeze(1);
      torch::Tensor hit = (cellh.unsqueeze(2) == nz[k]).to(at::kFloat);
      rows = rows + at::bmm(hit, rm);
      rows = at::cat({rows, rm + at::bmm(hit.transpose(1, 2), contrib)}, 1);
      where[k] = at::cat({cellh, nz[k].expand({N, m})}, 1);
    }
    gA[k] = rows;
  }
  std::vector<torch::Tensor> ps, vs, gs;
  for (size_t k = 0; k < 3; ++k) if (dense[k]) { ps.push_back(A[k]); vs.push_back(vA[k]); gs.push_back(gA[k]); }
  for (size_t i = 0; i < L; ++i) { ps.push_back(W[i]); vs.push_back(vW[i]); gs.push_back(gW[i]); }
  for (size_t i = 0; i <= L; ++i) { ps.push_back(b[i]); vs.push_back(vb[i]); gs.push_back(gb[i]); }
  if (eps_in_sqrt) {  // PopulationNet.rmsprop_reference: tensor by tensor, then the sparse channels' rows
    for (size_t t = 0; t < ps.size(); ++t) {
      vs[t].mul_(rho).addcmul_(gs[t], gs[t], 1 - rho);
      ps[t].addcdiv_(gs[t], vs[t].add(eps).sqrt_(), -lr);
    }
    torch::Tensor rows = at::arange(N, cell.options()).unsqueeze(1);
    for (size_t k = 0; k < 3; ++k) {
      if (dense[k]) continue;
      vA[k].mul_(rho);
      torch::Tensor vc = vA[k].index({rows, where[k]}).addcmul_(gA[k], gA[k], 1 - rho);
      torch::Tensor pc = A[k].index({rows, where[k]}).addcdiv_(gA[k], vc.add(eps).sqrt_(), -lr);
      vA[k].index_put_({rows, where[k]}, vc);
      A[k].index_put_({rows, where[k]}, pc);
    }
    return (err * err).sum(1);
  }
  // RMSprop (PopulationNet.rmsprop): the dense tensors in one pass each, then the sparse channels' rows
  TORCH_CHECK(rmsprop_all_(ps, vs, gs, lr, rho, eps, rho), "dqn_step_: rmsprop_all_ refused its tensors");
  for (size_t k = 0; k < 3; ++k) {
    if (dense[k]) continue;
    torch::Tensor fl = (where[k] + offsets.slice(0, 0, N)).view(-1);
    TORCH_CHECK(rmsprop_rows_(A[k], vA[k], fl, gA[k], lr, rho, eps), "dqn_step_: rmsprop_rows_ refused its tensors");
  }
  return (err * err).sum(1);
}

// The first layer of a dense network on observations x (M, D) that differ from a base observation (D) in a few
// entries: z[m, :] = zb + sum over j, in increasing order, with x[m, j] != base[j] of w1t[j, :] * (x[m, j] - base[j]),
// each difference, product and sum rounded to float32 in that order. zb (H): the layer's pre-activation at the
// base; w1t (D, H): the layer's weights transposed. An undefined tensor (None in Python) unless every tensor fits.
torch::Tensor sparse_first_(torch::Tensor zb, torch::Tensor w1t, torch::Tensor x, torch::Tensor base) {
  if (!fits(zb, at::kFloat) || !fits(w1t, at::kFloat) || !fits(x, at::kFloat) || !fits(base, at::kFloat)
      || x.dim() != 2 || w1t.dim() != 2 || zb.numel() != w1t.size(1) || base.numel() != w1t.size(0)
      || x.size(1) != w1t.size(0)) return torch::Tensor();
  const int64_t M = x.size(0), D = x.size(1), H = w1t.size(1);
  torch::Tensor z = torch::empty({M, H}, x.options());
  float* Z = z.data_ptr<float>();
  const float* Q = zb.data_ptr<float>();
  const float* W = w1t.data_ptr<float>();
  const float* X = x.data_ptr<float>();
  const float* P = base.data_ptr<float>();
  for (int64_t m = 0; m < M; ++m) {
    float* out = Z + m * H;
    std::copy(Q, Q + H, out);
    for (int64_t j = 0; j < D; ++j) {
      const float d = X[m * D + j] - P[j];
      if (d != 0.0f) add_scaled_row_(out, W + j * H, d, H);
    }
  }
  return z;
}

// sparse_first_'s weight gradient, transposed (D, H): gt[j, :] = base[j] * gsum, then for each m in order and each j
// with x[m, j] != base[j]: gt[j, :] += g[m, :] * (x[m, j] - base[j]), each product and sum rounded to float32.
// gsum (H): the sum of g over its rows; g (M, H); x (M, D). An undefined tensor (None in Python) unless every
// tensor fits.
torch::Tensor sparse_first_grad_(torch::Tensor base, torch::Tensor gsum, torch::Tensor g, torch::Tensor x) {
  if (!fits(base, at::kFloat) || !fits(gsum, at::kFloat) || !fits(g, at::kFloat) || !fits(x, at::kFloat)
      || g.dim() != 2 || x.dim() != 2 || g.size(0) != x.size(0) || gsum.numel() != g.size(1)
      || base.numel() != x.size(1)) return torch::Tensor();
  const int64_t M = x.size(0), D = x.size(1), H = g.size(1);
  torch::Tensor gt = torch::empty({D, H}, g.options());
  float* K = gt.data_ptr<float>();
  const float* P = base.data_ptr<float>();
  const float* S = gsum.data_ptr<float>();
  const float* G = g.data_ptr<float>();
  const float* X = x.data_ptr<float>();
  for (int64_t j = 0; j < D; ++j) scale_row_(K + j * H, S, P[j], H);
  for (int64_t m = 0; m < M; ++m)
    for (int64_t j = 0; j < D; ++j) {
      const float d = X[m * D + j] - P[j];
      if (d != 0.0f) add_scaled_row_(K + j * H, G + m * H, d, H);
    }
  return gt;
}

static void __attribute__((noinline)) rms_row_(float* W, float* V, const float* G, float r, float c, float m, float e,
                                               int64_t H) {
  const float tiny = 1.17549435e-38f;
  for (int64_t i = 0; i < H; ++i) {
    const float gi = G[i];
    const float vi = std::fma(c * gi, gi, V[i] * r);
    V[i] = vi;
    W[i] = W[i] + (m * gi) / (std::sqrt(std::max(vi, tiny)) + e);
  }
}

static void __attribute__((noinline)) decay_row_(float* V, float r, int64_t H) {
  for (int64_t i = 0; i < H; ++i) V[i] = V[i] * r;
}

// sparse_first_grad_ and rmsprop_ (decay rho) of its gradient in one pass over the first layer, the gradient never
// stored: for each input j, the row g_j = base[j] * gsum, plus for each m in order with x[m, j] != base[j],
// g[m, :] * (x[m, j] - base[j]); then w1t[j, :], v1t[j, :] step with g_j, each product and sum rounded to float32
// as there. A row whose g_j is zero (base[j] == 0, no sample differs there) only decays v1t[j, :] (v * rho, what
// the step computes with a zero gradient) and leaves w1t[j, :] as it is (w + 0 == w for every weight: none is -0,
// since no float32 sum of nonzero values rounds to -0 and the initialisers draw none). w1t, v1t (D, H); base (D);
// gsum (H); g (M, H); x (M, D). False, and nothing stepped, unless every tensor fits.
bool sparse_first_rmsprop_(torch::Tensor w1t, torch::Tensor v1t, torch::Tensor base, torch::Tensor gsum,
                           torch::Tensor g, torch::Tensor x, double lr, double rho, double eps) {
  if (!fits(w1t, at::kFloat) || !fits(v1t, at::kFloat) || !fits(base, at::kFloat) || !fits(gsum, at::kFloat)
      || !fits(g, at::kFloat) || !fits(x, at::kFloat) || w1t.dim() != 2 || g.dim() != 2 || x.dim() != 2
      || v1t.sizes() != w1t.sizes() || x.size(0) != g.size(0) || x.size(1) != w1t.size(0)
      || base.numel() != w1t.size(0) || g.size(1) != w1t.size(1) || gsum.numel() != w1t.size(1)) return false;
  const int64_t M = x.size(0), D = x.size(1), H = g.size(1);
  const float* P = base.data_ptr<float>();
  const float* S = gsum.data_ptr<float>();
  const float* G = g.data_ptr<float>();
  const float* X = x.data_ptr<float>();
  float* W = w1t.data_ptr<float>();
  float* V = v1t.data_ptr<float>();
  // the entries where each sample differs from base, grouped by input j, samples in increasing order
  std::vector<int64_t> count(D + 1, 0);
  for (int64_t m = 0; m < M; ++m)
    for (int64_t j = 0; j < D; ++j) if (X[m * D + j] - P[j] != 0.0f) ++count[j + 1];
  for (int64_t j = 0; j < D; ++j) count[j + 1] += count[j];
  std::vector<int64_t> who(count[D]);
  std::vector<float> by(count[D]);
  std::vector<int64_t> fill(count.begin(), count.end() - 1);
  for (int64_t m = 0; m < M; ++m)
    for (int64_t j = 0; j < D; ++j) {
      const float d = X[m * D + j] - P[j];
      if (d != 0.0f) { who[fill[j]] = m; by[fill[j]] = d; ++fill[j]; }
    }
  const float r = (float)rho, c = (float)(1.0 - rho), mm = (float)(-lr), e = (float)eps;
  std::vector<float> row(H);
  for (int64_t j = 0; j < D; ++j) {
    if (P[j] == 0.0f && count[j] == count[j + 1]) { decay_row_(V + j * H, r, H); continue; }
    scale_row_(row.data(), S, P[j], H);
    for (int64_t k = count[j]; k < count[j + 1]; ++k) add_scaled_row_(row.data(), G + who[k] * H, by[k], H);
    rms_row_(W + j * H, V + j * H, row.data(), r, c, mm, e, H);
  }
  return true;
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
    delta, bsz)``, ``dense_grad(base, gsum, g, cell, delta)``, ``q_values_``, ``dqn_step_``, ``sparse_first_`` and
    ``sparse_first_grad_``, ``sparse_first_rmsprop_`` (see the source);
    None where it cannot be built or ``HSP_RMSPROP_KERNEL=0``."""
    if os.environ.get("HSP_RMSPROP_KERNEL", "1") == "0":
        return None
    try:
        from torch.utils.cpp_extension import load_inline

        return load_inline(_name(), cpp_sources=SOURCE,
                           functions=["rmsprop_", "rmsprop_all_", "rmsprop_rows_", "first_layer", "dense_grad", "q_values_",
                                      "dqn_step_", "sparse_first_", "sparse_first_grad_", "sparse_first_rmsprop_"],
                           extra_cflags=["-O3", "-march=native", "-ffp-contract=off", "-fno-math-errno"])
    except Exception:  # no compiler, no ninja, a failed build: the torch step computes the same numbers
        return None


def usable(tensors: list[torch.Tensor]) -> bool:
    """Whether the kernel can step these tensors (contiguous float32 on the CPU)."""
    return all(t.device.type == "cpu" and t.dtype == torch.float32 and t.is_contiguous() for t in tensors)
