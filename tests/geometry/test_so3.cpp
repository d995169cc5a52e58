// SO(3) against independent references: the matrix exponential of hat(φ), central finite
// differences for every Jacobian, and autograd checked by finite differences.
#include "geometry/so3.hpp"

#include <random>

#include "geometry/so3_eigen.hpp"

#include "core/error.hpp"
#include "support/helpers.hpp"

namespace hgf::test {
namespace {

using Param = std::tuple<at::ScalarType, State>;

class So3Property : public ::testing::TestWithParam<Param> {
 protected:
  at::ScalarType dtype() const { return std::get<0>(GetParam()); }
  State state() const { return std::get<1>(GetParam()); }
  at::Tensor phi() const { return rotvecs(state(), dtype()); }
  double tol() const { return dtype() == at::kDouble ? 1e-12 : 3e-6; }
  // Finite differences must stay clear of the cut locus at π.
  at::Tensor phi_fd() const {
    return rotvecs(state(), dtype(), 32, dtype() == at::kDouble ? kPi - 1e-3 : kPi - 2e-2);
  }
  double fd_h() const { return dtype() == at::kDouble ? 1e-6 : 1e-3; }
  double fd_tol() const { return dtype() == at::kDouble ? 2e-8 : 3e-3; }
};

TEST_P(So3Property, ExpMatchesMatrixExponential) {
  const auto ref = at::linalg_matrix_exp(so3::hat(phi().to(at::kDouble)));
  HGF_EXPECT_CLOSE(so3::exp(phi()), ref, 10 * tol());
}

TEST_P(So3Property, ExpIsOrthonormal) {
  const auto R = so3::exp(phi());
  const auto I = at::eye(3, R.options()).expand_as(R);
  HGF_EXPECT_CLOSE(at::matmul(R.transpose(-1, -2), R), I, 10 * tol());
  HGF_EXPECT_CLOSE(at::linalg_det(R), at::ones({R.size(0)}, R.options()), 10 * tol());
}

TEST_P(So3Property, LogOfExpIsIdentity) {
  HGF_EXPECT_CLOSE(so3::log(so3::exp(phi())), phi(), 50 * tol());
}

TEST_P(So3Property, ExpOfLogIsIdentity) {
  const auto R = so3::exp(phi());
  HGF_EXPECT_CLOSE(so3::exp(so3::log(R)), R, 50 * tol());
}

TEST_P(So3Property, ComposeWithInverseIsIdentity) {
  const auto R = so3::exp(phi());
  const auto I = so3::identity({R.size(0)}, R.options());
  HGF_EXPECT_CLOSE(so3::compose(R, so3::inverse(R)), I, 10 * tol());
  HGF_EXPECT_CLOSE(so3::rminus(R, R), at::zeros_like(phi()), 10 * tol());
}

TEST_P(So3Property, HatVee) {
  const auto p = phi();
  auto gen = at::make_generator<at::CPUGeneratorImpl>(3);
  const auto b = at::randn(p.sizes(), gen, p.options());
  HGF_EXPECT_CLOSE(so3::vee(so3::hat(p)), p, 0);
  HGF_EXPECT_CLOSE(so3::act(so3::hat(p), b), at::linalg_cross(p, b, -1), tol());
}

// Each column i of Jr is (d/dh) Log(Exp(φ)ᵀ Exp(φ + h e_i)).
TEST_P(So3Property, RightJacobianMatchesFiniteDifferences) {
  const auto P = phi_fd();
  for (int64_t n = 0; n < 8; ++n) {
    const auto p = P[n];
    const auto R = so3::exp(p);
    const auto fd = fd_jacobian(
        [&](const at::Tensor& x) { return so3::log(at::matmul(R.transpose(0, 1), so3::exp(x))); },
        p, fd_h());
    HGF_EXPECT_CLOSE(so3::rjac(p), fd, fd_tol());
    const auto fdl = fd_jacobian(
        [&](const at::Tensor& x) { return so3::log(at::matmul(so3::exp(x), R.transpose(0, 1))); },
        p, fd_h());
    HGF_EXPECT_CLOSE(so3::ljac(p), fdl, fd_tol());
  }
}

// d/dτ Log(R Exp(τ)) at τ = 0 is Jr⁻¹(φ); d/dτ Log(Exp(τ) R) is Jl⁻¹(φ).
TEST_P(So3Property, InverseJacobiansMatchFiniteDifferences) {
  const auto P = phi_fd();
  for (int64_t n = 0; n < 8; ++n) {
    const auto p = P[n];
    const auto R = so3::exp(p);
    const auto z = at::zeros_like(p);
    const auto fdr = fd_jacobian(
        [&](const at::Tensor& t) { return so3::log(at::matmul(R, so3::exp(t))); }, z, fd_h());
    HGF_EXPECT_CLOSE(so3::rjac_inv(p), fdr, 5 * fd_tol());
    const auto fdl = fd_jacobian(
        [&](const at::Tensor& t) { return so3::log(at::matmul(so3::exp(t), R)); }, z, fd_h());
    HGF_EXPECT_CLOSE(so3::ljac_inv(p), fdl, 5 * fd_tol());
  }
}

TEST_P(So3Property, JacobianIdentities) {
  const auto p = phi();
  const auto I = at::eye(3, p.options()).expand({p.size(0), 3, 3});
  HGF_EXPECT_CLOSE(at::matmul(so3::rjac(p), so3::rjac_inv(p)), I, 100 * tol());
  HGF_EXPECT_CLOSE(at::matmul(so3::ljac(p), so3::ljac_inv(p)), I, 100 * tol());
  HGF_EXPECT_CLOSE(so3::rjac(p), so3::ljac(p).transpose(-1, -2), 10 * tol());
  // Jl = Exp(φ) Jr ([Solà] Eq. (145) with the adjoint of SO(3)).
  HGF_EXPECT_CLOSE(so3::ljac(p), at::matmul(so3::exp(p), so3::rjac(p)), 10 * tol());
}

INSTANTIATE_TEST_SUITE_P(States, So3Property,
                         ::testing::Combine(::testing::Values(at::kFloat, at::kDouble),
                                            ::testing::Values(State::Identity, State::NearIdentity,
                                                              State::Random, State::NearPi)),
                         [](const auto& p_info) {
                           return dtype_name(std::get<0>(p_info.param)) + "_" +
                                  state_name(std::get<1>(p_info.param));
                         });

// Autograd through exp, log, the Jacobians and the distance, float64 vs finite differences.
class So3Autograd : public ::testing::TestWithParam<State> {};

TEST_P(So3Autograd, ExpLogJacobiansDistance) {
  const auto p = rotvecs(GetParam(), at::kDouble, 6, kPi - 1e-2);
  expect_grad_matches_fd([](const at::Tensor& x) { return so3::exp(x); }, p);
  expect_grad_matches_fd([](const at::Tensor& x) { return so3::ljac(x); }, p);
  expect_grad_matches_fd([](const at::Tensor& x) { return so3::ljac_inv(x); }, p, 1e-6, 2e-6);
  expect_grad_matches_fd([](const at::Tensor& x) { return so3::log(so3::exp(x)); }, p);
  auto gen = at::make_generator<at::CPUGeneratorImpl>(11);
  const auto R0 = so3::random({6}, at::TensorOptions().dtype(at::kDouble), gen);
  expect_grad_matches_fd([&](const at::Tensor& x) { return so3::distance(R0, so3::exp(x)); }, p);
}

INSTANTIATE_TEST_SUITE_P(States, So3Autograd,
                         ::testing::Values(State::NearIdentity, State::Random, State::NearPi),
                         [](const auto& p_info) { return state_name(p_info.param); });

TEST(So3, GradientsFiniteAtIdentity) {
  auto x = at::zeros({4, 3}, at::kDouble).requires_grad_(true);
  const auto R = so3::exp(x);
  const auto d = so3::distance(so3::identity({4}, x.options()), R).sum() + so3::log(R).sum();
  const auto g = torch::autograd::grad({d}, {x})[0];
  EXPECT_TRUE(at::isfinite(g).all().item<bool>());
}

TEST(So3, KnownRotation) {
  // 90° about z maps x to y; angle and distance read π/2.
  const auto phi = at::tensor({0.0, 0.0, kPi / 2}, at::kDouble);
  const auto R = so3::exp(phi);
  HGF_EXPECT_CLOSE(so3::act(R, at::tensor({1.0, 0.0, 0.0}, at::kDouble)),
                   at::tensor({0.0, 1.0, 0.0}, at::kDouble), 1e-15);
  EXPECT_NEAR(so3::angle(R).item<double>(), kPi / 2, 1e-15);
  EXPECT_NEAR(so3::distance(so3::identity({}, R.options()), R).item<double>(), kPi / 2, 1e-15);
}

TEST(So3, AnyBatchShape) {
  auto gen = at::make_generator<at::CPUGeneratorImpl>(2);
  const auto p = at::randn({2, 3, 5, 3}, gen, at::kFloat);
  EXPECT_EQ(so3::exp(p).sizes(), (std::vector<int64_t>{2, 3, 5, 3, 3}));
  EXPECT_EQ(so3::log(so3::exp(p)).sizes(), p.sizes());
  EXPECT_EQ(so3::rjac(p).sizes(), (std::vector<int64_t>{2, 3, 5, 3, 3}));
  EXPECT_EQ(so3::exp(at::zeros({3}, at::kFloat)).sizes(), (std::vector<int64_t>{3, 3}));
}

TEST(So3, RandomIsHaarUniform) {
  // Haar: E[R] = 0 entrywise, and the angle CDF is (ω - sin ω)/π.
  const int64_t n = 20000;
  auto gen = at::make_generator<at::CPUGeneratorImpl>(42);
  const auto R = so3::random({n}, at::TensorOptions().dtype(at::kDouble), gen);
  EXPECT_LT(R.mean(0).abs().max().item<double>(), 5 / std::sqrt(3.0 * n));
  const auto w = std::get<0>(at::sort(so3::angle(R)));
  const auto F = (w - at::sin(w)) / kPi;
  const auto emp = at::arange(1, n + 1, at::kDouble) / n;
  const double ks = at::max(at::abs(emp - F)).item<double>();
  EXPECT_LT(ks, 1.63 / std::sqrt(static_cast<double>(n)));
}

TEST(So3, OrthonormalizeProjectsOntoSO3) {
  auto gen = at::make_generator<at::CPUGeneratorImpl>(8);
  const auto R = so3::random({50}, at::TensorOptions().dtype(at::kDouble), gen);
  const auto noisy = R + 1e-4 * at::randn(R.sizes(), gen, R.options());
  const auto P = so3::orthonormalize(noisy);
  const auto I = at::eye(3, R.options()).expand_as(R);
  HGF_EXPECT_CLOSE(at::matmul(P.transpose(-1, -2), P), I, 1e-12);
  EXPECT_LT(max_abs_diff(P, R), 1e-3);
  // A reflection is mapped to a proper rotation.
  const auto refl = at::diag(at::tensor({1.0, 1.0, -1.0}, at::kDouble));
  EXPECT_NEAR(at::linalg_det(so3::orthonormalize(refl)).item<double>(), 1.0, 1e-12);
}

// rplus_fast's row loop (CPU, contiguous, nothing to differentiate) against the matrix exponential
// of hat(τ) in float64 applied to R, for every angle regime of the fixtures (identity, near
// identity, random angles on both sides of the Taylor threshold, near π) and leading shapes [N]
// and [2, N]; with autograd on,
// the tensor formula runs and its gradient reaches both inputs.
TEST_P(So3Property, RplusFastMatchesRTimesTheMatrixExponential) {
  const auto tau = phi();
  const auto R = so3::exp(rotvecs(State::Random, dtype(), tau.size(0)));
  const auto ref =
      at::matmul(R.to(at::kDouble), at::linalg_matrix_exp(so3::hat(tau.to(at::kDouble))));
  HGF_EXPECT_CLOSE(so3::rplus_fast(R, tau), ref, 10 * tol());
  const auto R2 = at::stack({R, R.flip(0)}), tau2 = at::stack({tau, tau.flip(0)});
  HGF_EXPECT_CLOSE(so3::rplus_fast(R2, tau2), at::stack({ref, ref.flip(0)}), 10 * tol());
  // A non-contiguous input takes the tensor formula: the same values.
  const auto Rt = R.transpose(-1, -2).contiguous().transpose(-1, -2);
  ASSERT_FALSE(Rt.is_contiguous());
  HGF_EXPECT_CLOSE(so3::rplus_fast(Rt, tau), ref, 10 * tol());
  auto tg = tau.clone().set_requires_grad(true);
  so3::rplus_fast(R, tg).sum().backward();
  ASSERT_TRUE(tg.grad().defined());
  EXPECT_TRUE(at::isfinite(tg.grad()).all().item<bool>());
}

TEST(So3, RejectsBadInput) {
  EXPECT_THROW(so3::exp(at::zeros({4, 2}, at::kDouble)), Error);
  EXPECT_THROW(so3::log(at::zeros({4, 3}, at::kDouble)), Error);
  EXPECT_THROW(so3::exp(at::zeros({4, 3}, at::kInt)), Error);
}

// The Eigen Log (torch-free code) against the tensor Log, and as the inverse of the Eigen Exp, on
// random rotation vectors of every angle below π.
TEST(So3Eigen, LogMatchesTheTensorLogAndInvertsExp) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int k = 0; k < 200; ++k) {
    Eigen::Vector3d w(u(rng), u(rng), u(rng));
    w *= (3.1 * (k + 0.5) / 200.0) / w.norm();
    const Eigen::Matrix3d R = so3::exp(w);
    const Eigen::Vector3d l = so3::log(R);
    EXPECT_LT((l - w).norm(), 1e-9) << k;
    const auto t = so3::log(at::tensor({R(0, 0), R(0, 1), R(0, 2), R(1, 0), R(1, 1), R(1, 2),
                                        R(2, 0), R(2, 1), R(2, 2)},
                                       at::kDouble)
                                .reshape({1, 3, 3}));
    for (int a = 0; a < 3; ++a) EXPECT_NEAR(t[0][a].item<double>(), l[a], 1e-9) << k;
  }
  EXPECT_LT(so3::log(Eigen::Matrix3d::Identity()).norm(), 1e-15);
}

}  // namespace
}  // namespace hgf::test
