// generative/: the two training objectives of the paper on R³ × SO(3), as probability paths with
// tiny result structs (after facebookresearch/flow_matching). Poses are (p [B, 3], R [B, 3, 3]);
// p is in normalised wrist-frame units (model/grasp_model.hpp stores the statistics).
//
// HOGraspFlow (flow matching, decoupled; paper Eq. 8-9):
//   p_t = (1 - t) p0 + t p1,   R_t = R0 Exp(t ω),  ω = Log(R0ᵀ R1)   (body frame of R_t)
//   targets: dp/dt = p1 - p0, expressed in the WRIST frame (not the paper's R0 body frame: the
//   wrist frame is the frame the condition lives in, and the choice makes the translation field
//   independent of the rotation sample); dR/dt = R_t [ω]x, i.e. body velocity ω (constant).
// HOGraspDiff (score matching with IGSO(3); paper Eq. 3-5):
//   p_t = p0 + Δp, Δp ~ N(0, σ_t² I), σ_t² = α_p t;   R_t = R0 ΔR, ΔR ~ IGSO(3)(ε_t = α_q t / 2)
//   scores: ∇_p log = -Δp / σ_t²;  body-frame rotational score = igso3::score(Log ΔR, ε_t)
//   targets are SCALED scores σ_t·s_p and σ_R·s_R with σ_R² = 2 ε_t (the small-ε variance of the
//   IGSO(3) rotation vector), so every t contributes O(1): the loss ‖net - σ s‖² equals the
//   σ²-weighted score-matching loss (Song & Ermon's λ(t) = σ²). The sampler divides by σ.
#pragma once

#include <ATen/ATen.h>
#include "generative/options.hpp"

namespace hgf::generative {

struct Prior {
  at::Tensor p0;  // [B, 3]
  at::Tensor R0;  // [B, 3, 3]
};
Prior sample_prior(int64_t B, const PriorOptions& o, const at::TensorOptions& opts,
                   c10::optional<at::Generator> gen = c10::nullopt);

// PathSample of the flow: state at t and the velocity targets.
struct FlowSample {
  at::Tensor p_t, R_t, t;  // [B, 3], [B, 3, 3], [B]
  at::Tensor dp, omega;    // targets [B, 3] (wrist frame), [B, 3] (body frame)
};
FlowSample flow_path(const Prior& x0, const at::Tensor& p1, const at::Tensor& R1,
                     const at::Tensor& t);

struct ScoreSample {
  at::Tensor p_t, R_t, t;         // [B, 3], [B, 3, 3], [B]
  at::Tensor sigma_p, sigma_r;    // [B]: translation std, √(2 ε_t)
  at::Tensor target_p, target_r;  // scaled scores σ_p s_p, σ_r s_R, [B, 3]
  at::Tensor score_p, score_r;    // unscaled scores, [B, 3]
};
// Perturbs the clean grasps (p0 = p1_clean, R0 = R1_clean) at times t [B].
ScoreSample score_perturb(const at::Tensor& p, const at::Tensor& R, const at::Tensor& t,
                          const ScoreOptions& o, c10::optional<at::Generator> gen = c10::nullopt);

}  // namespace hgf::generative
