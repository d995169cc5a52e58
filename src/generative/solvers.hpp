// Solvers on R³ × SO(3), independent of any network (they integrate a Field given as a
// function), after facebookresearch/flow_matching's solver / path split:
//   * integrate_flow: the flow ODE from t = 0 (prior) to t = 1 (data). Euler is paper Eq. (7):
//     p += Δt v, R ← R Exp(Δt ω). RK4 is the Munthe-Kaas method RKMK4: stages are combined in the
//     Lie algebra (u = Σ b_i k_i with k_i = J_r(u_i)⁻¹ ω_i, the dexp⁻¹ correction of a body
//     velocity) and the update is applied with Exp, so every state stays exactly on SO(3).
//   * reverse_sde: HOGraspDiff's reverse-time SDE from t = 1 to t_min with Euler–Maruyama. The
//     forward process is the variance-exploding one trained in generative/paths.hpp,
//     σ_p²(t) = α_p t and a rotation-vector variance 2 ε_t = α_q t, so the diffusion
//     coefficients are g_p² = dσ_p²/dt = α_p and g_R² = α_q (paper's β_x(t) = ½ α_x² t^{α_t}
//     with α_t = 0 and g² = 2 β). One step back by Δ:
//       p ← p + g_p² s_p Δ + g_p √Δ z,   R ← R Exp(g_R² s_R Δ + g_R √Δ z'),
//     and the probability-flow ODE drops the noise and halves the drift.
// States are r3so3::Pose (p [N, 3], R [N, 3, 3]) and a field returns an r3so3::Tangent
// (v [N, 3] in the parent frame of p, w [N, 3] in the body frame of R): one R³ × SO(3) type for
// the solvers, the paths, guidance and the network's output (geometry/r3so3.hpp).
#pragma once

#include <ATen/ATen.h>

#include <functional>
#include <string>
#include <vector>

#include "generative/paths.hpp"
#include "geometry/r3so3.hpp"

namespace hgf::generative {

// A velocity (flow) or an unscaled score (diffusion) at the states x and time t.
using Field = std::function<r3so3::Tangent(const r3so3::Pose& x, double t)>;

// States visited by a solver: t[k] and the poses at that time (including the start and end).
struct Trajectory {
  std::vector<double> t;
  std::vector<at::Tensor> p, R;
  void push(double tk, const at::Tensor& pk, const at::Tensor& Rk);
};

enum class OdeSolver { Euler, RK4 };
OdeSolver parse_ode_solver(const std::string& s,
                           const std::string& where = "solver");  // euler | rk4
std::string ode_solver_name(OdeSolver s);

struct OdeOptions {
  OdeSolver solver = OdeSolver::Euler;
  int64_t steps = 40;        // uniform grid 0, 1/steps, ..., 1 unless `grid` is given
  std::vector<double> grid;  // optional: strictly increasing times from 0 to 1
};
// The time grid a solver uses; throws on a malformed grid (naming it).
std::vector<double> ode_time_grid(const OdeOptions& o);

// Integrates dp/dt = v(p, R, t), dR/dt = R [w(p, R, t)]x from x0 at t = 0 to t = 1; with
// Coupling::SE3, (v, w) is a body twist, dg/dt = g [ξ]^ (Euler only: an error for rk4).
r3so3::Pose integrate_flow(const r3so3::Pose& x0, const Field& field, const OdeOptions& o,
                           Trajectory* trajectory = nullptr,
                           Coupling coupling = Coupling::Decoupled);

struct SdeOptions {
  int64_t steps = 100;            // uniform grid from 1 down to the model's t_min
  bool probability_flow = false;  // deterministic ODE with the same marginals
};
// The reverse diffusion from xT (at t = 1) to t_min; `score` returns UNSCALED scores
// (s_p in the parent frame, s_R body frame; with sched.coupling = SE3 the pair is a body twist
// and each step is applied by the SE(3) product, paper Eq. 4). `sched` gives α_p, α_q, t_min.
r3so3::Pose reverse_sde(const r3so3::Pose& xT, const Field& score, const ScoreOptions& sched,
                        const SdeOptions& o, c10::optional<at::Generator> gen = c10::nullopt,
                        Trajectory* trajectory = nullptr);

// Initial state of the reverse SDE: p ~ N(0, (1 + α_p) I) (unit-variance normalised data plus
// the t = 1 noise), R Haar-uniform (IGSO(3) at ε = α_q / 2 ≥ 1 is close to uniform).
r3so3::Pose sde_prior(int64_t N, const ScoreOptions& sched, const at::TensorOptions& opts,
                      c10::optional<at::Generator> gen = c10::nullopt);

}  // namespace hgf::generative
