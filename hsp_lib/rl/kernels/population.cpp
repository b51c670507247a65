// The empty rooms' population trainer: the first layer over the agent's cells, the acting pass and the whole
// update (PopulationNet, Trainer._batched_step). One translation unit after rmsprop.cpp (rmsprop_kernel.SOURCE).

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
