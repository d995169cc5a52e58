// The hand's data layout, torch-free, for every layer that sizes tensors or files by it (model
// inputs, dataset fields, sampler inputs): MANO's 778 vertices, 16 kinematic joints (+5 tips =
// 21 keypoints), θ with 15 × 3 axis-angle values, β with 10 coefficients, and the networks'
// hand input [θ, β] of 55 values.
#pragma once

#include <cstdint>

namespace hgf::hand {

inline constexpr int64_t kNumVerts = 778;
inline constexpr int64_t kNumJoints = 16;
inline constexpr int64_t kNumKeypoints = 21;
inline constexpr int64_t kPoseDim = 45;
inline constexpr int64_t kShapeDim = 10;
inline constexpr int64_t kHandInputDim = kPoseDim + kShapeDim;  // [θ, β]

}  // namespace hgf::hand
