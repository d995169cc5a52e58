// One camera frame through deployment, as library calls (GraspGen's shape: inference is a call;
// the CLI's `infer`, the grasp server and the examples are thin callers of the same functions):
//   load_frame   the files of a frame, read and cross-checked before any network runs;
//   reconstruct_hands  a frame that lists hand boxes only, completed by a reconstructor;
//   infer_frame  every hand of the frame through infer_hand (deploy/pipeline.hpp);
//   infer_document / write_infer_outputs  the hograspflow.infer/1 document (grasps.json) and the
//                pictures next to it (overlay.png, scene.ply).
// Frames and units: deploy/frames.hpp (camera frame C, optional robot base B, metres).
#pragma once

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include <optional>
#include <string>
#include <vector>

#include "deploy/inputs.hpp"
#include "deploy/pipeline.hpp"
#include "deploy/reconstructor.hpp"
#include "hand/hand_model.hpp"
#include "model/grasp_model.hpp"
#include "render/image_io.hpp"

namespace hgf::deploy {

// Where a frame's inputs are. `hands` (reconstructions) or `boxes` (for a reconstructor); every
// other path but rgb and intrinsics may be empty.
struct FrameFiles {
  std::string rgb, depth, intrinsics, hands, boxes, extrinsics;
  double depth_unit = 1e-3;  // metres per count of a 16-bit depth PNG
};

struct Frame {
  render::Image rgb{0, 0};
  std::optional<render::DepthImage> depth;  // aligned with rgb, metres
  render::Intrinsics K;
  std::optional<Eigen::Matrix4d> T_base_cam;  // camera C -> robot base B
  HandsFile hands;                            // reconstructions, or boxes only (boxes_only)
  bool boxes_only = false;                    // the hands need a reconstructor
  FrameFiles files;                           // where it came from (the output document's "inputs")
};

// Reads every file and checks that they agree (image, depth and the hands file's image_size
// match the intrinsics; at least one hand). Errors name the file and field.
Frame load_frame(const FrameFiles& files);
// The agreement checks of load_frame, for a frame assembled some other way (the server).
void check_frame(const Frame& f);

// The sampler options a model folder ships (its sampler.json), or the defaults without one.
sampling::SamplerOptions model_sampler_options(const std::string& model_dir);
// The model folder's ranking.json (RankOptions::from_json; written by sweep-ranking
// --write-ranking), RankOptions' defaults when it has none: how infer, serve and eval rank.
eval::RankOptions model_rank_options(const std::string& model_dir);

// The frame with its hand boxes turned into complete detections by the reconstructor (on the
// same crops the network will see, `crop_rescale`); a frame with reconstructions is returned as
// it is.
Frame reconstruct_hands(Frame frame, const Reconstructor& reconstructor, double crop_rescale);

// Every hand of `frame` through infer_hand, in the order of the hands file. A boxes-only frame
// is an error (reconstruct_hands first).
std::vector<HandResult> infer_frame(model::GraspModel& m, const hand::HandModel& hand,
                                    const Frame& frame, const InferOptions& o);

// Names recorded in the document: the model folder, the hand model and the reconstructor used.
struct InferProvenance {
  std::string model, hand_model, reconstructor;
};
// The hograspflow.infer/1 document (grasps.json; schema in docs/deployment.md).
nlohmann::json infer_document(const Frame& frame, const std::vector<HandResult>& results,
                              const InferOptions& o, const InferProvenance& provenance);
struct ViewerAssets;  // deploy/viewer.hpp

// grasps.json (the document), overlay.png and scene.ply in `dir` (created), and viewer.html when
// `viewer` is given, all committed together; `draw` grasps per hand in the pictures.
void write_infer_outputs(const std::string& dir, const nlohmann::json& document, const Frame& frame,
                         const std::vector<HandResult>& results, const labels::Gripper& gripper,
                         int draw, const ViewerAssets* viewer = nullptr);

}  // namespace hgf::deploy
