// Where an evaluation puts the generated grasps on the object (EvalOptions::wrist).
//
// The networks generate T_wrist_grasp in the wrist frame of the hand they read: the estimate W′
// (data/hand_noise.hpp), not the true wrist W the labels and the object live in. A deployment
// maps them into the camera with the reconstructed wrist, T_cam_grasp = T_cam_W′ · T_W′_grasp
// (deploy/pipeline.cpp), so on the object they land at
//     T_W_grasp = T_W_W′ · T_W′_grasp,   T_W_W′ = T_cam_W⁻¹ · T_cam_W′,
// the wrist estimate's error carried into every grasp. Two placements:
//   * Wrist::True — T_W_W′ = I: the grasps read as if the estimate's wrist were the true one (the
//     paper's metrics in the wrist frame; every committed success@k before 2026-12-23);
//   * Wrist::Estimated — what infer does: without depth (RGB) the reconstructed wrist as it is;
//     with the depth crop (RGB-D) after the Z-only ICP (render/icp.hpp) of the estimated hand's
//     camera-facing vertices against the crop's depth inside the visible hand's box (infer's
//     detection box: example frames draw it around the hand's pixels), infer's options; with
//     `rigid` also the rigid refinement (render/icp.hpp, rigid_icp) that corrects rotation.
// Frames: T_a_b maps b into a; metres, radians.
#pragma once

#include <Eigen/Core>

#include <string>
#include <vector>

#include "data/sample.hpp"
#include "render/camera.hpp"
#include "render/icp.hpp"

namespace hgf::hand {
class HandModel;
}

namespace hgf::eval {

enum class Wrist { True, Estimated };
const char* wrist_name(Wrist w);  // "true" | "estimated"
// "true" or "estimated"; anything else an error naming `where` and the allowed values.
Wrist parse_wrist(const std::string& name, const std::string& where);

// The hand a deployment sees: the estimated hand (Sample::estimate's pose and shape through the
// hand model) in its own wrist frame W′, like the networks' grasps; the stored true vertices when
// the estimate is the truth. [778, 3] metres. The thumb–index template is placed on it, infer's
// ranking reads its contacts and drops the depth points near it, and estimated_wrist registers
// it to the depth.
Eigen::MatrixX3d estimated_hand_vertices(const hand::HandModel& hand_model, const data::Sample& s);

// The sample's S×S crop camera: the intrinsics of its image (Sample::K, image_size) cut to
// crop_box and resampled to S pixels (render::crop_intrinsics), the camera of Sample::depth.
render::Intrinsics crop_camera(const data::Sample& s, int S);

struct WristPlacement {
  Eigen::Matrix4d T_wrist_rgb = Eigen::Matrix4d::Identity();    // T_W_W′, as reconstructed
  Eigen::Matrix4d T_wrist_depth = Eigen::Matrix4d::Identity();  // T_W_W′ after the ICP
  render::ZIcpReport icp;        // applied = false (with the reason): T_wrist_depth = T_wrist_rgb
  render::RigidIcpReport rigid;  // the rigid refinement, when asked for (else not applied)
  render::RigidIcpReport palm;   // RigidVertices::HandThenPalm's palm registration (else not)
  // The estimate's error: the rotation angle of T_W_W′ (rad) and its translation (m), before
  // and after the ICP (the Z-only ICP moves no rotation; the rigid refinement does).
  double rotation_error = 0, translation_error = 0;
  double rotation_error_icp = 0, translation_error_icp = 0;
};

// Wrist::Estimated's placement for sample `s` (crop side S): `hand` the estimated hand's
// vertices in its own wrist frame W′ (778 × 3, metres), `faces` the hand model's
// (counter-clockwise, for the camera-facing test); `vertices` and `palm` (one flag per hand
// vertex, hand::palm_vertices; needed unless vertices is Hand) the vertices the rigid
// refinement registers (render::register_hand).
WristPlacement estimated_wrist(const data::Sample& s, int S, const Eigen::MatrixX3d& hand,
                               const Eigen::MatrixX3i& faces, const render::ZIcpOptions& icp = {},
                               const render::RigidIcpOptions* rigid = nullptr,
                               render::RigidVertices vertices = render::RigidVertices::Hand,
                               const std::vector<bool>* palm = nullptr);

}  // namespace hgf::eval
