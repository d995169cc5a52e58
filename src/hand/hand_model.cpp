#include "hand/hand_model.hpp"

#include <ATen/ATen.h>

#include "core/error.hpp"
#include "geometry/so3.hpp"

namespace hgf::hand {

namespace {

void check_finite(const at::Tensor& t, const std::string& field) {
  check(at::isfinite(t).all().item<bool>(), "hand input '" + field + "'",
        "contains NaN or Inf values");
}

void check_float(const at::Tensor& t, const std::string& field) {
  check(t.scalar_type() == at::kFloat || t.scalar_type() == at::kDouble,
        "hand input '" + field + "'",
        "expected float32 or float64, got " + std::string(c10::toString(t.scalar_type())));
}

std::string shape_str(const at::Tensor& t) {
  return c10::str(t.sizes());
}

// [B, 3] axis-angle or [B, 3, 3] matrices -> [B, 3, 3].
at::Tensor as_rotation(const at::Tensor& t, int64_t B, const std::string& field) {
  check_float(t, field);
  check_finite(t, field);
  if (t.dim() == 2 && t.size(0) == B && t.size(1) == 3) return so3::exp(t);
  if (t.dim() == 3 && t.size(0) == B && t.size(1) == 3 && t.size(2) == 3) return t;
  throw Error("hand input '" + field + "': expected [" + std::to_string(B) +
              ", 3] axis-angle or [" + std::to_string(B) + ", 3, 3] rotation matrices, got " +
              shape_str(t));
}

}  // namespace

HandModel::HandModel(LbsData data, HandOptions opts) : data_(std::move(data)), opts_(opts) {
  has_pose_blend_ = data_.posedirs.abs().max().item<double>() > 0;
  check(opts_.num_pca_comps >= 1 && opts_.num_pca_comps <= kPoseDim, "hand options",
        "num_pca_comps must be in [1, 45], got " + std::to_string(opts_.num_pca_comps));
}

at::Tensor HandModel::approach_axis() const {
  return at::tensor({0.0, 1.0, 0.0}, at::TensorOptions().dtype(at::kDouble));
}

at::Tensor HandModel::shaped_vertices(const at::Tensor& shape) const {
  const auto dt = shape.scalar_type();
  const auto S = data_.shapedirs.to(dt).reshape({kNumVerts * 3, kShapeDim});
  return data_.v_template.to(dt) + at::matmul(shape, S.t()).view({-1, kNumVerts, 3});
}

HandOutput HandModel::forward(const HandInput& in) const {
  check(in.pose.defined(), "hand input 'pose'", "is missing");
  check(in.shape.defined(), "hand input 'shape'", "is missing");
  check_float(in.pose, "pose");
  check_float(in.shape, "shape");
  const int64_t B = in.pose.size(0);
  check(in.shape.dim() == 2 && in.shape.size(0) == B && in.shape.size(1) == kShapeDim,
        "hand input 'shape'",
        "expected [" + std::to_string(B) + ", 10], got " + shape_str(in.shape));
  check_finite(in.pose, "pose");
  check_finite(in.shape, "shape");
  const auto dt = in.pose.scalar_type();
  const auto opts = in.pose.options();

  // Articulation: 15 rotation matrices [B, 15, 3, 3].
  at::Tensor rots;
  if (opts_.use_pca) {
    check(in.pose.dim() == 2 && in.pose.size(1) == opts_.num_pca_comps, "hand input 'pose'",
          "expected [" + std::to_string(B) + ", " + std::to_string(opts_.num_pca_comps) +
              "] PCA coefficients, got " + shape_str(in.pose));
    auto aa = at::matmul(in.pose, data_.hands_components.to(dt).narrow(0, 0, opts_.num_pca_comps));
    if (opts_.add_mean) aa = aa + data_.hands_mean.to(dt);
    rots = so3::exp(aa.view({B, 15, 3}));
  } else if (in.pose.dim() == 2 && in.pose.size(1) == kPoseDim) {
    auto aa = in.pose;
    if (opts_.add_mean) aa = aa + data_.hands_mean.to(dt);
    rots = so3::exp(aa.view({B, 15, 3}));
  } else if (in.pose.dim() == 4 && in.pose.size(1) == 15 && in.pose.size(2) == 3 &&
             in.pose.size(3) == 3) {
    check(!opts_.add_mean, "hand input 'pose'",
          "rotation-matrix poses cannot be combined with add_mean (the mean is axis-angle)");
    rots = in.pose;
  } else {
    throw Error("hand input 'pose': expected [" + std::to_string(B) + ", 45] axis-angle or [" +
                std::to_string(B) + ", 15, 3, 3] rotation matrices, got " + shape_str(in.pose));
  }
  const auto R0 = in.global_orient.defined()
                      ? as_rotation(in.global_orient, B, "global_orient").to(dt)
                      : at::eye(3, opts).expand({B, 3, 3});
  at::Tensor t = at::zeros({B, 1, 3}, opts);
  if (in.transl.defined()) {
    check_float(in.transl, "transl");
    check(in.transl.dim() == 2 && in.transl.size(0) == B && in.transl.size(1) == 3,
          "hand input 'transl'",
          "expected [" + std::to_string(B) + ", 3], got " + shape_str(in.transl));
    check_finite(in.transl, "transl");
    t = in.transl.to(dt).unsqueeze(1);
  }

  // Shape and pose blend shapes, joint regression.
  const auto v_shaped = shaped_vertices(in.shape.to(dt));
  const auto J = at::matmul(data_.J_regressor.to(dt), v_shaped);  // [B, 16, 3]
  const auto I = at::eye(3, opts);
  const auto pose_feature = (rots - I).reshape({B, 15 * 9});
  const auto P = data_.posedirs.to(dt).reshape({kNumVerts * 3, 15 * 9});
  // The procedural hand has no pose correctives: skip its all-zero [135, 2334] GEMM.
  const auto v_posed = has_pose_blend_
                           ? v_shaped + at::matmul(pose_feature, P.t()).view({B, kNumVerts, 3})
                           : v_shaped;

  // Forward kinematics: G_j = G_parent(j) [R_j, J_j - J_parent(j)].
  const auto all_rots = at::cat({R0.unsqueeze(1), rots}, 1);  // [B, 16, 3, 3]
  std::vector<at::Tensor> GR(kNumJoints), Gt(kNumJoints);
  GR[0] = all_rots.select(1, 0);
  Gt[0] = J.select(1, 0);
  for (int64_t j = 1; j < kNumJoints; ++j) {
    const int64_t p = data_.parents[static_cast<size_t>(j)];
    GR[j] = at::matmul(GR[p], all_rots.select(1, j));
    Gt[j] = Gt[p] + at::matmul(GR[p], (J.select(1, j) - J.select(1, p)).unsqueeze(-1)).squeeze(-1);
  }
  const auto GRs = at::stack(GR, 1), Gts = at::stack(Gt, 1);  // [B,16,3,3], [B,16,3]
  // Skinning transforms relative to the rest joints: A_j x = G_R (x - J_j) + G_t.
  const auto At = Gts - at::matmul(GRs, J.unsqueeze(-1)).squeeze(-1);
  // Blend the 16 transforms per vertex as ONE GEMM: [778, 16] x [16, B*12] (a broadcast
  // batched matmul of the [778, 16] weights is ~10x slower on CPU).
  const auto G12 = at::cat({GRs.reshape({B, kNumJoints, 9}), At}, -1);  // [B, 16, 12]
  const auto blended =
      at::matmul(data_.weights.to(dt), G12.permute({1, 0, 2}).reshape({kNumJoints, B * 12}))
          .view({kNumVerts, B, 12})
          .permute({1, 0, 2});  // [B, 778, 12]
  const auto TR = blended.narrow(-1, 0, 9).reshape({B, kNumVerts, 3, 3});
  const auto Tt = blended.narrow(-1, 9, 3);
  const auto verts = at::matmul(TR, v_posed.unsqueeze(-1)).squeeze(-1) + Tt + t;
  const auto joints = Gts + t;

  const auto tip_idx =
      at::tensor(std::vector<int64_t>(data_.fingertips.begin(), data_.fingertips.end()),
                 at::TensorOptions().dtype(at::kLong));
  const auto all21 = at::cat({joints, verts.index_select(1, tip_idx)}, 1);
  const auto order = at::tensor(std::vector<int64_t>(kOpenPoseOrder.begin(), kOpenPoseOrder.end()),
                                at::TensorOptions().dtype(at::kLong));
  HandOutput out;
  out.vertices = verts;
  out.joints = joints;
  out.keypoints = all21.index_select(1, order);
  const auto T = at::cat({at::cat({R0, (J.select(1, 0) + t.squeeze(1)).unsqueeze(-1)}, -1),
                          at::cat({at::zeros({B, 1, 3}, opts), at::ones({B, 1, 1}, opts)}, -1)},
                         1);
  out.T_out_wrist = T;
  return out;
}

at::Tensor mirror_points(const at::Tensor& x) {
  return at::cat({-x.narrow(-1, 0, 1), x.narrow(-1, 1, 2)}, -1);
}
at::Tensor mirror_rotvec(const at::Tensor& phi) {
  return at::cat({phi.narrow(-1, 0, 1), -phi.narrow(-1, 1, 2)}, -1);
}
at::Tensor mirror_matrix(const at::Tensor& R) {
  const auto m = at::tensor({-1.0, 1.0, 1.0}, R.options());
  return R * m.unsqueeze(-1) * m;  // M R M
}
at::Tensor mirror_transform(const at::Tensor& T) {
  const auto m = at::tensor({-1.0, 1.0, 1.0, 1.0}, T.options());
  return T * m.unsqueeze(-1) * m;
}

HandInput mirror_input(const HandInput& in) {
  check(in.pose.defined() && ((in.pose.dim() == 2 && in.pose.size(1) == kPoseDim) ||
                              (in.pose.dim() == 4 && in.pose.size(1) == 15)),
        "mirror_input 'pose'",
        "expected [B, 45] axis-angle or [B, 15, 3, 3] matrices (PCA coefficients cannot be "
        "mirrored), got " +
            (in.pose.defined() ? c10::str(in.pose.sizes()) : std::string("nothing")));
  HandInput out = in;
  if (in.pose.dim() == 2) {
    out.pose = mirror_rotvec(in.pose.view({in.pose.size(0), 15, 3})).reshape(in.pose.sizes());
  } else {
    out.pose = mirror_matrix(in.pose);
  }
  if (in.global_orient.defined()) {
    out.global_orient = in.global_orient.dim() == 2 ? mirror_rotvec(in.global_orient)
                                                    : mirror_matrix(in.global_orient);
  }
  if (in.transl.defined()) out.transl = mirror_points(in.transl);
  return out;
}

Eigen::MatrixX3i faces_matrix(const HandModel& hand) {
  const auto ft = hand.data().faces.to(at::kLong).contiguous();
  Eigen::MatrixX3i F(ft.size(0), 3);
  const auto* f = ft.data_ptr<int64_t>();
  for (Eigen::Index i = 0; i < F.rows(); ++i)
    for (int a = 0; a < 3; ++a) F(i, a) = static_cast<int>(f[i * 3 + a]);
  return F;
}

std::vector<bool> palm_vertices(const HandModel& hand) {
  check(hand.data().regions.defined() && hand.data().regions.numel() > 0, "hand model",
        "it has no vertex regions, which the palm's vertices are read from: the rigid "
        "refinement's default, hand-then-palm, and palm register them (a MANO hand needs "
        "--regions; or register every vertex: --icp-rigid-vertices hand, serve's "
        "icp_rigid_vertices \"hand\")");
  const auto rt = hand.data().regions.to(at::kLong).contiguous();
  const auto* r = rt.data_ptr<int64_t>();
  std::vector<bool> palm(static_cast<size_t>(rt.numel()));
  for (size_t v = 0; v < palm.size(); ++v) palm[v] = is_palm_region(r[v]);
  return palm;
}

}  // namespace hgf::hand
