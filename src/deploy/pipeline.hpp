// One hand of one camera frame through the whole deployment path (paper "Deployment"):
//   WiLoR crop of the RGB frame (mirrored for a left hand) -> perception + sampling in the wrist
//   frame -> T_cam_wrist from the WiLoR outputs -> Z-only ICP against the depth inside the box ->
//   grasps in the camera frame. Frames and the left-hand convention: deploy/frames.hpp.
#pragma once

#include <torch/torch.h>

#include <optional>
#include <string>
#include <vector>

#include "deploy/frames.hpp"
#include "deploy/inputs.hpp"
#include "eval/ranking.hpp"
#include "hand/hand_model.hpp"
#include "model/grasp_model.hpp"
#include "render/icp.hpp"
#include "render/image_io.hpp"
#include "sampling/grasp_sampler.hpp"

namespace hgf::deploy {

struct InferOptions {
  sampling::SamplerOptions sampler;  // 100 grasps, flow Euler 40 / diffusion EM 100
  double crop_rescale = 2.0;         // WiLoR's demo value
  int crop_size = 224;               // the crop side the training data used (synth default)
  bool icp = true;                   // Z-only ICP when depth is given
  render::ZIcpOptions icp_options;
  // After the Z-only ICP, the rigid refinement of the hand to the depth (render/icp.hpp,
  // rigid_icp): corrects the reconstructed wrist's rotation too. Not in the paper (false: its
  // Z-only ICP); on by default since it lifted simulated RGB-D success@10 through the estimated
  // wrist from 47 to 84 % on validation and 53 to 82 % on the test split (docs/evaluation.md,
  // "The estimated wrist").
  bool icp_rigid = true;
  // The vertices it registers (render::RigidVertices): every camera-facing one, then the
  // palm's from there (HandThenPalm, the default); every one (Hand); the palm's alone (Palm:
  // measured worse, docs/evaluation.md). Its restarts: rigid_options.restart_angle (25° by
  // default), on the whole hand.
  render::RigidVertices icp_rigid_vertices = render::RigidVertices::HandThenPalm;
  render::RigidIcpOptions rigid_options;
  eval::RankOptions rank;
  labels::Gripper gripper = labels::default_gripper();
  double scene_radius = 0.3;  // m around the hand: depth points used for widths and collisions
  int scene_stride = 1;       // every pixel: a stride of 2 missed the few points of grazing grasps
};

// Ranking compares every pair of a hand's grasps (8 bytes each): refuses, naming `where` (the
// option as its caller spells it), a count whose matrix is above limits::kMemoryBudget.
void check_rank_memory(int64_t grasps, const std::string& where);

// Wall-clock milliseconds per stage of infer_hand.
struct StageTimes {
  double crop = 0, backbone = 0, encoder = 0, sampling = 0, icp = 0, ranking = 0;
  double total() const { return crop + backbone + encoder + sampling + icp + ranking; }
};

struct HandResult {
  HandDetection detection;
  render::CropBox crop;
  Eigen::Matrix4d T_cam_wrist_input = Eigen::Matrix4d::Identity();  // from WiLoR, before ICP
  Eigen::Matrix4d T_cam_wrist = Eigen::Matrix4d::Identity();        // after the ICP (and rigid)
  render::ZIcpReport icp;
  std::string icp_status;        // "applied", "skipped: no depth", or the refusal reason
  render::RigidIcpReport rigid;  // InferOptions::icp_rigid's refinement
  std::string rigid_status;      // "" (not asked for), "applied", "skipped: …", "refused: …"
  render::RigidIcpReport palm;   // HandThenPalm's registration of the palm after the hand's
  std::string palm_status;       // "" (not asked for), "applied", "skipped: …", "refused: …"
  std::vector<Eigen::Matrix4d> T_wrist_grasp;  // network frame (right-hand wrist)
  std::vector<Eigen::Matrix4d> T_cam_grasp;    // real camera frame
  std::vector<float> contact;                  // [778] probabilities
  std::vector<float> class_probs;              // [33], index = GRASP id - 1
  Eigen::MatrixX3d vertices_cam;               // [778, 3] hand mesh in the camera, after ICP
  Eigen::MatrixX3i faces;                      // counter-clockwise seen from outside
  eval::Ranking ranking;                       // scores per grasp + kept order
  int64_t scene_points = 0;  // depth points within scene_radius of the hand (0 without depth)
  int64_t hand_points = 0;   // of them, the hand's (RankOptions::hand_clearance): not obstacles
  StageTimes times;
};

// The ImageNet-normalised [1, 3, S, S] crop the network sees (mirrored for a left hand).
torch::Tensor network_crop(const render::Image& rgb, const render::CropBox& crop, int size,
                           bool mirror);

// Depth points within `radius` metres of `centre` (camera frame), every `stride`-th pixel.
std::vector<Eigen::Vector3d> points_near(const render::DepthImage& depth,
                                         const render::Intrinsics& K, const Eigen::Vector3d& centre,
                                         double radius, int stride = 1);

HandResult infer_hand(model::GraspModel& m, const hand::HandModel& hand, const render::Image& rgb,
                      const render::DepthImage* depth, const render::Intrinsics& K,
                      const HandDetection& d, const InferOptions& o);

}  // namespace hgf::deploy
