// RMSprop's step in one pass over each tensor, and the row loops the other files share. The first of the kernel's
// sources (rmsprop_kernel.SOURCE_FILES): its includes and helpers serve the files after it.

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
