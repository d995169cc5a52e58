// SE(3): rigid transforms as [..., 4, 4] homogeneous matrices (float32/float64, any batch,
// differentiable). Naming: T_a_b maps coordinates in frame b into frame a, so
// T_a_c = compose(T_a_b, T_b_c) and x_a = act(T_a_b, x_b).
// Tangent vectors ξ = (ρ, φ) are [..., 6], translation part first ([Solà] §D, as manif).
#pragma once

#include <ATen/core/Tensor.h>

#include "geometry/pose_io.hpp"

namespace hgf::se3 {

// From R [..., 3, 3] and p [..., 3] (broadcast) to T [..., 4, 4].
at::Tensor from_rt(const at::Tensor& R, const at::Tensor& p);
at::Tensor rotation(const at::Tensor& T);     // [..., 3, 3] view
at::Tensor translation(const at::Tensor& T);  // [..., 3] view

at::Tensor compose(const at::Tensor& T1, const at::Tensor& T2);  // T1 T2
at::Tensor inverse(const at::Tensor& T);                         // (Rᵀ, -Rᵀ p)
at::Tensor act(const at::Tensor& T, const at::Tensor& x);        // R x + p, x [..., 3]

// Exp: ξ = (ρ, φ) -> (Exp(φ), Jl(φ) ρ), [Solà] Eq. (172); Log: its inverse,
// ρ = Jl(φ)⁻¹ p with Jl⁻¹ from so3::ljac_inv ([Solà] Eq. (146)).
at::Tensor exp(const at::Tensor& xi);
at::Tensor log(const at::Tensor& T);

// T ⊕ ξ = T Exp(ξ) (body frame). This is the paper's group product Eq. (4): the translation
// moves by R_t Jl(Log ΔR) Δp and the rotation by q_t ⊗ Δq.
at::Tensor rplus(const at::Tensor& T, const at::Tensor& xi);
at::Tensor rminus(const at::Tensor& T1, const at::Tensor& T0);  // Log(T0⁻¹ T1)

// 6x6 adjoint [[R, hat(p) R], [0, R]] for ξ = (ρ, φ): T Exp(ξ) T⁻¹ = Exp(Ad_T ξ).
at::Tensor adjoint(const at::Tensor& T);

at::Tensor identity(at::IntArrayRef batch, const at::TensorOptions& opts);

// Poses [M, 4, 4] (any float dtype) as Eigen float64 matrices, in one copy.
PoseSet to_pose_set(const at::Tensor& T);

}  // namespace hgf::se3
