// hand/: parametric hand models with MANO's interface. Both implementations, the real MANO
// layer (mano.hpp) and the bundled licence-free ProceduralHand (procedural.hpp), are linear
// blend skinning over the same data layout (LbsData), so everything written against HandModel
// runs unchanged on either.
//
// Conventions (metres, right hand; see docs/frames.md and docs/hand.md):
//  * pose θ: 15 finger joints × axis-angle (45) or [B, 15, 3, 3] matrices, in MANO joint order
//    (index 1-3, middle 4-6, little 7-9, ring 10-12, thumb 13-15), each relative to the rest
//    pose of the model (flat hand) and expressed in the rest-pose-aligned parent frame;
//  * shape β: 10 coefficients; global orientation ω rotates about the root (wrist) joint;
//  * the wrist frame W has its origin at the root joint and the axes of the model's canonical
//    frame: T_out_wrist = (R_ω, J_0(β) + t). Grasps are generated in W.
//  * e_app = (0, 1, 0) in W is the palm's approach axis (the paper's guidance axis).
//  * a left hand is a right hand mirrored by x -> -x (mirror_* below), in both directions.
#pragma once

#include <Eigen/Core>

#include <ATen/core/Tensor.h>

#include <array>
#include <string>
#include <vector>

#include "hand/layout.hpp"

namespace hgf::hand {

// CPF's A-MANO layout: per finger three regions proximal -> distal (0-2 thumb, 3-5 index,
// 6-8 middle, 9-11 ring, 12-14 little) and two palm regions (15, 16). The paper says "16
// regions"; the published assignment file has 17 ids, which is what we use.
inline constexpr int64_t kNumRegions = 17;
// The palm's regions: the part of the hand that moves rigidly with the wrist (no finger joint
// between them), what the rigid ICP refinement registers with `icp_rigid_vertices = palm`, and
// after the whole hand with `hand-then-palm` (the default).
inline constexpr bool is_palm_region(int64_t r) {
  return r == 15 || r == 16;
}

// 21 keypoints in OpenPose order (wrist; thumb, index, middle, ring, little, each MCP, PIP,
// DIP, TIP) as indices into [16 kinematic joints, 5 fingertips (thumb..little)].
inline constexpr std::array<int64_t, 21> kOpenPoseOrder = {0, 13, 14, 15, 16, 1,  2, 3, 17, 4, 5,
                                                           6, 18, 10, 11, 12, 19, 7, 8, 9,  20};

struct HandInput {
  at::Tensor pose;           // [B, 45] axis-angle or [B, 15, 3, 3]; with PCA: [B, n_comps]
  at::Tensor shape;          // [B, 10]
  at::Tensor global_orient;  // optional: [B, 3] axis-angle or [B, 3, 3]; identity if undefined
  at::Tensor transl;         // optional: [B, 3] metres; zero if undefined
};

struct HandOutput {
  at::Tensor vertices;     // [B, 778, 3] metres, in the output frame
  at::Tensor joints;       // [B, 16, 3] kinematic joints, MANO order
  at::Tensor keypoints;    // [B, 21, 3] OpenPose order
  at::Tensor T_out_wrist;  // [B, 4, 4] wrist frame -> output frame
};

// The constant arrays of a skinned hand, in MANO's layout (float64 on the CPU).
struct LbsData {
  at::Tensor v_template;                // [778, 3]
  at::Tensor shapedirs;                 // [778, 3, 10]
  at::Tensor posedirs;                  // [778, 3, 135], pose feature = (R_j - I) for j = 1..15
  at::Tensor J_regressor;               // [16, 778]
  at::Tensor weights;                   // [778, 16] skinning weights, rows sum to 1
  std::vector<int64_t> parents;         // [16], parents[0] = -1
  at::Tensor faces;                     // [F, 3] int64, counter-clockwise seen from outside
  at::Tensor regions;                   // [778] int64 in [0, 17)
  at::Tensor hands_components;          // [45, 45] PCA basis (rows)
  at::Tensor hands_mean;                // [45]
  std::array<int64_t, 5> fingertips{};  // vertex ids, thumb..little
};

struct HandOptions {
  bool use_pca = false;  // pose is [B, num_pca_comps] PCA coefficients
  int64_t num_pca_comps = 45;
  bool add_mean = false;  // add hands_mean to the pose (MANO's flat_hand_mean = !add_mean)
};

class HandModel {
 public:
  virtual ~HandModel() = default;
  virtual std::string name() const = 0;

  // Batched LBS; differentiable in pose, shape, global_orient, transl. Throws hgf::Error
  // naming the field on a wrong shape, dtype or a non-finite value.
  HandOutput forward(const HandInput& in) const;
  // Rest-pose vertices for shape β [B, 10] (no articulation, no global transform).
  at::Tensor shaped_vertices(const at::Tensor& shape) const;

  const LbsData& data() const { return data_; }
  const HandOptions& options() const { return opts_; }
  // Palm approach axis e_app in the wrist frame.
  at::Tensor approach_axis() const;

 protected:
  HandModel(LbsData data, HandOptions opts);
  LbsData data_;
  HandOptions opts_;
  bool has_pose_blend_ = true;
};

// Left/right mirroring by the reflection M = diag(-1, 1, 1): points x -> Mx, rotations
// R -> M R M (axis-angle (x, y, z) -> (x, -y, -z)), transforms T -> M T M. Each is its own
// inverse.
at::Tensor mirror_points(const at::Tensor& x);     // [..., 3]
at::Tensor mirror_rotvec(const at::Tensor& phi);   // [..., 3]
at::Tensor mirror_matrix(const at::Tensor& R);     // [..., 3, 3]
at::Tensor mirror_transform(const at::Tensor& T);  // [..., 4, 4]
// Mirrors a whole HandInput (pose, global orientation, translation); PCA poses are refused.
HandInput mirror_input(const HandInput& in);

// The model's faces as an Eigen matrix [F, 3] (counter-clockwise seen from outside), what the
// depth registration (render/icp.hpp camera_facing) reads.
Eigen::MatrixX3i faces_matrix(const HandModel& hand);
// Per vertex: does it belong to a palm region (is_palm_region)? [778].
std::vector<bool> palm_vertices(const HandModel& hand);

}  // namespace hgf::hand
