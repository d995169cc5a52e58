// generative/: the two training objectives of the paper on R³ × SO(3), as probability paths with
// tiny result structs (after facebookresearch/flow_matching). Poses are (p [B, 3], R [B, 3, 3]);
// p is in normalised wrist-frame units (model/grasp_model.hpp stores the statistics).
//
// HOGraspFlow (flow matching, decoupled; paper Eq. 6-7):
//   p_t = (1 - t) p0 + t p1,   R_t = R0 Exp(t ω),  ω = Log(R0ᵀ R1)   (body frame of R_t)
//   targets: dp/dt = p1 - p0, expressed in the WRIST frame (not the paper's R0 body frame: the
//   wrist frame is the frame the condition lives in, and the choice makes the translation field
//   independent of the rotation sample); dR/dt = R_t [ω]x, i.e. body velocity ω (constant).
//   Coupling::SE3 instead follows the SE(3) geodesic of paper Eq. (5): g_t = g0 Exp(t ξ),
//   ξ = Log(g0⁻¹ g1), and the targets are the constant body twist ξ = (ρ, ω) — ρ in the BODY
//   frame of g_t (the coupled flow the paper argues against; offered to test that claim).
// HOGraspDiff (score matching with IGSO(3); paper Eq. 2-4):
//   Δp ~ N(0, σ_t² I), σ_t² = α_p t;   ΔR = Exp(φ) ~ IGSO(3)(ε_t = α_q t / 2)
//   Coupling::Decoupled (ours): p_t = p0 + Δp (wrist frame),  R_t = R0 ΔR;
//   Coupling::SE3 (paper Eq. 4): g_t = g0 ∘ Exp(Δp, φ): p_t = p0 + R0 J_l(φ) Δp, R_t = R0 ΔR.
//   scores: s_p = -Δp / σ_t² (w.r.t. Δp: the wrist frame, or the twist's for SE3);
//   body-frame rotational score s_R = igso3::score(φ, ε_t).
//   ScoreTarget::Scaled (ours): targets σ_t·s_p and σ_R·s_R with σ_R² = 2 ε_t (the small-ε
//   variance of the IGSO(3) rotation vector), so every t contributes O(1): the loss
//   ‖net - σ s‖² equals the σ²-weighted score-matching loss (Song & Ermon's λ(t) = σ²); the
//   sampler divides by σ. ScoreTarget::Raw (the paper's L_score): the targets are the scores.
#pragma once

#include <ATen/ATen.h>

#include "generative/options.hpp"
#include "geometry/r3so3.hpp"

namespace hgf::generative {

// x0 ~ the prior: p [B, 3] ~ N(0, σ_p² I), R [B, 3, 3] Haar-uniform or IGSO(3)(rot_eps).
r3so3::Pose sample_prior(int64_t B, const PriorOptions& o, const at::TensorOptions& opts,
                         c10::optional<at::Generator> gen = c10::nullopt);

// PathSample of the flow: state at t and the velocity targets.
struct FlowSample {
  r3so3::Pose x_t;          // the state at t: p [B, 3], R [B, 3, 3]
  at::Tensor t;             // [B]
  r3so3::Tangent velocity;  // the targets: v = dp/dt [B, 3] (wrist frame), w = ω [B, 3] (body)
};
FlowSample flow_path(const r3so3::Pose& x0, const r3so3::Pose& x1, const at::Tensor& t,
                     Coupling coupling = Coupling::Decoupled);

// HOGraspDiff's variance-exploding noise, the one definition the path (training) and the
// sampler share:  σ_p(t) = √(α_p t),  ε(t) = clamp(α_q t / 2, igso3::kMinEps, igso3::kMaxEps)
// (the range in which IGSO(3) is evaluated accurately),  σ_R(t) = √(2 ε(t)).
class ScoreSchedule {
 public:
  explicit ScoreSchedule(const ScoreOptions& o);  // throws unless α_p, α_q > 0
  double sigma_p(double t) const;
  double eps(double t) const;
  double sigma_r(double t) const;
  at::Tensor sigma_p(const at::Tensor& t) const;  // elementwise, t [B]
  at::Tensor eps(const at::Tensor& t) const;
  at::Tensor sigma_r(const at::Tensor& t) const;
  // The unscaled scores from the network's output at times t [B] (or one t): divided by
  // (σ_p, σ_R) for ScoreTarget::Scaled, unchanged for Raw.
  r3so3::Tangent scores(const r3so3::Tangent& output, const at::Tensor& t) const;
  r3so3::Tangent scores(const r3so3::Tangent& output, double t) const;
  const ScoreOptions& options() const { return o_; }

 private:
  ScoreOptions o_;
};

struct ScoreSample {
  r3so3::Pose x_t;              // the perturbed state: p [B, 3], R [B, 3, 3]
  at::Tensor t;                 // [B]
  at::Tensor sigma_p, sigma_r;  // [B]: translation std, √(2 ε_t)
  // The network's regression target (σ-scaled or raw scores, ScoreOptions::target) and the
  // unscaled scores, [B, 3] each.
  r3so3::Tangent target, score;
};
// N training noise levels in [o.t_min, 1] drawn as o.t_schedule, [N] float (options.hpp):
//   Uniform: t = t_min + (1 − t_min) u;  UniformSigma: √t = √t_min + (1 − √t_min) u;
//   LogUniform: t = t_min^(1 − u);  u ~ U[0, 1) from gen.
at::Tensor score_times(int64_t N, const ScoreOptions& o,
                       c10::optional<at::Generator> gen = c10::nullopt);

// Perturbs the clean grasps x (p [B, 3], R [B, 3, 3]) at times t [B], coupled as o.coupling.
ScoreSample score_perturb(const r3so3::Pose& x, const at::Tensor& t, const ScoreOptions& o,
                          c10::optional<at::Generator> gen = c10::nullopt);

}  // namespace hgf::generative
