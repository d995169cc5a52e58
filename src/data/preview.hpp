// Pictures of dataset samples: the RGB crop with the sample's ground-truth grasps drawn on it
// (projected with the crop's intrinsics), next to its depth and mask. Used by `hograspflow show`
// and docs/dataset.md.
#pragma once

#include <array>
#include <optional>
#include <vector>

#include "data/sample.hpp"
#include "labels/gripper.hpp"
#include "render/raster.hpp"

namespace hgf::data {

// One row per sample: [RGB + grasps | depth | mask]; at most `max_grasps` grasps drawn each.
render::Image preview_samples(const std::vector<Sample>& samples, int crop_size,
                              const labels::Gripper& gripper, int max_grasps = 12);

// The intrinsics of a sample's S×S crop (the full-image K rescaled to the crop), optionally
// magnified by `scale` (the crop drawn `scale` times larger).
Eigen::Matrix3d crop_K(const Sample& s, int S, double scale = 1.0);

// One (S·scale)² panel: the sample's RGB crop magnified, the hand vertices with contact ≥ 0.5 as
// red dots (none when `contact` is empty) and the grasps T_wrist_grasp (opened to `widths`) drawn
// in palette colours by index, or all in `color`.
render::Image grasp_panel(const Sample& s, int S, const std::vector<Eigen::Matrix4d>& T_wrist_grasp,
                          const std::vector<double>& widths, const labels::Gripper& gripper,
                          int scale = 2, const std::vector<float>& contact = {},
                          std::optional<std::array<uint8_t, 3>> color = std::nullopt);

}  // namespace hgf::data
