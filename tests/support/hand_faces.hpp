// The procedural hand's faces as an Eigen matrix (counter-clockwise seen from outside), what
// render::camera_facing and eval::estimated_wrist read; shared by the ICP and placement tests.
#pragma once

#include <Eigen/Core>

#include "hand/procedural.hpp"

namespace hgf::test {

inline Eigen::MatrixX3i procedural_hand_faces() {
  const hand::ProceduralHand h;
  const auto faces = h.data().faces.contiguous();
  Eigen::MatrixX3i F(faces.size(0), 3);
  const auto* d = faces.data_ptr<int64_t>();
  for (Eigen::Index i = 0; i < F.rows(); ++i)
    for (int k = 0; k < 3; ++k) F(i, k) = static_cast<int>(d[i * 3 + k]);
  return F;
}

}  // namespace hgf::test
