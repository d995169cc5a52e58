// Gripper skeletons in pictures (dataset previews, eval panels, infer's overlay.png).
#pragma once

#include <Eigen/Core>

#include <array>
#include <cstdint>

#include "labels/gripper.hpp"
#include "render/raster.hpp"

namespace hgf::render {

// Draws a gripper (open to `width`) as its skeleton: palm bar, two fingers and a 4 cm line
// along -z for the approach direction.
// T_cam_grasp maps the gripper frame into the camera whose intrinsics `cam` project into `img`.
void draw_gripper(Image& img, const Eigen::Matrix4d& T_cam_grasp, double width,
                  const labels::Gripper& gripper, const Eigen::Matrix3d& K, double x_offset,
                  std::array<uint8_t, 3> color);

}  // namespace hgf::render
