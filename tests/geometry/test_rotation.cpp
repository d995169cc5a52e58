// Quaternions and the 6D representation against hand-derived matrices and each other.
#include "geometry/rotation.hpp"

#include "core/error.hpp"
#include "geometry/so3.hpp"
#include "support/helpers.hpp"

namespace hgf::test {
namespace {

using Param = std::tuple<at::ScalarType, State>;

class RotationProperty : public ::testing::TestWithParam<Param> {
 protected:
  at::ScalarType dtype() const { return std::get<0>(GetParam()); }
  at::Tensor phi() const { return rotvecs(std::get<1>(GetParam()), dtype()); }
  double tol() const { return dtype() == at::kDouble ? 1e-12 : 2e-6; }
};

// R ᵀR = I and det R = 1 for every [..., 3, 3] a conversion returns.
void expect_rotation(const at::Tensor& R, double tol) {
  const auto I = at::eye(3, R.options()).expand_as(R);
  HGF_EXPECT_CLOSE(at::matmul(R.transpose(-1, -2), R), I, tol);
  HGF_EXPECT_CLOSE(at::linalg_det(R), at::ones(R.sizes().slice(0, R.dim() - 2), R.options()), tol);
}

TEST_P(RotationProperty, EveryConversionReturnsARotation) {
  const auto p = phi();
  // Unnormalised quaternions too: to_matrix re-normalises.
  const auto q = quat::from_rotvec(p) * 3.7;
  expect_rotation(quat::to_matrix(q), 10 * tol());
  expect_rotation(so3::exp(quat::to_rotvec(q)), 10 * tol());
  const auto R = quat::to_matrix(q);
  expect_rotation(quat::to_matrix(quat::from_matrix(R)), 10 * tol());
  expect_rotation(rot6d::to_matrix(rot6d::from_matrix(R) * 2 + 1e-3), 10 * tol());
  expect_rotation(so3::orthonormalize(R + 1e-3), 10 * tol());
}

TEST_P(RotationProperty, QuaternionDoubleCover) {
  const auto q = quat::from_rotvec(phi());
  HGF_EXPECT_CLOSE(quat::to_matrix(q), quat::to_matrix(-q), tol());
}

TEST_P(RotationProperty, QuaternionMatrixRoundTrip) {
  const auto q = quat::from_rotvec(phi());
  const auto q2 = quat::from_matrix(quat::to_matrix(q));
  // Same rotation: q2 = ±q, and w >= 0 picks the sign except exactly at θ = π.
  const auto dot = (q * q2).sum(-1).abs();
  HGF_EXPECT_CLOSE(dot, at::ones_like(dot), 10 * tol());
  EXPECT_TRUE((q2.select(-1, 0) >= 0).all().item<bool>());
  HGF_EXPECT_CLOSE(quat::to_matrix(q2), quat::to_matrix(q), 10 * tol());
}

TEST_P(RotationProperty, QuaternionRotvecMatchesExp) {
  HGF_EXPECT_CLOSE(quat::to_matrix(quat::from_rotvec(phi())), so3::exp(phi()), 10 * tol());
}

TEST_P(RotationProperty, SixDRoundTripAndOrthonormal) {
  const auto R = so3::exp(phi());
  HGF_EXPECT_CLOSE(rot6d::to_matrix(rot6d::from_matrix(R)), R, 10 * tol());
  // Any non-degenerate 6-vector maps to a proper rotation.
  auto gen = at::make_generator<at::CPUGeneratorImpl>(5);
  const auto M = rot6d::to_matrix(at::randn({64, 6}, gen, at::TensorOptions().dtype(dtype())));
  const auto I = at::eye(3, M.options()).expand({64, 3, 3});
  HGF_EXPECT_CLOSE(at::matmul(M.transpose(-1, -2), M), I, 10 * tol());
  HGF_EXPECT_CLOSE(at::linalg_det(M), at::ones({64}, M.options()), 10 * tol());
}

INSTANTIATE_TEST_SUITE_P(States, RotationProperty,
                         ::testing::Combine(::testing::Values(at::kFloat, at::kDouble),
                                            ::testing::Values(State::Identity, State::NearIdentity,
                                                              State::Random, State::NearPi)),
                         [](const auto& p_info) {
                           return dtype_name(std::get<0>(p_info.param)) + "_" +
                                  state_name(std::get<1>(p_info.param));
                         });

TEST(Quaternion, OrderIsWxyzAndHamilton) {
  // 90° about z: q = (cos 45°, 0, 0, sin 45°) maps x to y.
  const double c = std::sqrt(0.5);
  const auto q = at::tensor({c, 0.0, 0.0, c}, at::kDouble);
  const auto R = quat::to_matrix(q);
  const auto Rz =
      at::tensor({0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0}, at::kDouble).view({3, 3});
  HGF_EXPECT_CLOSE(R, Rz, 1e-15);
  // Hamilton: i ⊗ j = k.
  const auto i = at::tensor({0.0, 1.0, 0.0, 0.0}, at::kDouble);
  const auto j = at::tensor({0.0, 0.0, 1.0, 0.0}, at::kDouble);
  HGF_EXPECT_CLOSE(quat::multiply(i, j), at::tensor({0.0, 0.0, 0.0, 1.0}, at::kDouble), 0);
}

TEST(Quaternion, ProductMatchesMatrixProduct) {
  auto gen = at::make_generator<at::CPUGeneratorImpl>(7);
  const auto q1 = quat::normalize(at::randn({100, 4}, gen, at::kDouble));
  const auto q2 = quat::normalize(at::randn({100, 4}, gen, at::kDouble));
  HGF_EXPECT_CLOSE(quat::to_matrix(quat::multiply(q1, q2)),
                   at::matmul(quat::to_matrix(q1), quat::to_matrix(q2)), 1e-14);
  HGF_EXPECT_CLOSE(quat::to_matrix(quat::conjugate(q1)), quat::to_matrix(q1).transpose(-1, -2),
                   1e-14);
}

TEST(Quaternion, FromMatrixAtExactlyPi) {
  // 180° about (1, 1, 0)/√2: R = 2uuᵀ - I. Shepperd must recover the axis.
  const auto u = at::tensor({1.0, 1.0, 0.0}, at::kDouble) / std::sqrt(2.0);
  const auto R = 2 * at::outer(u, u) - at::eye(3, at::kDouble);
  const auto phi = quat::to_rotvec(quat::from_matrix(R));
  EXPECT_NEAR(phi.norm().item<double>(), kPi, 1e-12);
  EXPECT_NEAR(at::abs((phi / phi.norm() * u).sum()).item<double>(), 1.0, 1e-12);
}

TEST(Quaternion, RejectsWrongShapeAndDtype) {
  EXPECT_THROW(quat::to_matrix(at::zeros({2, 3}, at::kDouble)), Error);
  EXPECT_THROW(quat::to_matrix(at::zeros({2, 4}, at::kLong)), Error);
  try {
    rot6d::to_matrix(at::zeros({5}, at::kFloat));
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("expected shape [..., 6]"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace hgf::test
