// The obstacle rooms' trainer (RoomTrainer): the first layer from the entries an observation changes in the empty
// room, its RMSprop step in the pass that computes its gradient, and the whole fused update. One translation unit
// after rmsprop.cpp (rmsprop_kernel.SOURCE).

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

// One fused update of RoomTrainer without a target network (RoomTrainer._fused_step): its ATen calls in their order
// on tensors of the same shapes and strides (so the same bits), called from here rather than from Python. W, b: the
// layers' weights (out, in) and biases, as the network holds them (the first weight transposed in memory where
// sparse); vW, vb: their square averages (stepped in place, the same strides); steps: the optimiser's step count of
// each weight and bias in turn (each plus 1); both: [s; s2] (2B, D) float32; a
// (B) int64, r, done (B) float32; base (D): the empty room's observation; sparse: the first layer from the entries
// each observation changes there (sparse_first_, sparse_first_rmsprop_), else a dense product. Returns q - y (B); an
// undefined tensor (None in Python), with nothing touched, unless every tensor fits.
torch::Tensor room_step_(std::vector<torch::Tensor> W, std::vector<torch::Tensor> b, std::vector<torch::Tensor> vW,
                         std::vector<torch::Tensor> vb, std::vector<torch::Tensor> steps, torch::Tensor both,
                         torch::Tensor a, torch::Tensor r, torch::Tensor done, torch::Tensor base, double gamma,
                         double scale, double lr, double rho, double eps, bool sparse) {
  const size_t L = W.size();
  if (L < 2 || b.size() != L || vW.size() != L || vb.size() != L || steps.size() != 2 * L) return torch::Tensor();
  for (const auto& t : steps) if (!fits(t, at::kFloat) || t.numel() != 1) return torch::Tensor();
  if (!fits(both, at::kFloat) || both.dim() != 2 || both.size(0) % 2 != 0 || both.size(0) == 0
      || !fits(a, at::kLong) || !fits(r, at::kFloat) || !fits(done, at::kFloat) || !fits(base, at::kFloat))
    return torch::Tensor();
  const int64_t B = both.size(0) / 2, D = both.size(1);
  if (a.numel() != B || r.numel() != B || done.numel() != B || base.numel() != D) return torch::Tensor();
  int64_t in = D;
  for (size_t i = 0; i < L; ++i) {
    const torch::Tensor& w = W[i];
    const bool held_t = sparse && i == 0;  // (out, in) with the strides of its contiguous transpose
    if (!w.device().is_cpu() || w.scalar_type() != at::kFloat || w.dim() != 2 || w.size(1) != in
        || !(held_t ? w.t().is_contiguous() : w.is_contiguous()) || !fits(b[i], at::kFloat) || b[i].numel() != w.size(0)
        || !vW[i].device().is_cpu() || vW[i].scalar_type() != at::kFloat || vW[i].sizes() != w.sizes()
        || vW[i].strides() != w.strides() || !fits(vb[i], at::kFloat) || vb[i].numel() != b[i].numel())
      return torch::Tensor();
    in = w.size(0);
  }
  const int64_t* AI = a.data_ptr<int64_t>();
  for (int64_t l = 0; l < B; ++l) if (AI[l] < 0 || AI[l] >= in) return torch::Tensor();
  torch::NoGradGuard no_grad;
  for (auto& t : steps) t.add_(1);  // the optimiser's step counts (torch.optim.RMSprop's state)
  // forward over [s; s2]
  std::vector<torch::Tensor> hs, zs;
  torch::Tensor h = both, z;
  for (size_t i = 0; i < L; ++i) {
    hs.push_back(h);
    if (i == 0 && sparse) {
      torch::Tensor zb = at::addmv(b[0], W[0], base);
      z = sparse_first_(zb, W[0].t(), h, base);
      TORCH_CHECK(z.defined(), "room_step_: sparse_first_ refused tensors it was checked to suit");
    } else {
      z = at::addmm(b[i], h, W[i].t());
    }
    if (i < L - 1) {
      zs.push_back(z);
      h = at::relu(z);
    }
  }
  // the target and dL/dQ on the first B rows
  torch::Tensor y = r + std::get<0>(z.slice(0, B, 2 * B).max(1)) * gamma * (1 - done);
  torch::Tensor au = a.unsqueeze(1);
  torch::Tensor err = z.slice(0, 0, B).gather(1, au).squeeze(1) - y;
  torch::Tensor g = at::zeros({B, z.size(1)}, z.options()).scatter_(1, au, (err * scale).unsqueeze(1));
  // backward
  std::vector<torch::Tensor> gW(L), gb(L);
  for (int64_t i = (int64_t)L - 1; i >= 0; --i) {
    gb[i] = g.sum(0);
    if (i || !sparse) gW[i] = g.t().mm(hs[i].slice(0, 0, B));
    if (i) g = at::threshold_backward(g.mm(W[i]), zs[i - 1].slice(0, 0, B), 0);
  }
  // RMSprop: the sparse first layer in the pass that computes its gradient, then every other tensor in one pass
  std::vector<torch::Tensor> ps, vs, gs;
  for (size_t i = 0; i < L; ++i) {
    if (i || !sparse) { ps.push_back(W[i]); vs.push_back(vW[i]); gs.push_back(gW[i]); }
    ps.push_back(b[i]); vs.push_back(vb[i]); gs.push_back(gb[i]);
  }
  if (sparse)
    TORCH_CHECK(sparse_first_rmsprop_(W[0].t(), vW[0].t(), base, gb[0], g, hs[0].slice(0, 0, B), lr, rho, eps),
                "room_step_: sparse_first_rmsprop_ refused tensors it was checked to suit");
  TORCH_CHECK(rmsprop_all_(ps, vs, gs, lr, rho, eps, rho), "room_step_: rmsprop_all_ refused its tensors");
  return err;
}

// The greedy action of one observation x (1, D) float32 (RoomTrainer.run_episode): the ATen calls of the network's
// forward pass (nn.Linear, then ReLU, layer by layer) on its own weights W, b, then the argmax of the Q-values; -1,
// with nothing computed, unless every tensor fits.
int64_t room_act_(std::vector<torch::Tensor> W, std::vector<torch::Tensor> b, torch::Tensor x) {
  const size_t L = W.size();
  if (L == 0 || b.size() != L || !fits(x, at::kFloat) || x.dim() != 2 || x.size(0) != 1) return -1;
  int64_t in = x.size(1);
  for (size_t i = 0; i < L; ++i) {
    if (!W[i].device().is_cpu() || W[i].scalar_type() != at::kFloat || W[i].dim() != 2 || W[i].size(1) != in
        || !fits(b[i], at::kFloat) || b[i].numel() != W[i].size(0)) return -1;
    in = W[i].size(0);
  }
  torch::NoGradGuard no_grad;
  torch::Tensor h = x;
  for (size_t i = 0; i < L; ++i) {
    h = at::linear(h, W[i], b[i]);
    if (i < L - 1) h = at::relu(h);
  }
  return h[0].argmax().item<int64_t>();
}
