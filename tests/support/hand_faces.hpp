// The procedural hand's faces as an Eigen matrix (counter-clockwise seen from outside), what
// render::camera_facing and eval::estimated_wrist read; shared by the ICP and placement tests.
#pragma once

#include <Eigen/Core>

#include "hand/procedural.hpp"

namespace hgf::test {

inline Eigen::MatrixX3i procedural_hand_faces() {
  return hand::faces_matrix(hand::ProceduralHand());
}

}  // namespace hgf::test
