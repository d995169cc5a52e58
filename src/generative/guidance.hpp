// Sampling-time guidance on the rotational field (paper "Guidance-based sampling"):
//   * approach guidance: c_t = ⟨R_t e_a, e_app⟩, the cosine between the gripper's approach axis
//     e_a (z of frame G, labels/gripper.hpp) mapped into the wrist frame and the hand's palm axis
//     e_app (hand/hand_model.hpp); where c_t < θ_thr the rotational field gets + λ_gd ∇^L c_t;
//   * classifier-free guidance: f = (1 - w) f_uncond + w f_cond.
#pragma once

#include <ATen/ATen.h>

#include <array>

#include "generative/solvers.hpp"

namespace hgf::generative {

struct ApproachGuidance {
  bool enabled = true;
  double threshold = 0.8;                        // θ_thr: guide only poses with c_t below it
  double weight = 1e-3;                          // λ_gd (the paper's Fig. 5 value)
  std::array<double, 3> palm_axis{0, 1, 0};      // e_app, wrist frame
  std::array<double, 3> approach_axis{0, 0, 1};  // e_a, gripper frame
};

// c = ⟨R e_a, e_app⟩ for R [N, 3, 3] -> [N].
at::Tensor approach_alignment(const at::Tensor& R, const ApproachGuidance& g);
// Left-trivialised (body-frame) gradient of c: for R Exp(τ), dc/dτ = e_a × (Rᵀ e_app), [N, 3].
// (R Exp(τ) e_a ≈ R (e_a + τ × e_a), so dc = ⟨τ × e_a, Rᵀ e_app⟩ = ⟨τ, e_a × Rᵀ e_app⟩.)
at::Tensor approach_gradient(const at::Tensor& R, const ApproachGuidance& g);
// w + λ ∇^L c · 1[c < θ_thr] (w unchanged when disabled).
at::Tensor apply_approach_guidance(const at::Tensor& w, const at::Tensor& R,
                                   const ApproachGuidance& g);

// (1 - w) uncond + w cond, both components.
r3so3::Tangent cfg_combine(const r3so3::Tangent& cond, const r3so3::Tangent& uncond, double w);

}  // namespace hgf::generative
