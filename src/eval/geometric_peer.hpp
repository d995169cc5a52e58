// A geometry-only peer: what a user without a human demonstration would run. Grasps are
// proposed GPD-style on the OBSERVED object points only (the depth crop's object pixels, one
// view, back sides unseen): at a surface point, approach along the inward normal, a closing axis
// in the tangent plane, the gripper pushed in as deep as the points allow without a point inside
// a finger or the palm, the closing region holding points no wider than the opening, centred on
// them. Candidates are ranked by the number of points between the fingers. Torch-free.
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <vector>

#include "labels/gripper.hpp"

namespace hgf::eval {

struct GeometricPeerOptions {
  int grasps = 100;            // returned (best first)
  int max_points = 1500;       // observed points kept (evenly subsampled)
  int seeds = 300;             // surface points tried
  int closing_axes = 8;        // closing directions per point (over a half turn)
  int normal_neighbours = 12;  // PCA normal estimation
  double depth_step = 0.004;   // m between tried TCP depths
  int min_points = 5;          // points between the fingers for a candidate to count
  uint64_t seed = 0;
};

struct PeerGrasp {
  Eigen::Matrix4d T_frame_grasp;  // gripper frame G (labels/gripper.hpp) in the points' frame
  double width = 0;               // m between the outermost points between the fingers
  int support = 0;                // points between the fingers
};

// points: observed object surface points; camera: the camera centre in the same frame (normals
// are oriented towards it). Fewer than `grasps` come back when fewer candidates are valid.
std::vector<PeerGrasp> geometric_grasps(const std::vector<Eigen::Vector3d>& points,
                                        const Eigen::Vector3d& camera,
                                        const labels::Gripper& gripper,
                                        const GeometricPeerOptions& o = {});

}  // namespace hgf::eval
