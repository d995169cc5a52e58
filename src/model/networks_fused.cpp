// DiTImpl::forward_fused: the DiT of networks.cpp for inference, with the elementwise work fused
// into a few loops around the matrix products (issue #18). Layout: the 2B tokens of B rows are
// stored token-major, X = [translation tokens of rows 0..B-1; rotation tokens of rows 0..B-1]
// ([2B, d], row-major), so a linear layer is one product over all tokens and token k of row n
// is X[k B + n]. Row n uses condition row n / group. The loops run on the calling thread and
// the products thread inside OpenBLAS: at::parallel_for is an inline template that runs
// serially unless its translation unit is compiled with OpenMP, and the shared precompiled
// header is not (so a row-split of the products gained nothing; measured, docs/deployment.md).
#include <cmath>

#include "core/error.hpp"
#include "model/networks.hpp"

namespace hgf::model {

namespace {

// `t` of at least `rows` x `cols` float32 (reallocated only when too small), as a [rows, cols]
// contiguous view.
torch::Tensor grow(torch::Tensor& t, int64_t rows, int64_t cols) {
  if (!t.defined() || t.numel() < rows * cols) t = torch::empty({rows * cols}, torch::kFloat);
  return t.narrow(0, 0, rows * cols).view({rows, cols});
}

// out = a @ w^T + b for w [out, in] (nn::Linear's layout): one BLAS product into a reused
// buffer, on the weights' data without autograd (they are parameters that require grad).
void linear_into(torch::Tensor& out, const torch::Tensor& a, const torch::Tensor& w,
                 const torch::Tensor& b) {
  at::addmm_out(out, b.detach(), a, w.detach().t());
}

// Rows [r0, r1) of X: out = LN(X) (1 + scale_u) + shift_u, LayerNorm without affine (eps 1e-6,
// as the modules), shift/scale of the row's condition u = (r mod B) / group read from `mod`
// [U, ld] at column offsets shift_off and shift_off + d.
void norm_modulate(const float* X, float* out, int64_t r0, int64_t r1, int64_t d, int64_t B,
                   int64_t group, const float* mod, int64_t ld, int64_t shift_off) {
  for (int64_t r = r0; r < r1; ++r) {
    const float* x = X + r * d;
    double mean = 0, sq = 0;
    for (int64_t i = 0; i < d; ++i) mean += x[i];
    mean /= static_cast<double>(d);
    for (int64_t i = 0; i < d; ++i) sq += (x[i] - mean) * (x[i] - mean);
    const auto rstd = static_cast<float>(1.0 / std::sqrt(sq / static_cast<double>(d) + 1e-6));
    const auto m = static_cast<float>(mean);
    const float* shift = mod + ((r % B) / group) * ld + shift_off;
    const float* scale = shift + d;
    float* o = out + r * d;
    for (int64_t i = 0; i < d; ++i) o[i] = (x[i] - m) * rstd * (1 + scale[i]) + shift[i];
  }
}

// Rows [r0, r1): X += gate_u * Y (the gated residual of adaLN-Zero).
void gated_add(float* X, const float* Y, int64_t r0, int64_t r1, int64_t d, int64_t B,
               int64_t group, const float* mod, int64_t ld, int64_t gate_off) {
  for (int64_t r = r0; r < r1; ++r) {
    const float* g = mod + ((r % B) / group) * ld + gate_off;
    float* x = X + r * d;
    const float* y = Y + r * d;
    for (int64_t i = 0; i < d; ++i) x[i] += g[i] * y[i];
  }
}

}  // namespace

r3so3::Tangent DiTImpl::forward_fused(const torch::Tensor& p, const torch::Tensor& R,
                                      const torch::Tensor& t, const torch::Tensor& y,
                                      const torch::Tensor& gamma, const torch::Tensor& drop,
                                      int64_t group, DiTWorkspace& ws) {
  if (!p.device().is_cpu() || p.scalar_type() != torch::kFloat ||
      type_emb_.scalar_type() != torch::kFloat || !type_emb_.device().is_cpu())
    return forward(p, R, t, y, gamma, drop, group);
  check_inputs(p, R, t, y, group);
  torch::NoGradGuard no_grad;
  const int64_t B = p.size(0), d = opts_.dim, H = opts_.heads, hd = d / H, F = opts_.mlp_ratio * d,
                N2 = 2 * B;
  const auto c = condition(t, y, gamma, drop).contiguous();  // [U, d]

  // Tokens: X[k B + n] = in_k(row n) + type_emb[k].
  auto X = grow(ws.x, N2, d);
  {
    auto Xp = X.narrow(0, 0, B), Xr = X.narrow(0, B, B);
    linear_into(Xp, p.contiguous(), in_p_->weight, in_p_->bias.detach() + type_emb_[0][0].detach());
    linear_into(Xr, R.reshape({B, 9}).contiguous(), in_r_->weight,
                in_r_->bias.detach() + type_emb_[0][1].detach());
  }
  auto Hn = grow(ws.h, N2, d), QKV = grow(ws.qkv, N2, 3 * d), A = grow(ws.att, N2, d),
       O = grow(ws.out, N2, d), Fh = grow(ws.hidden, N2, F);
  float *x = X.data_ptr<float>(), *h = Hn.data_ptr<float>(), *a = A.data_ptr<float>(),
        *o = O.data_ptr<float>();
  const float* qkv = QKV.data_ptr<float>();
  const float inv_sqrt = 1.0f / std::sqrt(static_cast<float>(hd));

  for (const auto& blk_any : *blocks_) {
    auto& blk = *blk_any->as<DiTBlock>();
    const auto mod_t = blk.modulation(c).contiguous();  // [U, 6d]: shift1 scale1 gate1 shift2 ...
    const float* mod = mod_t.data_ptr<float>();
    const int64_t ld = 6 * d;
    const auto w = blk.weights();
    // Attention: h = modulate(LN(x), shift1, scale1); qkv = h Wqkv^T + b (one product).
    norm_modulate(x, h, 0, N2, d, B, group, mod, ld, 0);
    linear_into(QKV, Hn, w.qkv_w, w.qkv_b);
    // Two tokens per row: token i attends to j in {0, 1} with weights softmax(s_i0, s_i1), i.e.
    // a_i0 = sigmoid(s_i0 - s_i1), a_i1 = 1 - a_i0, per head.
    {
      for (int64_t n = 0; n < B; ++n) {
        const float* row[2] = {qkv + n * 3 * d, qkv + (B + n) * 3 * d};
        float* out[2] = {a + n * d, a + (B + n) * d};
        for (int64_t hh = 0; hh < H; ++hh) {
          const int64_t off = hh * hd;
          const float* k0 = row[0] + d + off;
          const float* k1 = row[1] + d + off;
          const float* v0 = row[0] + 2 * d + off;
          const float* v1 = row[1] + 2 * d + off;
          for (int i = 0; i < 2; ++i) {
            const float* q = row[i] + off;
            float s0 = 0, s1 = 0;
            for (int64_t e = 0; e < hd; ++e) {
              s0 += q[e] * k0[e];
              s1 += q[e] * k1[e];
            }
            const float a0 = 1.0f / (1.0f + std::exp((s1 - s0) * inv_sqrt)), a1 = 1.0f - a0;
            float* dst = out[i] + off;
            for (int64_t e = 0; e < hd; ++e) dst[e] = a0 * v0[e] + a1 * v1[e];
          }
        }
      }
    }
    linear_into(O, A, w.proj_w, w.proj_b);
    // x += gate1 · attention; then the MLP's input h = modulate(LN(x), shift2, scale2).
    gated_add(x, o, 0, N2, d, B, group, mod, ld, 2 * d);
    norm_modulate(x, h, 0, N2, d, B, group, mod, ld, 3 * d);
    linear_into(Fh, Hn, w.fc1_w, w.fc1_b);
    // The exact (erf) GELU in place with ATen's vectorised kernel: a scalar std::erf loop cost
    // more than every matrix product of the block. (LibTorch 1.13's bug is in this kernel's
    // backward, which inference never runs.)
    at::gelu_(Fh);
    linear_into(O, Fh, w.fc2_w, w.fc2_b);
    gated_add(x, o, 0, N2, d, B, group, mod, ld, 5 * d);
  }
  // Final layer: modulate(LN(x), shift, scale) Wout^T + b; token 0 gives v, token 1 gives w.
  const auto fm_t = final_ada_->forward(c).contiguous();  // [U, 2d]
  const float* fm = fm_t.data_ptr<float>();
  norm_modulate(x, h, 0, N2, d, B, group, fm, 2 * d, 0);
  const auto out =
      at::addmm(out_->bias.detach(), Hn, out_->weight.detach().t());  // [2B, 3], its own storage
  return {out.narrow(0, 0, B), out.narrow(0, B, B)};
}

}  // namespace hgf::model
