// The geometry-only peer (GPD-style grasps on observed points): every proposal is checked here
// against the gripper's own collision boxes by brute force, and the best one on a box seen from
// above holds when executed in simulation.
#include <gtest/gtest.h>

#include "core/rng.hpp"
#include "eval/geometric_peer.hpp"
#include "labels/gripper.hpp"
#include "labels/primitive.hpp"
#include "sim/simulator.hpp"

namespace hgf::eval {
namespace {

// Points on the faces of a 40 x 60 x 100 mm box (z up to 50 mm) that a camera above sees:
// the top face and the upper halves of the four sides (a 2.5-D view; the bottom is unseen).
std::vector<Eigen::Vector3d> box_seen_from_above() {
  std::vector<Eigen::Vector3d> p;
  const Eigen::Vector3d h(0.02, 0.03, 0.05);
  for (double x = -h.x(); x <= h.x() + 1e-9; x += 0.002)
    for (double y = -h.y(); y <= h.y() + 1e-9; y += 0.002) p.emplace_back(x, y, h.z());
  for (double z = 0; z <= h.z() + 1e-9; z += 0.003) {
    for (double x = -h.x(); x <= h.x() + 1e-9; x += 0.003) {
      p.emplace_back(x, h.y(), z);
      p.emplace_back(x, -h.y(), z);
    }
    for (double y = -h.y(); y <= h.y() + 1e-9; y += 0.003) {
      p.emplace_back(h.x(), y, z);
      p.emplace_back(-h.x(), y, z);
    }
  }
  return p;
}

TEST(GeometricPeer, ProposalsClearTheGripperAndHoldPointsBetweenThePads) {
  const auto pts = box_seen_from_above();
  const auto g = labels::default_gripper();
  const auto grasps = geometric_grasps(pts, {0, 0, 0.6}, g);
  ASSERT_FALSE(grasps.empty());
  EXPECT_LE(grasps.size(), 100u);
  for (size_t k = 1; k < grasps.size(); ++k) EXPECT_LE(grasps[k].support, grasps[k - 1].support);
  for (const auto& gr : grasps) {
    const Eigen::Isometry3d T(gr.T_frame_grasp);
    // The fully open gripper's boxes (pads' inner faces at ±max_opening / 2), by brute force.
    for (const auto& b : g.boxes(g.max_opening - g.collision_margin)) {
      const Eigen::Isometry3d B = T * b.pose;
      int inside = 0;
      for (const auto& p : pts) {
        const Eigen::Vector3d q = B.inverse() * p;
        inside += (q.cwiseAbs() - 0.5 * b.size).maxCoeff() < -1e-9;
      }
      EXPECT_EQ(inside, 0);
    }
    EXPECT_GT(gr.support, 0);
    EXPECT_LE(gr.width + 2 * g.collision_margin, g.max_opening + 1e-12);
    EXPECT_TRUE(T.linear().isUnitary(1e-9));
    EXPECT_NEAR(T.linear().determinant(), 1.0, 1e-9);
  }
  // The best proposal holds the real box when executed.
  labels::Primitive box;
  box.kind = labels::Primitive::Kind::Box;
  box.dims = {0.04, 0.06, 0.10};
  const sim::Simulator s(g, sim::SimObject::from_primitive(box), {});
  EXPECT_EQ(s.run(Eigen::Isometry3d(grasps[0].T_frame_grasp)).outcome, sim::Outcome::Success);
  // Too few points: nothing.
  EXPECT_TRUE(geometric_grasps({{0, 0, 0}, {0.001, 0, 0}}, {0, 0, 1}, g).empty());
}

}  // namespace
}  // namespace hgf::eval
