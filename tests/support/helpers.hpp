// Shared test helpers: the rotation states every property test runs over, tolerance-aware
// comparisons, and central finite differences (the independent reference for derivatives).
#pragma once

#include <ATen/ATen.h>
#include <gtest/gtest.h>
#include <torch/csrc/autograd/autograd.h>

#include <functional>
#include <numbers>
#include <string>

namespace hgf::test {

inline constexpr double kPi = std::numbers::pi;

enum class State { Identity, NearIdentity, Random, NearPi };

inline std::string state_name(State s) {
  switch (s) {
    case State::Identity:
      return "identity";
    case State::NearIdentity:
      return "near_identity";
    case State::Random:
      return "random";
    case State::NearPi:
      return "near_pi";
  }
  return "?";
}

inline std::string dtype_name(at::ScalarType t) {
  return t == at::kDouble ? "f64" : "f32";
}

// Angle just below π used for the near-π state: as close as the dtype resolves reliably.
inline double near_pi_angle(at::ScalarType t) {
  return t == at::kDouble ? kPi - 1e-6 : kPi - 1e-3;
}

// n rotation vectors of the given kind (fixed seed per kind, so failures reproduce).
inline at::Tensor rotvecs(State s, at::ScalarType dtype, int64_t n = 32, double near_pi = -1) {
  auto gen = at::make_generator<at::CPUGeneratorImpl>(1234 + static_cast<int>(s));
  const auto opts = at::TensorOptions().dtype(at::kDouble);
  auto axis = at::randn({n, 3}, gen, opts);
  axis = axis / axis.norm(2, -1, true);
  at::Tensor angle;
  switch (s) {
    case State::Identity:
      angle = at::zeros({n, 1}, opts);
      break;
    case State::NearIdentity:
      angle = at::full({n, 1}, 1e-8, opts);
      break;
    case State::Random:
      angle = at::rand({n, 1}, gen, opts) * (kPi - 0.1);
      break;
    case State::NearPi:
      angle = at::full({n, 1}, near_pi > 0 ? near_pi : near_pi_angle(dtype), opts);
      break;
  }
  return (axis * angle).to(dtype);
}

inline double max_abs_diff(const at::Tensor& a, const at::Tensor& b) {
  return (a.to(at::kDouble) - b.to(at::kDouble)).abs().max().item<double>();
}

#define HGF_EXPECT_CLOSE(a, b, tol) \
  EXPECT_LE(::hgf::test::max_abs_diff((a), (b)), (tol)) << #a " vs " #b

// Central differences of a vector function f: R^n -> R^m at x (1-D tensors), [m, n].
inline at::Tensor fd_jacobian(const std::function<at::Tensor(const at::Tensor&)>& f,
                              const at::Tensor& x, double h) {
  const int64_t n = x.numel();
  std::vector<at::Tensor> cols;
  for (int64_t i = 0; i < n; ++i) {
    auto e = at::zeros_like(x);
    e.view(-1)[i] = h;
    cols.push_back(((f(x + e) - f(x - e)) / (2 * h)).reshape({-1}));
  }
  return at::stack(cols, -1);
}

// Autograd gradient of the scalar s(x) = Σ w ⊙ f(x) vs central differences, float64.
inline void expect_grad_matches_fd(const std::function<at::Tensor(const at::Tensor&)>& f,
                                   const at::Tensor& x0, double h = 1e-6, double tol = 1e-7) {
  auto x = x0.to(at::kDouble).detach().clone().requires_grad_(true);
  auto gen = at::make_generator<at::CPUGeneratorImpl>(99);
  const auto y0 = f(x);
  const auto w = at::randn(y0.sizes(), gen, y0.options().requires_grad(false));
  const auto s = (y0 * w).sum();
  const auto g = torch::autograd::grad({s}, {x})[0];
  ASSERT_TRUE(at::isfinite(g).all().item<bool>()) << "autograd gradient is not finite";
  const auto scalar = [&](const at::Tensor& xx) { return (f(xx) * w).sum().reshape({1}); };
  const auto fd = fd_jacobian(scalar, x.detach(), h).reshape(g.sizes());
  EXPECT_LE(max_abs_diff(g, fd), tol * std::max(1.0, fd.abs().max().item<double>()));
}

}  // namespace hgf::test
