// The parallel-jaw gripper. Its frame G, stated once (docs/gripper.md draws it):
//   origin at the TCP, the point midway between the two finger pads;
//   z = approach axis, from the palm towards the fingertips (the direction the gripper moves in);
//   x = closing axis, from one finger to the other (the fingers sit at x = ±width/2);
//   y = z × x.
// A grasp is T_parent_grasp (the pose of G) plus its opening width in metres.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include <string>
#include <vector>

namespace hgf::labels {

struct Box {
  Eigen::Vector3d size;    // full extents
  Eigen::Isometry3d pose;  // box frame -> gripper frame
};

struct Gripper {
  std::string name = "robotiq_2f85_like";
  double max_opening = 0.085;       // m, between the pads
  double finger_thickness = 0.008;  // along x
  double finger_width = 0.022;      // along y
  double finger_length = 0.045;     // along z
  double finger_tip_depth = 0.012;  // how far the fingertips reach beyond the TCP along +z
  Eigen::Vector3d palm_size{0.110, 0.060, 0.050};  // the body behind the fingers
  double collision_margin = 0.005;                 // fingers are checked opened to width + margin

  // Collision boxes (2 fingers, palm) in the gripper frame for an opening `width`.
  std::vector<Box> boxes(double width) const;
  // How many of `points_G` (in the gripper frame) lie inside those boxes (closed boxes), each
  // grown by `inflation` (m) on every side.
  int64_t points_inside(double width, const std::vector<Eigen::Vector3d>& points_G,
                        double inflation = 0) const;
  void validate(const std::string& where) const;
};

// Reads a gripper JSON: {"name", "max_opening", "finger": {"thickness", "width", "length",
// "tip_depth"}, "palm": {"size": [x, y, z]}, "collision_margin"} (metres). Missing keys keep
// nothing silently: every key is required. Errors name the file and the key.
Gripper load_gripper(const std::string& path);
// The bundled default, a Robotiq 2F-85-like gripper (85 mm opening).
Gripper default_gripper();

// The gripper as every output document states it: name, max_opening and the frame G in words.
nlohmann::json gripper_json(const Gripper& g);

}  // namespace hgf::labels
