// SO(3): the rotation group, batched on torch tensors (float32/float64, any leading shape
// "...", differentiable). The API mirrors manif: exp, log, compose, inverse, act, rjac, ljac,
// rplus/rminus. Equation numbers cite Solà, Deray, Atchuthan, "A micro Lie theory for state
// estimation in robotics" (arXiv:1812.01537), referred to as [Solà].
//
// Tangent convention: phi ∈ R³ ≅ so(3) via hat(); perturbations are right (body-frame)
// unless a name says "left": R ⊕ τ = R Exp(τ), R1 ⊖ R0 = Log(R0ᵀ R1).
#pragma once

#include <ATen/core/Generator.h>
#include <ATen/core/Tensor.h>
#include <c10/util/Optional.h>

namespace hgf::so3 {

// [..., 3] -> [..., 3, 3] skew-symmetric matrix, hat(a) b = a x b. [Solà] Ex. 3.
at::Tensor hat(const at::Tensor& phi);
// [..., 3, 3] -> [..., 3]: inverse of hat (reads the skew part, (M - Mᵀ)/2).
at::Tensor vee(const at::Tensor& M);

// Exp: [..., 3] rotation vector -> [..., 3, 3]; Rodrigues, [Solà] Eq. (132):
//   R = I + (sin θ / θ) hat(φ) + ((1 - cos θ) / θ²) hat(φ)², θ = |φ|,
// with Taylor branches near θ = 0.
at::Tensor exp(const at::Tensor& phi);
// Log: [..., 3, 3] -> [..., 3] with |φ| ∈ [0, π]; the inverse of Eq. (132). Computed through
// the quaternion (Shepperd + atan2), which is stable both near θ = 0 and near θ = π, where
// the textbook acos((tr R - 1)/2) form loses all precision.
at::Tensor log(const at::Tensor& R);

at::Tensor compose(const at::Tensor& R1, const at::Tensor& R2);  // R1 R2
at::Tensor inverse(const at::Tensor& R);                         // Rᵀ
at::Tensor act(const at::Tensor& R, const at::Tensor& x);        // R x, x [..., 3]
at::Tensor rplus(const at::Tensor& R, const at::Tensor& tau);    // R Exp(τ), [Solà] Eq. (25)
// The same R Exp(τ), as one loop over the rows when R and τ are contiguous CPU float32/64
// tensors with nothing to differentiate (else rplus): equal to rplus to rounding, not to the
// bit. For the solvers' steps (~25 tensor operations a step otherwise); the training paths keep
// rplus, so training draws what it always drew.
at::Tensor rplus_fast(const at::Tensor& R, const at::Tensor& tau);
at::Tensor rminus(const at::Tensor& R1, const at::Tensor& R0);  // Log(R0ᵀ R1), Eq. (26)
at::Tensor identity(at::IntArrayRef batch, const at::TensorOptions& opts);

// Jacobians, all [..., 3] -> [..., 3, 3]:
//   Exp(φ + δ) ≈ Exp(φ) Exp(Jr(φ) δ)  and  Exp(φ + δ) ≈ Exp(Jl(φ) δ) Exp(φ).
at::Tensor rjac(const at::Tensor& phi);      // [Solà] Eq. (143)
at::Tensor rjac_inv(const at::Tensor& phi);  // [Solà] Eq. (144)
at::Tensor ljac(
    const at::Tensor& phi);  // [Solà] Eq. (145): I + (1-cos θ)/θ² hat + (θ-sin θ)/θ³ hat²
at::Tensor ljac_inv(
    const at::Tensor& phi);  // [Solà] Eq. (146): I - ½hat + (1/θ² - cot(θ/2)/(2θ)) hat²

// Rotation angle |Log(R)| ∈ [0, π], [..., 3, 3] -> [...].
at::Tensor angle(const at::Tensor& R);
// Geodesic distance |Log(R1ᵀ R2)|, [...].
at::Tensor distance(const at::Tensor& R1, const at::Tensor& R2);

// Nearest rotation in the Frobenius norm (SVD with det fix): re-normalises matrices that
// drifted through float arithmetic or came from a file.
at::Tensor orthonormalize(const at::Tensor& M);

// Haar-uniform random rotations [batch..., 3, 3]: normalised 4D Gaussians are uniform on S³,
// and S³ -> SO(3) pushes the uniform measure to the Haar measure.
at::Tensor random(at::IntArrayRef batch, const at::TensorOptions& opts,
                  c10::optional<at::Generator> gen = c10::nullopt);

}  // namespace hgf::so3
