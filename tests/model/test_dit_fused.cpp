// The fused inference path of the DiT (issue #18) against the autograd modules training uses, a
// second implementation of the same function: random weights (adaLN-Zero broken, so every
// block and the output layer matter), random poses, times, conditions, for DiT shapes across
// what the config allows (width, heads, depth, MLP ratio, with and without γ̂), one condition
// per row or shared by groups, CFG's dropped rows, and a workspace reused across calls of
// growing and shrinking size. Agreement: <= 1e-5 relative to the field's magnitude at a trained
// network's weight scale; at a harsh scale, where float32 itself errs by more, as accurate as the
// modules against a float64 evaluation.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <tuple>

#include "geometry/so3.hpp"
#include "model/networks.hpp"
#include "model/networks_fused.hpp"

namespace hgf {
namespace {

struct Case {
  int64_t dim, heads, depth, mlp_ratio;
  bool gamma;
};

// Weights of a trained network's scale: each weight matrix N(0, 1 / fan_in) (variance kept from
// layer to layer), biases and embeddings N(0, 0.1) -- or, `harsh`, every parameter N(0, 0.3),
// where activations grow block after block and float32 itself loses digits.
model::DiT random_dit(const Case& c, int64_t cond_dim, bool harsh) {
  model::DiTOptions o;
  o.dim = c.dim;
  o.heads = c.heads;
  o.depth = c.depth;
  o.mlp_ratio = c.mlp_ratio;
  o.cond_dim = cond_dim;
  o.use_gamma = c.gamma;
  torch::manual_seed(static_cast<uint64_t>(c.dim * 7 + c.heads * 3 + c.depth));
  model::DiT dit(o);
  torch::NoGradGuard g;
  for (auto& p : dit->parameters()) {
    if (harsh)
      p.normal_(0, 0.3);
    else if (p.dim() == 2 && p.size(0) > 1)
      p.normal_(0, 1.0 / std::sqrt(static_cast<double>(p.size(1))));
    else
      p.normal_(0, 0.1);
  }
  dit->eval();
  return dit;
}

double rel_diff(const torch::Tensor& a, const torch::Tensor& ref) {
  return (a.to(torch::kDouble) - ref.to(torch::kDouble)).abs().max().item<double>() /
         (1.0 + ref.abs().max().item<double>());
}

// Two float32 implementations, and the truth: the modules in float64.
TEST(DiTFused, MatchesTheModulesForEveryShape) {
  const std::vector<Case> cases = {
      {32, 4, 2, 4, true},   // tests' tiny model
      {48, 3, 1, 2, false},  // odd head width, hand-only (no γ̂)
      {64, 1, 3, 4, true},   // one head
      {128, 4, 4, 4, true},  // the bundled small model
      {96, 6, 2, 1, false},  // MLP ratio 1
      {384, 6, 8, 4, true},  // the base (GPU) model
  };
  const int64_t D = 40;
  auto f64 = [](const torch::Tensor& x) { return x.defined() ? x.to(torch::kDouble) : x; };
  for (const bool harsh : {false, true}) {
    for (const auto& c : cases) {
      auto dit = random_dit(c, D, harsh);
      auto truth_dit = random_dit(c, D, harsh);
      truth_dit->to(torch::kDouble);
      model::DiTWorkspace ws;
      torch::NoGradGuard g;
      // B rows with `group` rows per condition, some conditions dropped (CFG's null rows).
      for (const auto& [B, group] :
           {std::pair<int64_t, int64_t>{12, 4}, {5, 1}, {64, 16}, {3, 3}}) {
        const int64_t U = B / group;
        const auto p = torch::randn({B, 3});
        const auto R = so3::exp(torch::randn({B, 3}));
        const auto t = torch::rand({U});
        const auto y = torch::randn({U, D});
        const auto gamma = c.gamma ? torch::randn({U, D}) : torch::Tensor();
        const auto drop = torch::rand({U}) < 0.5;
        for (const auto& dr : {torch::Tensor(), drop}) {
          const auto ref = dit->forward(p, R, t, y, gamma, dr, group);
          const auto fused = dit->forward_fused(p, R, t, y, gamma, dr, group, ws);
          const auto truth =
              truth_dit->forward(f64(p), f64(R), f64(t), f64(y), f64(gamma), dr, group);
          ASSERT_EQ(fused.v.sizes(), ref.v.sizes());
          ASSERT_EQ(fused.w.sizes(), ref.w.sizes());
          EXPECT_GT(ref.v.abs().max().item<double>(), 1e-3);  // not trivially 0
          const std::string what = std::to_string(c.dim) + "/" + std::to_string(c.heads) + "/" +
                                   std::to_string(c.depth) + " B " + std::to_string(B) +
                                   (harsh ? " harsh" : "");
          for (const auto& [name, a, b, tr] : {std::tuple{"v", fused.v, ref.v, truth.v},
                                               std::tuple{"w", fused.w, ref.w, truth.w}}) {
            if (!harsh) {
              // The bound: the same velocities to 1e-5 relative.
              EXPECT_LT(rel_diff(a, b), 1e-5) << name << " " << what;
            }
            // Always: the fused path is as accurate as the modules against float64 (with
            // N(0, 0.3) weights float32 itself errs by up to ~2e-4 here, both paths alike).
            EXPECT_LT(rel_diff(a, tr), std::max(1e-5, 1.5 * rel_diff(b, tr)))
                << name << " " << what;
          }
        }
      }
    }
  }
}

// forward_fused splits a pass's rows into one chunk per thread (networks_fused.cpp). Rows are
// independent, so every thread count gives the one-thread result, chunk edges falling inside a
// condition's group or not, and each agrees with the modules.
TEST(DiTFused, SplittingTheRowsOverThreadsChangesNothing) {
  const int restore = at::get_num_threads();
  const int64_t D = 24;
  auto dit = random_dit({128, 4, 2, 4, true}, D, false);
  torch::NoGradGuard g;
  for (const auto& [B, group] :
       {std::pair<int64_t, int64_t>{99, 3}, {100, 100}, {257, 1}, {64, 16}, {130, 5}}) {
    const int64_t U = B / group;
    const auto p = torch::randn({B, 3});
    const auto R = so3::exp(torch::randn({B, 3}));
    const auto t = torch::rand({U}), y = torch::randn({U, D}), gamma = torch::randn({U, D});
    const auto drop = torch::rand({U}) < 0.3;
    const auto ref = dit->forward(p, R, t, y, gamma, drop, group);
    at::set_num_threads(1);
    model::DiTWorkspace ws1;
    const auto one = dit->forward_fused(p, R, t, y, gamma, drop, group, ws1);
    for (const int threads : {2, 3, 4}) {
      at::set_num_threads(threads);
      // The split must really happen (a build without OpenMP runs one chunk: nothing to test).
      if (model::fused_row_chunks(B) == 1) {
        at::set_num_threads(restore);
        GTEST_SKIP() << "forward_fused does not split rows in this build (no OpenMP)";
      }
      EXPECT_EQ(model::fused_row_chunks(B),
                std::min<int64_t>(threads, B / model::kFusedMinChunkRows));
      model::DiTWorkspace ws;
      for (int call = 0; call < 2; ++call) {  // the second reuses every thread's buffers
        const auto many = dit->forward_fused(p, R, t, y, gamma, drop, group, ws);
        const std::string what = "B " + std::to_string(B) + " group " + std::to_string(group) +
                                 " threads " + std::to_string(threads);
        EXPECT_LT(rel_diff(many.v, one.v), 1e-6) << what;
        EXPECT_LT(rel_diff(many.w, one.w), 1e-6) << what;
        EXPECT_LT(rel_diff(many.v, ref.v), 1e-5) << what;
        EXPECT_LT(rel_diff(many.w, ref.w), 1e-5) << what;
      }
      // The workers run under the caller's autograd state (no grad here): an input that
      // requires grad must not make their out= products fail.
      const auto pg = p.clone().requires_grad_();
      model::DiTWorkspace wsg;
      const auto with_grad = dit->forward_fused(pg, R, t, y, gamma, drop, group, wsg);
      EXPECT_LT(rel_diff(with_grad.v, one.v), 1e-6);
    }
  }
  at::set_num_threads(restore);
}

TEST(DiTFused, ResultsDoNotAliasTheWorkspace) {
  auto dit = random_dit({32, 4, 2, 4, true}, 16, true);
  model::DiTWorkspace ws;
  torch::NoGradGuard g;
  const auto p = torch::randn({6, 3});
  const auto R = so3::exp(torch::randn({6, 3}));
  const auto t = torch::rand({2}), y = torch::randn({2, 16}), gamma = torch::randn({2, 16});
  const auto first = dit->forward_fused(p, R, t, y, gamma, {}, 3, ws);
  const auto v = first.v.clone();
  // A second call reuses (and overwrites) every buffer; the first result must stay intact.
  dit->forward_fused(torch::randn({6, 3}), R, t, y, gamma, {}, 3, ws);
  EXPECT_TRUE(torch::equal(first.v, v));
}

// What the workspace keeps between passes is never stale: a condition changed in place, a
// weight changed in place (an optimiser step), and the same under c10::InferenceMode, whose
// tensors track no version (the cache then recomputes every pass) -- each time the fused pass
// equals the modules' on the new values.
TEST(DiTFused, TheWorkspaceCacheFollowsChangedConditionsAndWeights) {
  auto dit = random_dit({32, 4, 2, 4, true}, 16, false);
  const auto p = torch::randn({6, 3});
  const auto R = so3::exp(torch::randn({6, 3}));
  const auto t = torch::rand({2});
  const auto check = [&](model::DiTWorkspace& ws, const torch::Tensor& y, const torch::Tensor& g,
                         const char* what) {
    const auto ref = dit->forward(p, R, t, y, g, {}, 3);
    const auto got = dit->forward_fused(p, R, t, y, g, {}, 3, ws);
    EXPECT_LT(rel_diff(got.v, ref.v), 1e-5) << what;
    EXPECT_LT(rel_diff(got.w, ref.w), 1e-5) << what;
  };
  {
    torch::NoGradGuard ng;
    model::DiTWorkspace ws;
    auto y = torch::randn({2, 16}), g = torch::randn({2, 16});
    check(ws, y, g, "first pass");
    y.mul_(-2);
    check(ws, y, g, "y changed in place");
    dit->parameters().front().add_(0.5);
    check(ws, y, g, "a weight changed in place");
    check(ws, y, g.clone(), "another gamma tensor");
  }
  {
    c10::InferenceMode im;
    model::DiTWorkspace ws;
    auto y = torch::randn({2, 16}), g = torch::randn({2, 16});
    ASSERT_TRUE(y.is_inference());
    check(ws, y, g, "inference mode, first pass");
    y.mul_(3);
    check(ws, y, g, "inference mode, y changed in place");
  }
}

TEST(DiTFused, OtherDtypesTakeTheModules) {
  auto dit = random_dit({32, 4, 1, 4, false}, 16, true);
  dit->to(torch::kDouble);
  model::DiTWorkspace ws;
  torch::NoGradGuard g;
  const auto opts = torch::TensorOptions().dtype(torch::kDouble);
  const auto p = torch::randn({4, 3}, opts);
  const auto R = so3::exp(torch::randn({4, 3}, opts));
  const auto t = torch::rand({4}, opts), y = torch::randn({4, 16}, opts);
  const auto ref = dit->forward(p, R, t, y, {}, {}, 1);
  const auto fused = dit->forward_fused(p, R, t, y, {}, {}, 1, ws);
  EXPECT_TRUE(torch::equal(fused.v, ref.v));
  EXPECT_FALSE(ws.x.defined());  // the fused buffers were never touched
}

}  // namespace
}  // namespace hgf
