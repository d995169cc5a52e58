// ProceduralHand: a licence-free hand with MANO's interface, generated in code at load time.
// Same kinematic tree and joint order as MANO, 45 pose and 10 shape parameters, exactly 778
// vertices with skinning weights, a closed and consistently oriented triangle surface, the
// 17-region A-MANO-style labelling, anatomical joint limits, and shape components with a meaning:
//   β0 overall scale, β1 palm width, β2 palm length, β3..β7 finger lengths (thumb, index,
//   middle, ring, little), β8 finger thickness, β9 palm thickness; one unit = about one
//   standard deviation of adult hands (5-8 %).
// Construction: a rounded palm block (a 6 x 4 x 16 lattice surface) from which five tubes of
// 12-vertex rings are extruded, capped at the tips. Shape blend shapes are the exact central
// differences of the generator (it is linear in each β), so the LBS is MANO's, unchanged.
//
// Canonical (wrist) frame: origin at the wrist joint, x from the wrist towards the middle finger,
// y out of the palm (palmar normal, = e_app), z towards the thumb (radial side); right hand.
#pragma once

#include <ATen/core/Generator.h>
#include <c10/util/Optional.h>

#include <string>

#include "hand/hand_model.hpp"

namespace hgf::hand {

class ProceduralHand : public HandModel {
 public:
  explicit ProceduralHand(HandOptions opts = {});
  std::string name() const override { return "procedural"; }

  // Per-component limits of the axis-angle pose, [45, 2] (lo, hi) radians; exact for rotations
  // about one axis (flexion about z for fingers, about the thumb's own flexion axis for the thumb).
  static at::Tensor pose_limits();
  // Uniform random poses inside the limits, [B, 45] float64.
  static at::Tensor random_pose(int64_t B, c10::optional<at::Generator> gen = c10::nullopt);
  // Named poses: "flat", "fist", "pinch" (thumb-index), [45] float64. Unknown names throw.
  static at::Tensor named_pose(const std::string& name);
};

// Generator internals, exposed for tests: vertices of the rest pose for shape β (10 values).
at::Tensor procedural_rest_vertices(const std::array<double, 10>& beta);

}  // namespace hgf::hand
