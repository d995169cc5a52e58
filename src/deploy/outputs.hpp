// What `hograspflow infer` writes (schema and files: docs/deployment.md, "Outputs"):
//   * grasps.json ("hograspflow.infer/1", JSON Schema in docs/schemas/infer.schema.json): per
//     hand the ranked grasps as T_cam_grasp (and T_base_grasp with extrinsics), width, scores,
//     the taxonomy top-k, the contact map, the ICP report and the stage times;
//   * overlay.png: the RGB frame with boxes, contact vertices and the best grasps projected, and
//     beside it a magnified inset of each hand with its best 5 grasps numbered;
//   * scene.ply: hand meshes, the coloured depth point cloud and the gripper boxes (camera frame,
//     metres) for any 3D viewer.
#pragma once

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include <optional>
#include <string>
#include <vector>

#include "deploy/pipeline.hpp"

namespace hgf::deploy {

// The frames and gripper-frame definitions every grasps.json carries.
nlohmann::json frames_json();

// One hand's entry: the kept grasps in rank order, `taxonomy_top` classes.
nlohmann::json hand_json(const HandResult& r, const std::optional<Eigen::Matrix4d>& T_base_cam,
                         int taxonomy_top = 5);

// The RGB frame with every hand's box, contact vertices (p >= 0.5) and its best `max_grasps`
// grasps (rank colours: palette(rank)); beside it, one square inset per hand (the frame's
// height shared among the hands): the hand's crop magnified to a readable scale with its best
// 5 grasps drawn and numbered by rank from 1.
render::Image draw_overlay(const render::Image& rgb, const render::Intrinsics& K,
                           const std::vector<HandResult>& hands, const labels::Gripper& g,
                           int max_grasps = 10);

// ASCII PLY with per-vertex colours: hand meshes (skin colour), the depth point cloud (RGB
// colours, every `stride`-th pixel, none without depth) and the best `max_grasps` grasps of each
// hand as gripper boxes. Written atomically.
void write_scene_ply(const std::string& path, const render::Image& rgb,
                     const render::DepthImage* depth, const render::Intrinsics& K,
                     const std::vector<HandResult>& hands, const labels::Gripper& g,
                     int max_grasps = 10, int stride = 2);

}  // namespace hgf::deploy
