// Grasp-set JSON files, the format `sample` writes and `emd` reads (docs/evaluation.md):
//   either a bare list of 4×4 row-major poses, [[[r00, r01, r02, px], ..., [0, 0, 0, 1]], ...],
//   or an object {"grasps": [{"<key>": 4×4, ...}, ...], ...} where key names the frame, e.g.
//   "T_wrist_grasp" or "T_cam_grasp" (gripper frame G -> that frame, metres);
//   or infer's grasps.json (schema "hograspflow.infer/1"), whose hands each hold such a list:
//   `hand` picks one (-1: the file must hold exactly one hand); the other layouts ignore it, so
//   `emd infer/grasps.json ground_truth.json --hand 1` compares hand 1 with a plain set.
#pragma once

#include <nlohmann/json.hpp>

#include <string>

#include "geometry/pose_io.hpp"

namespace hgf::eval {

// Reads a grasp-set file (either layout); `key` selects the pose of the object layout.
PoseSet read_pose_set(const std::string& path, const std::string& key = "T_wrist_grasp",
                      int hand = -1);

}  // namespace hgf::eval
