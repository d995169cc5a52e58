// SE(3) against the 4x4 matrix exponential and hand-computed compositions.
#include "geometry/se3.hpp"

#include "geometry/so3.hpp"
#include "support/helpers.hpp"

namespace hgf::test {
namespace {

// 4x4 twist matrix [[hat(φ), ρ], [0, 0]] of ξ = (ρ, φ).
at::Tensor twist_matrix(const at::Tensor& xi) {
  const auto top = at::cat({so3::hat(xi.narrow(-1, 3, 3)), xi.narrow(-1, 0, 3).unsqueeze(-1)}, -1);
  const auto bottom = at::zeros({xi.size(0), 1, 4}, xi.options());
  return at::cat({top, bottom}, -2);
}

class Se3Property : public ::testing::TestWithParam<std::tuple<at::ScalarType, State>> {
 protected:
  at::ScalarType dtype() const { return std::get<0>(GetParam()); }
  double tol() const { return dtype() == at::kDouble ? 1e-11 : 5e-5; }
  at::Tensor xi() const {
    auto gen = at::make_generator<at::CPUGeneratorImpl>(21);
    const auto phi = rotvecs(std::get<1>(GetParam()), dtype());
    const auto rho = 0.3 * at::randn(phi.sizes(), gen, phi.options());
    return at::cat({rho, phi}, -1);
  }
};

TEST_P(Se3Property, ExpMatchesMatrixExponential) {
  const auto x = xi();
  HGF_EXPECT_CLOSE(se3::exp(x), at::linalg_matrix_exp(twist_matrix(x.to(at::kDouble))), 10 * tol());
}

TEST_P(Se3Property, LogExpRoundTrip) {
  const auto x = xi();
  HGF_EXPECT_CLOSE(se3::log(se3::exp(x)), x, 100 * tol());
  const auto T = se3::exp(x);
  HGF_EXPECT_CLOSE(se3::exp(se3::log(T)), T, 100 * tol());
}

TEST_P(Se3Property, InverseComposeAct) {
  const auto x = xi();
  const auto T = se3::exp(x);
  const auto I = se3::identity({x.size(0)}, x.options());
  HGF_EXPECT_CLOSE(se3::compose(T, se3::inverse(T)), I, 10 * tol());
  HGF_EXPECT_CLOSE(se3::compose(se3::inverse(T), T), I, 10 * tol());
  auto gen = at::make_generator<at::CPUGeneratorImpl>(4);
  const auto p = at::randn({x.size(0), 3}, gen, x.options());
  const auto T2 = se3::exp(x.flip(0));
  HGF_EXPECT_CLOSE(se3::act(se3::compose(T, T2), p), se3::act(T, se3::act(T2, p)), 10 * tol());
  HGF_EXPECT_CLOSE(se3::act(se3::inverse(T), se3::act(T, p)), p, 10 * tol());
}

TEST_P(Se3Property, AdjointConjugatesExp) {
  const auto x = xi();
  const auto T = se3::exp(x.flip(0));
  const auto lhs = se3::compose(se3::compose(T, se3::exp(x)), se3::inverse(T));
  const auto Adx = at::matmul(se3::adjoint(T), x.unsqueeze(-1)).squeeze(-1);
  HGF_EXPECT_CLOSE(lhs, se3::exp(Adx), 100 * tol());
}

INSTANTIATE_TEST_SUITE_P(States, Se3Property,
                         ::testing::Combine(::testing::Values(at::kFloat, at::kDouble),
                                            ::testing::Values(State::Identity, State::NearIdentity,
                                                              State::Random, State::NearPi)),
                         [](const auto& p_info) {
                           return dtype_name(std::get<0>(p_info.param)) + "_" +
                                  state_name(std::get<1>(p_info.param));
                         });

TEST(Se3, RplusIsPaperEq4) {
  // g ∘ Δg = (p + R Jl(Log ΔR) Δp, R ΔR).
  auto gen = at::make_generator<at::CPUGeneratorImpl>(9);
  const auto o = at::TensorOptions().dtype(at::kDouble);
  const auto T = se3::exp(at::randn({10, 6}, gen, o));
  const auto dp = at::randn({10, 3}, gen, o), dphi = at::randn({10, 3}, gen, o);
  const auto out = se3::rplus(T, at::cat({dp, dphi}, -1));
  const auto R = se3::rotation(T);
  const auto p_expected = se3::translation(T) + so3::act(R, so3::act(so3::ljac(dphi), dp));
  HGF_EXPECT_CLOSE(se3::translation(out), p_expected, 1e-12);
  HGF_EXPECT_CLOSE(se3::rotation(out), at::matmul(R, so3::exp(dphi)), 1e-12);
  HGF_EXPECT_CLOSE(se3::rminus(out, T), at::cat({dp, dphi}, -1), 1e-10);
}

TEST(Se3, FrameNamingComposes) {
  // T_cam_wrist maps wrist coordinates into the camera: a wrist-frame point at the origin lands
  // at the wrist position in the camera frame, and T_cam_grasp = T_cam_wrist T_wrist_grasp.
  const auto o = at::TensorOptions().dtype(at::kDouble);
  const auto Rz90 = so3::exp(at::tensor({0.0, 0.0, kPi / 2}, o));
  const auto T_cam_wrist = se3::from_rt(Rz90, at::tensor({0.1, 0.2, 0.5}, o));
  const auto T_wrist_grasp = se3::from_rt(so3::identity({}, o), at::tensor({0.05, 0.0, 0.0}, o));
  const auto T_cam_grasp = se3::compose(T_cam_wrist, T_wrist_grasp);
  // 5 cm along wrist x is 5 cm along camera y after the 90° turn about z.
  HGF_EXPECT_CLOSE(se3::translation(T_cam_grasp), at::tensor({0.1, 0.25, 0.5}, o), 1e-15);
}

TEST(Se3, GradientThroughExpLog) {
  auto gen = at::make_generator<at::CPUGeneratorImpl>(10);
  const auto x = 0.5 * at::randn({4, 6}, gen, at::kDouble);
  expect_grad_matches_fd([](const at::Tensor& v) { return se3::exp(v); }, x);
  expect_grad_matches_fd([](const at::Tensor& v) { return se3::log(se3::exp(v)); }, x);
}

}  // namespace
}  // namespace hgf::test
