// Pictures of dataset samples: the RGB crop with the sample's ground-truth grasps drawn on it
// (projected with the crop's intrinsics), next to its depth and mask. Used by `hograspflow show`
// and docs/dataset.md.
#pragma once

#include <vector>

#include "data/sample.hpp"
#include "labels/gripper.hpp"
#include "render/raster.hpp"

namespace hgf::data {

// One row per sample: [RGB + grasps | depth | mask]; at most `max_grasps` grasps drawn each.
render::Image preview_samples(const std::vector<Sample>& samples, int crop_size,
                              const labels::Gripper& gripper, int max_grasps = 12);

// Draws a gripper (open to `width`) as its skeleton: palm bar, two fingers and a 4 cm line
// along -z for the approach direction.
// T_cam_grasp maps the gripper frame into the camera whose intrinsics `cam` project into `img`.
void draw_gripper(render::Image& img, const Eigen::Matrix4d& T_cam_grasp, double width,
                  const labels::Gripper& gripper, const Eigen::Matrix3d& K, double x_offset,
                  std::array<uint8_t, 3> color);

}  // namespace hgf::data
