// HOGraspNet -> dataset shards: walks the official folder layout, evaluates each frame's hand,
// places the scanned object, runs the paper's PJ labelling (antipodal grasps on the object mesh,
// kept by region-conditioned contact matching against the frame's contact map) and writes the
// same shard format as `synth`, so training cannot tell the two sources apart.
#pragma once

#include <string>
#include <vector>

#include "hand/hand_model.hpp"
#include "labels/antipodal.hpp"
#include "labels/gripper.hpp"

namespace hgf::data {

// One annotated frame found in the layout (paths may not exist: the reader checks).
struct HOGraspNetFrameRef {
  std::string sequence;  // "[date]_S[subject]_obj_[obj]_grasp_[grasp]"
  int trial = 0;
  std::string camera;  // mas, sub1, sub2, sub3
  std::string frame;   // "[cam]_[frame]" file stem
  std::string json, rgb, depth, hand_mask, obj_mask;
};

// Every labeling_data/annotation/[cam]/*.json under ROOT/[sequence]/trial_[k]/, sorted.
// Folders whose names are not sequence names (e.g. obj_scanned_models) are skipped.
std::vector<HOGraspNetFrameRef> walk_hograspnet(const std::string& root);

struct HOGraspNetLabelOptions {
  int split_setup = 0;  // official setup s0..s4
  int crop_size = 224;
  double crop_rescale = 2.0;
  double contact_threshold = 0.5;  // a vertex is in contact when its contact value exceeds this
  double match_radius = 0.015;
  int min_grasps = 1;  // frames with fewer accepted grasps are skipped (and counted)
  int max_grasps = 64;
  double length_unit_m = 1e-3;  // unit of extrinsic and object_mat translations (mm)
  double mesh_unit_m = 1e-3;    // unit of the scanned OBJ files (mm)
  double depth_unit_m = 1e-3;   // 16-bit depth PNG counts (mm)
  int shard_size = 256;
  labels::Gripper gripper = labels::default_gripper();
  labels::AntipodalOptions antipodal;
};

struct HOGraspNetLabelReport {
  int64_t frames = 0, written = 0, skipped_left = 0, skipped_few_grasps = 0;
  std::vector<std::string> shards;
};

// Right-hand frames are labelled with `model` (a right MANO model). Left-hand frames are counted
// and skipped: mirroring needs the left model's own vertices.
HOGraspNetLabelReport label_hograspnet(const std::string& root, const hand::HandModel& model,
                                       const std::string& out_dir,
                                       const HOGraspNetLabelOptions& opts);

}  // namespace hgf::data
