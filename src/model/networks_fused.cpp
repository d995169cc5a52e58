// DiTImpl::forward_fused: the DiT of networks.cpp for inference, with the elementwise work fused
// into a few loops around the matrix products (issue #18). Layout: the 2B tokens of B rows are
// stored token-major, X = [translation tokens of rows 0..B-1; rotation tokens of rows 0..B-1]
// ([2B, d], row-major), so a linear layer is one product over all tokens and token k of row n
// is X[k B + n]. Row n uses condition row n / group.
//
// Threads: the rows are split into one contiguous chunk per thread, and each thread runs every
// block on its chunk (its own buffers, single-threaded products), so the threads meet once per
// pass instead of once per product, and the elementwise loops run in parallel too. The split
// is an OpenMP region: this file is compiled with -fopenmp and without the shared precompiled
// header (src/CMakeLists.txt), because ATen's at::parallel_for is an inline template that runs
// serially in a translation unit built without OpenMP. Inside the region OpenBLAS's OpenMP
// build runs each product on its calling thread. Rows are independent, so the result does not
// depend on the split (tests/model/test_dit_fused.cpp checks 1 against several threads).
#ifdef _OPENMP
#include <omp.h>
#endif
#include <ATen/ThreadLocalState.h>
#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <exception>

#include "core/error.hpp"
#include "model/networks.hpp"
#include "model/networks_fused.hpp"

// Vectorised sums (OpenMP's simd construct; without OpenMP, plain loops).
#ifdef _OPENMP
#define HGF_PRAGMA(x) _Pragma(#x)
#define HGF_SIMD_REDUCE(v) HGF_PRAGMA(omp simd reduction(+ : v))
#define HGF_SIMD_REDUCE2(a, b) HGF_PRAGMA(omp simd reduction(+ : a, b))
#else
#define HGF_SIMD_REDUCE(v)
#define HGF_SIMD_REDUCE2(a, b)
#endif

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

// The condition row of token r of a chunk of Bc rows whose first row is n0 (token-major: token k
// of the chunk's row j is r = k Bc + j).
inline int64_t condition_row(int64_t r, int64_t Bc, int64_t n0, int64_t group) {
  return (n0 + r % Bc) / group;
}

// Tokens [0, 2Bc) of a chunk: out = LN(X) (1 + scale_u) + shift_u, LayerNorm without affine
// (eps 1e-6, as the modules), shift/scale of the token's condition u read from `mod` [U, ld] at
// column offsets shift_off and shift_off + d.
void norm_modulate(const float* X, float* out, int64_t d, int64_t Bc, int64_t n0, int64_t group,
                   const float* mod, int64_t ld, int64_t shift_off) {
  for (int64_t r = 0; r < 2 * Bc; ++r) {
    const float* x = X + r * d;
    // The reductions in double (as before), vectorised: `omp simd` lets the compiler reorder
    // the sums, which a plain loop must not do without -ffast-math.
    double mean = 0, sq = 0;
    HGF_SIMD_REDUCE(mean)
    for (int64_t i = 0; i < d; ++i) mean += x[i];
    mean /= static_cast<double>(d);
    HGF_SIMD_REDUCE(sq)
    for (int64_t i = 0; i < d; ++i) sq += (x[i] - mean) * (x[i] - mean);
    const auto rstd = static_cast<float>(1.0 / std::sqrt(sq / static_cast<double>(d) + 1e-6));
    const auto m = static_cast<float>(mean);
    const float* shift = mod + condition_row(r, Bc, n0, group) * ld + shift_off;
    const float* scale = shift + d;
    float* o = out + r * d;
    for (int64_t i = 0; i < d; ++i) o[i] = (x[i] - m) * rstd * (1 + scale[i]) + shift[i];
  }
}

// Tokens [0, 2Bc): X += gate_u * Y (the gated residual of adaLN-Zero).
void gated_add(float* X, const float* Y, int64_t d, int64_t Bc, int64_t n0, int64_t group,
               const float* mod, int64_t ld, int64_t gate_off) {
  for (int64_t r = 0; r < 2 * Bc; ++r) {
    const float* g = mod + condition_row(r, Bc, n0, group) * ld + gate_off;
    float* x = X + r * d;
    const float* y = Y + r * d;
    for (int64_t i = 0; i < d; ++i) x[i] += g[i] * y[i];
  }
}

