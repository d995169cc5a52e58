// One generic Lie-group property suite (after manif's common tester), run on SO(3), SE(3) and the
// decoupled R³×SO(3) over the same state × dtype grid as the per-group tests. Every group is
// described by its operations on tensors (elements as matrices, tangents as [N, dof]); the
// properties are identities that hold for any Lie group, so no group's output is the reference:
//   rminus(rplus(X, τ), X) = τ;  rplus(X, rminus(Y, X)) = Y;  Exp(Log X) = X;
//   X ∘ X⁻¹ = X⁻¹ ∘ X = I;  rplus(X, τ) = X ∘ Exp(τ);
//   the right Jacobian against central differences of δ -> rminus(rplus(X, τ + δ), rplus(X, τ));
//   autograd through rplus against central differences.
#include <gtest/gtest.h>

#include <functional>
#include <string>

#include "geometry/r3so3.hpp"
#include "geometry/se3.hpp"
#include "geometry/so3.hpp"
#include "support/helpers.hpp"

namespace hgf {
namespace {

using test::State;

struct Group {
  std::string name;
  int64_t dof;
  // A batch of elements whose rotation part is the state's rotation vectors phi [N, 3].
  std::function<at::Tensor(const at::Tensor& phi, at::Generator& gen)> element;
  std::function<at::Tensor(const at::Tensor& X, const at::Tensor& tau)> rplus;
  std::function<at::Tensor(const at::Tensor& Y, const at::Tensor& X)> rminus;
  std::function<at::Tensor(const at::Tensor& X, const at::Tensor& Y)> compose;
  std::function<at::Tensor(const at::Tensor& X)> inverse;
  std::function<at::Tensor(const at::Tensor& tau)> exp;
  std::function<at::Tensor(const at::Tensor& X)> log;
  std::function<at::Tensor(const at::Tensor& X)> identity_like;
  std::function<at::Tensor(const at::Tensor& tau)> rjac;  // [N, dof, dof]
};

at::Tensor random_translation(const at::Tensor& phi, at::Generator& gen) {
  return at::randn({phi.size(0), 3}, gen, at::TensorOptions().dtype(at::kDouble)).to(phi.dtype()) *
         0.3;
}

Group so3_group() {
  return {"SO3",
          3,
          [](const at::Tensor& phi, at::Generator&) { return so3::exp(phi); },
          [](const at::Tensor& X, const at::Tensor& t) { return so3::rplus(X, t); },
          [](const at::Tensor& Y, const at::Tensor& X) { return so3::rminus(Y, X); },
          [](const at::Tensor& X, const at::Tensor& Y) { return so3::compose(X, Y); },
          [](const at::Tensor& X) { return so3::inverse(X); },
          [](const at::Tensor& t) { return so3::exp(t); },
          [](const at::Tensor& X) { return so3::log(X); },
          [](const at::Tensor& X) { return so3::identity({X.size(0)}, X.options()); },
          [](const at::Tensor& t) { return so3::rjac(t); }};
}

Group se3_group() {
  return {"SE3",
          6,
          [](const at::Tensor& phi, at::Generator& gen) {
            return se3::from_rt(so3::exp(phi), random_translation(phi, gen));
          },
          [](const at::Tensor& X, const at::Tensor& t) { return se3::rplus(X, t); },
          [](const at::Tensor& Y, const at::Tensor& X) { return se3::rminus(Y, X); },
          [](const at::Tensor& X, const at::Tensor& Y) { return se3::compose(X, Y); },
          [](const at::Tensor& X) { return se3::inverse(X); },
          [](const at::Tensor& t) { return se3::exp(t); },
          [](const at::Tensor& X) { return se3::log(X); },
          [](const at::Tensor& X) { return se3::identity({X.size(0)}, X.options()); },
          {}};  // no closed-form SE(3) Jacobian in the library: the autograd property covers it
}

// R³ × SO(3) as a direct product: (p1, R1) ∘ (p2, R2) = (p1 + p2, R1 R2), Exp(v, w) = (v, Exp w),
// so rplus (parent-frame translation) must equal X ∘ Exp(τ).
Group r3so3_group() {
  using r3so3::Pose;
  const auto cat = [](const r3so3::Tangent& d) { return at::cat({d.v, d.w}, -1); };
  const auto split = [](const at::Tensor& t) {
    return r3so3::Tangent{t.narrow(-1, 0, 3), t.narrow(-1, 3, 3)};
  };
  const auto P = r3so3::TranslationFrame::Parent;
  return {
      "R3xSO3",
      6,
      [](const at::Tensor& phi, at::Generator& gen) {
        return r3so3::to_matrix({random_translation(phi, gen), so3::exp(phi)});
      },
      [=](const at::Tensor& X, const at::Tensor& t) {
        return r3so3::to_matrix(r3so3::rplus(r3so3::from_matrix(X), split(t), P));
      },
      [=](const at::Tensor& Y, const at::Tensor& X) {
        return cat(r3so3::rminus(r3so3::from_matrix(Y), r3so3::from_matrix(X), P));
      },
      [](const at::Tensor& X, const at::Tensor& Y) {
        const Pose a = r3so3::from_matrix(X), b = r3so3::from_matrix(Y);
        return r3so3::to_matrix({a.p + b.p, so3::compose(a.R, b.R)});
      },
      [](const at::Tensor& X) {
        const Pose a = r3so3::from_matrix(X);
        return r3so3::to_matrix({-a.p, so3::inverse(a.R)});
      },
      [=](const at::Tensor& t) {
        const auto d = split(t);
        return r3so3::to_matrix({d.v, so3::exp(d.w)});
      },
      [](const at::Tensor& X) {
        const Pose a = r3so3::from_matrix(X);
        return at::cat({a.p, so3::log(a.R)}, -1);
      },
      [](const at::Tensor& X) { return se3::identity({X.size(0)}, X.options()); },
      [=](const at::Tensor& t) {
        auto J = at::zeros({t.size(0), 6, 6}, t.options());
        J.narrow(1, 0, 3).narrow(2, 0, 3).copy_(at::eye(3, t.options()).expand({t.size(0), 3, 3}));
        J.narrow(1, 3, 3).narrow(2, 3, 3).copy_(so3::rjac(split(t).w));
        return J;
      }};
}

Group group_of(int i) {
  return i == 0 ? so3_group() : i == 1 ? se3_group() : r3so3_group();
}

// One group per test; each property runs over the whole state × dtype grid inside the test (one
// process per test is the suite's cost, not the arithmetic).
class LieGroup : public ::testing::TestWithParam<int> {
 protected:
  void SetUp() override { g = group_of(GetParam()); }
  // Runs `check` on a batch of elements for every (state, dtype), the float64 ones only if asked.
  template <class F>
  void for_each_case(F check, bool f64_only = false) {
    for (const auto dt : {at::kDouble, at::kFloat}) {
      if (f64_only && dt != at::kDouble) continue;
      for (const auto st : {State::Identity, State::NearIdentity, State::Random, State::NearPi}) {
        SCOPED_TRACE(g.name + " " + test::state_name(st) + " " + test::dtype_name(dt));
        state = st;
        dtype = dt;
        gen = at::make_generator<at::CPUGeneratorImpl>(77);
        X = g.element(test::rotvecs(state, dtype, 24), gen);
        check();
      }
    }
  }
  // Tangents of moderate size (|τ| ≲ 1), away from the cut locus of any element.
  at::Tensor tangent(double scale = 0.4) {
    return (at::randn({X.size(0), g.dof}, gen, at::TensorOptions().dtype(at::kDouble)) * scale)
        .to(dtype);
  }
  double tol() const {
    if (dtype == at::kDouble) return 1e-9;
    return state == State::NearPi ? 2e-3 : 2e-5;
  }
  Group g;
  State state{};
  at::ScalarType dtype{};
  at::Generator gen;
  at::Tensor X;
};

TEST_P(LieGroup, RminusInvertsRplus) {
  for_each_case([&] {
    const auto tau = tangent();
    HGF_EXPECT_CLOSE(g.rminus(g.rplus(X, tau), X), tau, tol());
  });
}

TEST_P(LieGroup, RplusOfRminusReachesTheOtherElement) {
  for_each_case([&] {
    const auto Y = g.rplus(X, tangent(0.8));
    HGF_EXPECT_CLOSE(g.rplus(X, g.rminus(Y, X)), Y, tol());
  });
}

TEST_P(LieGroup, ExpOfLogIsIdentity) {
  for_each_case([&] { HGF_EXPECT_CLOSE(g.exp(g.log(X)), X, 10 * tol()); });
}

TEST_P(LieGroup, ComposeWithInverseIsIdentity) {
  for_each_case([&] {
    const auto I = g.identity_like(X);
    HGF_EXPECT_CLOSE(g.compose(X, g.inverse(X)), I, tol());
    HGF_EXPECT_CLOSE(g.compose(g.inverse(X), X), I, tol());
  });
}

TEST_P(LieGroup, RplusIsComposeWithExp) {
  for_each_case([&] {
    const auto tau = tangent();
    HGF_EXPECT_CLOSE(g.rplus(X, tau), g.compose(X, g.exp(tau)), tol());
  });
}

// Derivatives in float64. The closed-form right Jacobian exists for SO(3) and R³×SO(3); SE(3)'s
// derivatives are covered by the autograd property.
TEST_P(LieGroup, RightJacobianMatchesFiniteDifferences) {
  if (!g.rjac) return;
  for_each_case(
      [&] {
        const auto tau = tangent(0.6);
        const auto J = g.rjac(tau);
        for (int64_t n = 0; n < 4; ++n) {
          const auto Xn = X.narrow(0, n, 1), tn = tau.narrow(0, n, 1);
          const auto base = g.rplus(Xn, tn);
          const auto f = [&](const at::Tensor& d) {
            return g.rminus(g.rplus(Xn, tn + d), base)[0];
          };
          const auto fd = test::fd_jacobian(f, at::zeros({1, g.dof}, tau.options()), 1e-6);
          EXPECT_LE(test::max_abs_diff(fd, J[n]), 1e-7) << "sample " << n;
        }
      },
      true);
}

TEST_P(LieGroup, AutogradThroughRplusMatchesFiniteDifferences) {
  for_each_case(
      [&] {
        const auto Xn = X.narrow(0, 0, 4);
        test::expect_grad_matches_fd([&](const at::Tensor& t) { return g.rplus(Xn, t); },
                                     tangent(0.5).narrow(0, 0, 4));
      },
      true);
}

INSTANTIATE_TEST_SUITE_P(Groups, LieGroup, ::testing::Values(0, 1, 2),
                         [](const ::testing::TestParamInfo<int>& p) {
                           return group_of(p.param).name;
                         });

}  // namespace
}  // namespace hgf
