// Rotation representations and conversions between them (batched, autograd-friendly).
//
// Conventions, stated once for the whole project (docs/frames.md draws them):
//  * Unit quaternions are [..., 4] in the order (w, x, y, z): scalar first, Hamilton product
//    (i*j = k), active rotation x' = q x q*. q and -q are the same rotation; every function
//    that returns a quaternion returns the representative with w >= 0.
//  * Rotation matrices are [..., 3, 3], acting on column vectors: x' = R x.
//  * Rotation vectors ("axis-angle") are [..., 3]: phi = angle * unit axis, angle in radians,
//    R = Exp(phi) (so3.hpp).
//  * The 6D representation (Zhou et al., CVPR 2019) is [..., 6] = (first column of R,
//    second column of R); Gram-Schmidt recovers R from any non-degenerate 6-vector.
// Any leading batch shape "..." is accepted; float32 and float64 are supported.
#pragma once

#include <ATen/core/Tensor.h>

namespace hgf::quat {

// Hamilton product q1 ⊗ q2 ([..., 4] x [..., 4] -> [..., 4]); broadcasts leading dims.
at::Tensor multiply(const at::Tensor& q1, const at::Tensor& q2);
// Conjugate (= inverse for unit quaternions).
at::Tensor conjugate(const at::Tensor& q);
// q / |q|, then flipped to w >= 0.
at::Tensor normalize(const at::Tensor& q);
// Unit quaternion -> rotation matrix; q need not be normalised (it is, internally).
at::Tensor to_matrix(const at::Tensor& q);
// Rotation matrix -> unit quaternion (w >= 0), Shepperd's method: the component with the
// largest magnitude is recovered first, so the result is accurate for every angle.
at::Tensor from_matrix(const at::Tensor& R);
// Rotation vector <-> unit quaternion: q = (cos(θ/2), sin(θ/2) u). to_rotvec returns |phi| <= π.
at::Tensor from_rotvec(const at::Tensor& phi);
at::Tensor to_rotvec(const at::Tensor& q);

}  // namespace hgf::quat

namespace hgf::rot6d {

// [..., 3, 3] -> [..., 6]: the first two columns.
at::Tensor from_matrix(const at::Tensor& R);
// [..., 6] -> [..., 3, 3]: Gram-Schmidt on the two columns, third column = b1 x b2.
at::Tensor to_matrix(const at::Tensor& d6);

}  // namespace hgf::rot6d
