// The decoupled product manifold R³ × SO(3) on which HOGraspFlow's flow matching runs (paper
// Eq. 6-7): translation and rotation are interpolated and updated independently, unlike the
// coupled SE(3) product of se3::rplus (paper Eq. 4).
//
// A pose is the pair (p [..., 3], R [..., 3, 3]); the same numbers as T = se3::from_rt(R, p).
// A tangent is (v [..., 3], w [..., 3]): w is always a body-frame rotation increment,
// R ⊕ w = R Exp(w). The frame of the translation increment v is stated by TranslationFrame.
#pragma once

#include <ATen/core/Tensor.h>

namespace hgf::r3so3 {

struct Pose {
  at::Tensor p;  // [..., 3] position in the parent frame (metres, or normalised units)
  at::Tensor R;  // [..., 3, 3] orientation, parent <- body
};

struct Tangent {
  at::Tensor v;  // [..., 3] translation increment, in the frame named by TranslationFrame
  at::Tensor w;  // [..., 3] body-frame rotation increment (radians)
};

enum class TranslationFrame {
  Parent,  // v is expressed in the parent frame: p' = p + v
  Body,  // v is expressed in the pose's own frame: p' = p + R v (paper Eq. 6, Δp = R0ᵀ(p1 - p0))
};

// g ⊕ (v, w) = (p + F v, R Exp(w)) with F = I (Parent) or R (Body).
Pose rplus(const Pose& g, const Tangent& d, TranslationFrame frame);
// g1 ⊖ g0 = (F⁻¹ (p1 - p0), Log(R0ᵀ R1)), the inverse of rplus: paper Eq. (6).
Tangent rminus(const Pose& g1, const Pose& g0, TranslationFrame frame);
// The geodesic from g0 to g1 at time t ∈ [0, 1] ([...], broadcast): p0 + t (p1 - p0),
// R0 Exp(t Log(R0ᵀ R1)) — the flow-matching probability path of paper Eq. (7).
Pose interpolate(const Pose& g0, const Pose& g1, const at::Tensor& t);

// Geodesic distance sqrt(w_rot² |Log(R1ᵀ R2)|² + |p1 - p2|²) [...]; metres and radians 1:1
// by default (EquiGraspFlow's EMD cost). Differentiable, also at g1 = g2 (gradient 0).
at::Tensor distance(const Pose& g1, const Pose& g2, double rot_weight = 1.0);
at::Tensor rotation_distance(const Pose& g1, const Pose& g2);     // |Log(R1ᵀ R2)|
at::Tensor translation_distance(const Pose& g1, const Pose& g2);  // |p1 - p2|

Pose from_matrix(const at::Tensor& T);  // [..., 4, 4] -> Pose
at::Tensor to_matrix(const Pose& g);    // Pose -> [..., 4, 4]

}  // namespace hgf::r3so3
