#include "generative/solvers.hpp"

#include <cmath>

#include "core/error.hpp"
#include "core/names.hpp"
#include "geometry/se3.hpp"
#include "geometry/so3.hpp"

namespace hgf::generative {

void Trajectory::push(double tk, const at::Tensor& pk, const at::Tensor& Rk) {
  t.push_back(tk);
  p.push_back(pk.detach().clone());
  R.push_back(Rk.detach().clone());
}

namespace {
constexpr NameTable<OdeSolver, 2> kSolvers = {
    {{"euler", OdeSolver::Euler}, {"rk4", OdeSolver::RK4}}};
}  // namespace

OdeSolver parse_ode_solver(const std::string& s, const std::string& where) {
  return parse_name(s, kSolvers, where, "ODE solver");
}
std::string ode_solver_name(OdeSolver s) {
  return name_of(s, kSolvers);
}

std::vector<double> ode_time_grid(const OdeOptions& o) {
  if (o.grid.empty()) {
    check(o.steps >= 1, "ode.steps", "must be at least 1, got " + std::to_string(o.steps));
    std::vector<double> g(static_cast<size_t>(o.steps + 1));
    for (int64_t k = 0; k <= o.steps; ++k)
      g[static_cast<size_t>(k)] = static_cast<double>(k) / static_cast<double>(o.steps);
    return g;
  }
  const auto& g = o.grid;
  check(g.size() >= 2 && g.front() == 0.0 && g.back() == 1.0, "ode.grid",
        "must start at 0, end at 1 and have at least two times");
  for (size_t k = 1; k < g.size(); ++k)
    check(std::isfinite(g[k]) && g[k] > g[k - 1], "ode.grid",
          "must be strictly increasing (entry " + std::to_string(k) + ")");
  return g;
}

namespace {
void check_state(const r3so3::Pose& x, const std::string& where) {
  check(x.p.dim() == 2 && x.p.size(1) == 3, where, "p must be [N, 3]");
  check(x.R.dim() == 3 && x.R.size(0) == x.p.size(0) && x.R.size(1) == 3 && x.R.size(2) == 3, where,
        "R must be [N, 3, 3] with the N of p");
}
void check_field(const r3so3::Tangent& f, const r3so3::Pose& x, const std::string& where) {
  check(f.v.sizes() == x.p.sizes() && f.w.sizes() == x.p.sizes(), where,
        "the field must return v and w of shape [N, 3]");
}
// x ⊕ (dv, dw): decoupled (p + dv, R Exp(dw)), or the SE(3) product x ∘ Exp(dv, dw) whose
// translation moves by R J_l(dw) dv (paper Eq. 4).
r3so3::Pose step(const r3so3::Pose& x, const at::Tensor& dv, const at::Tensor& dw, Coupling c) {
  if (c == Coupling::SE3)
    return r3so3::from_matrix(se3::rplus(se3::from_rt(x.R, x.p), at::cat({dv, dw}, 1)));
  return {x.p + dv, so3::rplus_fast(x.R, dw)};
}
}  // namespace

r3so3::Pose integrate_flow(const r3so3::Pose& x0, const Field& field, const OdeOptions& o,
                           Trajectory* traj, Coupling coupling) {
  check_state(x0, "integrate_flow");
  check(coupling == Coupling::Decoupled || o.solver == OdeSolver::Euler, "ode.solver",
        "rk4 integrates the decoupled flow only; a model trained with the SE(3)-coupled flow "
        "samples with euler");
  const auto grid = ode_time_grid(o);
  auto p = x0.p, R = x0.R;
  if (traj) traj->push(grid[0], p, R);
  for (size_t k = 0; k + 1 < grid.size(); ++k) {
    const double t = grid[k], h = grid[k + 1] - t;
    if (o.solver == OdeSolver::Euler) {
      const auto f = field({p, R}, t);
      check_field(f, {p, R}, "integrate_flow");
      const auto x = step({p, R}, h * f.v, h * f.w, coupling);
      p = x.p;
      R = x.R;
    } else {
      // RKMK4: solve u' = J_r(u)⁻¹ w(R Exp(u)) for the algebra increment u with classical RK4;
      // the translation is flat, so its stages are plain RK4.
      auto stage = [&](const at::Tensor& dp, const at::Tensor& u, double ts) {
        const auto f = field({p + dp, so3::rplus_fast(R, u)}, ts);
        check_field(f, {p, R}, "integrate_flow");
        return r3so3::Tangent{f.v, at::matmul(so3::rjac_inv(u), f.w.unsqueeze(-1)).squeeze(-1)};
      };
      const auto zero = at::zeros_like(p);
      const auto k1 = stage(zero, zero, t);
      const auto k2 = stage(0.5 * h * k1.v, 0.5 * h * k1.w, t + 0.5 * h);
      const auto k3 = stage(0.5 * h * k2.v, 0.5 * h * k2.w, t + 0.5 * h);
      const auto k4 = stage(h * k3.v, h * k3.w, t + h);
      p = p + (h / 6) * (k1.v + 2 * k2.v + 2 * k3.v + k4.v);
      R = so3::rplus_fast(R, (h / 6) * (k1.w + 2 * k2.w + 2 * k3.w + k4.w));
    }
    if (traj) traj->push(grid[k + 1], p, R);
  }
  return {p, R};
}

r3so3::Pose sde_prior(int64_t N, const ScoreOptions& sched, const at::TensorOptions& opts,
                      c10::optional<at::Generator> gen) {
  return {at::randn({N, 3}, gen, opts) * std::sqrt(1 + sched.alpha_p), so3::random({N}, opts, gen)};
}

r3so3::Pose reverse_sde(const r3so3::Pose& xT, const Field& score, const ScoreOptions& sched,
                        const SdeOptions& o, c10::optional<at::Generator> gen, Trajectory* traj) {
  check_state(xT, "reverse_sde");
  check(o.steps >= 1, "sde.steps", "must be at least 1, got " + std::to_string(o.steps));
  check(sched.alpha_p > 0 && sched.alpha_q > 0 && sched.t_min > 0 && sched.t_min < 1, "reverse_sde",
        "needs alpha_p, alpha_q > 0 and 0 < t_min < 1");
  const double gp2 = sched.alpha_p, gr2 = sched.alpha_q;
  const double drift = o.probability_flow ? 0.5 : 1.0;
  auto p = xT.p, R = xT.R;
  if (traj) traj->push(1.0, p, R);
  for (int64_t k = 0; k < o.steps; ++k) {
    const double t = 1.0 - (1.0 - sched.t_min) * static_cast<double>(k) / o.steps;
    const double t_next = 1.0 - (1.0 - sched.t_min) * static_cast<double>(k + 1) / o.steps;
    const double h = t - t_next;
    const auto s = score({p, R}, t);
    check_field(s, {p, R}, "reverse_sde");
    auto dp = drift * gp2 * h * s.v;
    auto dr = drift * gr2 * h * s.w;
    if (!o.probability_flow) {
      // Drawn on the CPU (gen is a CPU generator) and moved: the same noise on every device.
      const auto host = p.options().device(at::kCPU);
      dp = dp + std::sqrt(gp2 * h) * at::randn(p.sizes(), gen, host).to(p.device());
      dr = dr + std::sqrt(gr2 * h) * at::randn(p.sizes(), gen, host).to(p.device());
    }
    const auto x = step({p, R}, dp, dr, sched.coupling);
    p = x.p;
    R = x.R;
    if (traj) traj->push(t_next, p, R);
  }
  return {p, R};
}

}  // namespace hgf::generative
