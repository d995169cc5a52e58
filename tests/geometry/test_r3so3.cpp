// The decoupled R³ × SO(3) operations of the paper's flow matching (Eq. 6-7).
#include "geometry/r3so3.hpp"

#include "geometry/so3.hpp"
#include "support/helpers.hpp"

namespace hgf::test {
namespace {

using r3so3::Pose;
using r3so3::TranslationFrame;

Pose random_pose(int64_t n, uint64_t seed) {
  auto gen = at::make_generator<at::CPUGeneratorImpl>(seed);
  const auto o = at::TensorOptions().dtype(at::kDouble);
  return {at::randn({n, 3}, gen, o), so3::random({n}, o, gen)};
}

TEST(R3So3, RminusInvertsRplusInBothFrames) {
  const auto g0 = random_pose(20, 1), g1 = random_pose(20, 2);
  for (auto f : {TranslationFrame::Parent, TranslationFrame::Body}) {
    const auto d = r3so3::rminus(g1, g0, f);
    const auto g = r3so3::rplus(g0, d, f);
    HGF_EXPECT_CLOSE(g.p, g1.p, 1e-12);
    HGF_EXPECT_CLOSE(g.R, g1.R, 1e-12);
  }
  // Paper Eq. (6): Δp = R0ᵀ (p1 - p0) in the body frame of g0.
  const auto body = r3so3::rminus(g1, g0, TranslationFrame::Body);
  HGF_EXPECT_CLOSE(body.v, so3::act(g0.R.transpose(-1, -2), g1.p - g0.p), 1e-14);
}

TEST(R3So3, InterpolationHitsEndpointsWithConstantBodyVelocity) {
  const auto g0 = random_pose(10, 3), g1 = random_pose(10, 4);
  const auto o = g0.p.options();
  const auto a = r3so3::interpolate(g0, g1, at::zeros({10}, o));
  const auto b = r3so3::interpolate(g0, g1, at::ones({10}, o));
  HGF_EXPECT_CLOSE(a.R, g0.R, 1e-12);
  HGF_EXPECT_CLOSE(b.R, g1.R, 1e-12);
  HGF_EXPECT_CLOSE(b.p, g1.p, 1e-12);
  // Finite-difference body velocity R_tᵀ dR/dt equals ω = Log(R0ᵀ R1) at every t.
  const auto w = so3::rminus(g1.R, g0.R);
  for (double t : {0.1, 0.5, 0.9}) {
    const double h = 1e-6;
    const auto gp = r3so3::interpolate(g0, g1, at::full({10}, t + h, o));
    const auto gm = r3so3::interpolate(g0, g1, at::full({10}, t - h, o));
    const auto gt = r3so3::interpolate(g0, g1, at::full({10}, t, o));
    const auto dR = (gp.R - gm.R) / (2 * h);
    const auto body = so3::vee(at::matmul(gt.R.transpose(-1, -2), dR));
    HGF_EXPECT_CLOSE(body, w, 1e-7);
    HGF_EXPECT_CLOSE((gp.p - gm.p) / (2 * h), g1.p - g0.p, 1e-7);
  }
}

TEST(R3So3, DistanceIsAMetricWithKnownValues) {
  const auto g0 = random_pose(30, 5), g1 = random_pose(30, 6), g2 = random_pose(30, 7);
  const auto d01 = r3so3::distance(g0, g1), d10 = r3so3::distance(g1, g0);
  HGF_EXPECT_CLOSE(d01, d10, 1e-12);
  HGF_EXPECT_CLOSE(r3so3::distance(g0, g0), at::zeros({30}, at::kDouble), 1e-12);
  const auto d12 = r3so3::distance(g1, g2), d02 = r3so3::distance(g0, g2);
  EXPECT_TRUE((d02 <= d01 + d12 + 1e-12).all().item<bool>());
  // 0.3 rad about z plus 0.4 m along x: sqrt(0.3² w² + 0.4²).
  const auto o = at::TensorOptions().dtype(at::kDouble);
  const Pose a{at::zeros({3}, o), so3::identity({}, o)};
  const Pose b{at::tensor({0.4, 0.0, 0.0}, o), so3::exp(at::tensor({0.0, 0.0, 0.3}, o))};
  EXPECT_NEAR(r3so3::distance(a, b).item<double>(), 0.5, 1e-14);
  EXPECT_NEAR(r3so3::distance(a, b, 2.0).item<double>(), std::sqrt(0.36 + 0.16), 1e-14);
  EXPECT_NEAR(r3so3::rotation_distance(a, b).item<double>(), 0.3, 1e-14);
  EXPECT_NEAR(r3so3::translation_distance(a, b).item<double>(), 0.4, 1e-14);
}

TEST(R3So3, DistanceGradient) {
  const auto g0 = random_pose(5, 8);
  auto gen = at::make_generator<at::CPUGeneratorImpl>(12);
  const auto x = at::randn({5, 6}, gen, at::kDouble);
  expect_grad_matches_fd(
      [&](const at::Tensor& v) {
        return r3so3::distance(g0, Pose{v.narrow(-1, 0, 3), so3::exp(v.narrow(-1, 3, 3))});
      },
      x);
  // At coincident poses the gradient is finite (zero by symmetry of the cone).
  auto v = at::zeros({2, 6}, at::kDouble).requires_grad_(true);
  const Pose a{at::zeros({2, 3}, at::kDouble), so3::identity({2}, v.options())};
  const auto d = r3so3::distance(a, Pose{v.narrow(-1, 0, 3), so3::exp(v.narrow(-1, 3, 3))}).sum();
  const auto g = torch::autograd::grad({d}, {v})[0];
  EXPECT_TRUE(at::isfinite(g).all().item<bool>());
}

TEST(R3So3, MatrixRoundTrip) {
  const auto g = random_pose(4, 9);
  const auto back = r3so3::from_matrix(r3so3::to_matrix(g));
  HGF_EXPECT_CLOSE(back.p, g.p, 0);
  HGF_EXPECT_CLOSE(back.R, g.R, 0);
}

}  // namespace
}  // namespace hgf::test