// Two tokens per row: token i attends to j in {0, 1} with weights softmax(s_i0, s_i1), i.e.
// a_i0 = sigmoid(s_i0 - s_i1), a_i1 = 1 - a_i0, per head. qkv [2Bc, 3d], a [2Bc, d].
void two_token_attention(const float* qkv, float* a, int64_t Bc, int64_t d, int64_t H) {
  const int64_t hd = d / H;
  const float inv_sqrt = 1.0f / std::sqrt(static_cast<float>(hd));
  for (int64_t n = 0; n < Bc; ++n) {
    const float* row[2] = {qkv + n * 3 * d, qkv + (Bc + n) * 3 * d};
    float* out[2] = {a + n * d, a + (Bc + n) * d};
    for (int64_t hh = 0; hh < H; ++hh) {
      const int64_t off = hh * hd;
      const float* k0 = row[0] + d + off;
      const float* k1 = row[1] + d + off;
      const float* v0 = row[0] + 2 * d + off;
      const float* v1 = row[1] + 2 * d + off;
      for (int i = 0; i < 2; ++i) {
        const float* q = row[i] + off;
        float s0 = 0, s1 = 0;
        HGF_SIMD_REDUCE2(s0, s1)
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

// What every chunk reads: the weights (detached) and each block's modulation of the U
// conditions, computed once per pass before the chunks split. `mods` holds, for each condition
// row, every block's (shift1 scale1 gate1 shift2 scale2 gate2) and then the final (shift,
// scale): block b's at column b 6d, the final one at depth 6d, `mod_ld` columns per row.
struct FusedPass {
  int64_t d, H, F, group, mod_ld;
  torch::Tensor in_p_w, in_p_b, in_r_w, in_r_b, out_w, out_b;  // input biases include type_emb
  std::vector<DiTBlockImpl::Weights> blocks;
  torch::Tensor mods;  // [U, mod_ld]
};

}  // namespace

struct FusedCache {
  // The weights: FusedPass without `mods`, and every adaLN projection stacked (they all read
  // SiLU(c)), so one product gives all modulations of a pass.
  FusedPass pass;
  torch::Tensor ada_w, ada_b;  // [depth 6d + 2d, d], [depth 6d + 2d]
  // What the cached values were computed from, with the version counters they had then. The
  // tensors themselves are held, so none can be freed and another take its place unnoticed.
  // Tensors made under c10::InferenceMode track no version (asking throws): with one of them
  // among the sources nothing is reused, and the value is recomputed every pass.
  // The storage is compared too: Module::to() and cross-device loads swap it in (set_data)
  // without a version bump. Writes through .data() or raw pointers are not seen.
  struct Seen {
    std::vector<torch::Tensor> tensors;
    std::vector<uint32_t> versions;
    std::vector<const void*> storage;
    bool trackable = false;
    bool same(const std::vector<torch::Tensor>& now) const {
      if (!trackable || now.size() != tensors.size()) return false;
      for (size_t i = 0; i < now.size(); ++i) {
        if (now[i].defined() != tensors[i].defined()) return false;
        if (!now[i].defined()) continue;
        if (!tensors[i].is_same(now[i]) || versions[i] != now[i]._version() ||
            storage[i] != now[i].data_ptr())
          return false;
      }
      return true;
    }
    void take(const std::vector<torch::Tensor>& now) {
      tensors = now;
      versions.clear();
      trackable = true;
      for (const auto& x : now) trackable = trackable && !(x.defined() && x.is_inference());
      storage.clear();
      for (const auto& x : now) {
        versions.push_back(trackable && x.defined() ? x._version() : 0);
        storage.push_back(x.defined() ? x.data_ptr() : nullptr);
      }
    }
    // The held tensors' versions are still those taken.
    bool unchanged() const {
      if (!trackable || tensors.empty()) return false;
      for (size_t i = 0; i < tensors.size(); ++i)
        if (tensors[i].defined() &&
            (versions[i] != tensors[i]._version() || storage[i] != tensors[i].data_ptr()))
          return false;
      return true;
    }
  };
  const void* owner = nullptr;  // the DiT whose weights these are (a workspace may change hands)
  Seen params;                  // the DiT's parameters, for `pass`, `ada_w`, `ada_b`
  // True while the held parameters are unchanged (in-place updates, load_state_dict's copies
  // and optimiser steps bump their version counters). Cheaper than collecting parameters()
  // each pass, which walks the module tree.
  bool params_unchanged() const { return params.unchanged(); }
  // The condition's t-independent terms Proj(y) and Proj(γ̂) (dropped rows mixed with the null
  // condition), for the y, γ̂ and drop in `inputs`.
  DiTImpl::ConditionTerms terms;
  Seen inputs;
};

namespace {

// Rows [n0, n0 + Bc) of the pass: p [Bc, 3], R [Bc, 9]; writes v and w [Bc, 3] (row-major
// views of the pass's outputs). Uses only this thread's buffers `ws`.
void run_chunk(const FusedPass& P, const torch::Tensor& p, const torch::Tensor& R, int64_t n0,
               DiTWorkspace& ws, torch::Tensor v, torch::Tensor w) {
  const int64_t Bc = p.size(0), d = P.d, N2 = 2 * Bc;
  // Tokens: X[k Bc + j] = in_k(row j) + type_emb[k].
  auto X = grow(ws.x, N2, d);
  {
    auto Xp = X.narrow(0, 0, Bc), Xr = X.narrow(0, Bc, Bc);
    linear_into(Xp, p, P.in_p_w, P.in_p_b);
    linear_into(Xr, R, P.in_r_w, P.in_r_b);
  }
  auto Hn = grow(ws.h, N2, d), QKV = grow(ws.qkv, N2, 3 * d), A = grow(ws.att, N2, d),
       O = grow(ws.out, N2, d), Fh = grow(ws.hidden, N2, P.F);
  float *x = X.data_ptr<float>(), *h = Hn.data_ptr<float>(), *a = A.data_ptr<float>(),
        *o = O.data_ptr<float>();
  const int64_t ld = P.mod_ld;
  const float* mods = P.mods.data_ptr<float>();
  for (size_t b = 0; b < P.blocks.size(); ++b) {
    const auto& wb = P.blocks[b];
    const float* mod = mods + static_cast<int64_t>(b) * 6 * d;
    // Attention: h = modulate(LN(x), shift1, scale1); qkv = h Wqkv^T + b (one product).
    norm_modulate(x, h, d, Bc, n0, P.group, mod, ld, 0);
    linear_into(QKV, Hn, wb.qkv_w, wb.qkv_b);
    two_token_attention(QKV.data_ptr<float>(), a, Bc, d, P.H);
    linear_into(O, A, wb.proj_w, wb.proj_b);
    // x += gate1 · attention; then the MLP's input h = modulate(LN(x), shift2, scale2).
    gated_add(x, o, d, Bc, n0, P.group, mod, ld, 2 * d);
    norm_modulate(x, h, d, Bc, n0, P.group, mod, ld, 3 * d);
    linear_into(Fh, Hn, wb.fc1_w, wb.fc1_b);
    // The exact (erf) GELU in place with ATen's vectorised kernel: a scalar std::erf loop cost
    // more than every matrix product of the block. (LibTorch 1.13's bug is in this kernel's
    // backward, which inference never runs.)
    at::gelu_(Fh);
    linear_into(O, Fh, wb.fc2_w, wb.fc2_b);
    gated_add(x, o, d, Bc, n0, P.group, mod, ld, 5 * d);
  }
  // Final layer: modulate(LN(x), shift, scale) Wout^T + b; token 0 gives v, token 1 gives w.
  norm_modulate(x, h, d, Bc, n0, P.group, mods, ld, static_cast<int64_t>(P.blocks.size()) * 6 * d);
  linear_into(v, Hn.narrow(0, 0, Bc), P.out_w, P.out_b);
  linear_into(w, Hn.narrow(0, Bc, Bc), P.out_w, P.out_b);
}

// Buffers of the chunks after the first (which uses the caller's): one set per OpenMP thread,
// kept for the thread's life so a sampling loop allocates them once.
DiTWorkspace& thread_workspace() {
  static thread_local DiTWorkspace ws;
  return ws;
}

}  // namespace

int64_t fused_row_chunks(int64_t rows) {
#ifdef _OPENMP
  if (omp_in_parallel()) return 1;
  return std::max<int64_t>(1, std::min<int64_t>(at::get_num_threads(), rows / kFusedMinChunkRows));
#else
  (void)rows;
  return 1;
#endif
}

r3so3::Tangent DiTImpl::forward_fused(const torch::Tensor& p, const torch::Tensor& R,
                                      const torch::Tensor& t, const torch::Tensor& y,
                                      const torch::Tensor& gamma, const torch::Tensor& drop,
                                      int64_t group, DiTWorkspace& ws) {
  if (!p.device().is_cpu() || p.scalar_type() != torch::kFloat ||
      type_emb_.scalar_type() != torch::kFloat || !type_emb_.device().is_cpu())
    return forward(p, R, t, y, gamma, drop, group);
  check_inputs(p, R, t, y, group);
  torch::NoGradGuard no_grad;
  const int64_t B = p.size(0);
  if (!ws.cache) ws.cache = std::make_shared<FusedCache>();
  auto& C = *ws.cache;
  if (C.owner != this || !C.params_unchanged()) {
    C.owner = this;
    const auto params = parameters();
    FusedPass& P = C.pass;
    P.d = opts_.dim;
    P.H = opts_.heads;
    P.F = opts_.mlp_ratio * opts_.dim;
    P.in_p_w = in_p_->weight.detach();
    P.in_p_b = in_p_->bias.detach() + type_emb_[0][0].detach();
    P.in_r_w = in_r_->weight.detach();
    P.in_r_b = in_r_->bias.detach() + type_emb_[0][1].detach();
    P.out_w = out_->weight.detach();
    P.out_b = out_->bias.detach();
    P.blocks.clear();
    std::vector<torch::Tensor> ws_, bs_;
    for (const auto& blk_any : *blocks_) {
      auto& blk = *blk_any->as<DiTBlock>();
      auto wb = blk.weights();
      for (auto* t_ : {&wb.qkv_w, &wb.qkv_b, &wb.proj_w, &wb.proj_b, &wb.fc1_w, &wb.fc1_b,
                       &wb.fc2_w, &wb.fc2_b})
        *t_ = t_->detach();
      P.blocks.push_back(wb);
      const auto lin = blk.named_parameters(true);
      ws_.push_back(lin["ada.1.weight"].detach());
      bs_.push_back(lin["ada.1.bias"].detach());
    }
    const auto fin = final_ada_->named_parameters(true);
    ws_.push_back(fin["1.weight"].detach());
    bs_.push_back(fin["1.bias"].detach());
    C.ada_w = torch::cat(ws_, 0).contiguous();
    C.ada_b = torch::cat(bs_, 0).contiguous();
    P.mod_ld = C.ada_w.size(0);
    C.params.take(params);
    C.inputs = {};
  }
  // The condition c = (TimeEmbed(t) + Proj(y)) + Proj(γ̂) (condition()'s order of additions):
  // only the time term changes from one pass of a sampling loop to the next.
  const std::vector<torch::Tensor> inputs{y, gamma, drop};
  if (!C.inputs.same(inputs)) {
    C.terms = condition_terms(y, gamma, drop);
    C.inputs.take(inputs);
  }
  const auto c = condition_from(t, C.terms);
  FusedPass& P = C.pass;  // this workspace's own (one sampling loop, one thread)
  P.group = group;
  // Every block's adaLN projection and the final one in one product on SiLU(c); for a few
  // condition rows one matrix-vector product each (a matrix product with M = 1 packs the whole
  // 1.7 MB weight first, 3-4x slower).
  const auto sc = at::silu(c);
  const int64_t U = sc.size(0);
  if (U <= 4) {
    P.mods = torch::empty({U, P.mod_ld}, torch::kFloat);
    for (int64_t u = 0; u < U; ++u) {
      auto row = P.mods[u];
      at::addmv_out(row, C.ada_b, C.ada_w, sc[u]);
    }
  } else {
    P.mods = at::addmm(C.ada_b, sc, C.ada_w.t()).contiguous();
  }
  const auto pc = p.contiguous(), Rc = R.reshape({B, 9}).contiguous();
  auto v = torch::empty({B, 3}, torch::kFloat), w = torch::empty({B, 3}, torch::kFloat);
  const int64_t chunks = fused_row_chunks(B);
  if (chunks == 1) {
    run_chunk(P, pc, Rc, 0, ws, v, w);
    return {v, w};
  }
  std::exception_ptr failure;
  // The workers start with their own thread-local state: they get the caller's (grad mode,
  // inference mode, dispatch keys), as at::parallel_for's workers do.
  const at::ThreadLocalState caller_state;
#ifdef _OPENMP
#pragma omp parallel for num_threads(chunks) schedule(static, 1)
#endif
  for (int64_t k = 0; k < chunks; ++k) {
    const int64_t n0 = k * B / chunks, n1 = (k + 1) * B / chunks;
    try {
      const at::ThreadLocalStateGuard state(caller_state);
      run_chunk(P, pc.narrow(0, n0, n1 - n0), Rc.narrow(0, n0, n1 - n0), n0,
                k == 0 ? ws : thread_workspace(), v.narrow(0, n0, n1 - n0),
                w.narrow(0, n0, n1 - n0));
    } catch (...) {
#ifdef _OPENMP
#pragma omp critical(hgf_fused_failure)
#endif
      if (!failure) failure = std::current_exception();
    }
  }
  if (failure) std::rethrow_exception(failure);
  return {v, w};
}

}  // namespace hgf::model
