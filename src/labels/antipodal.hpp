// Antipodal parallel-jaw grasps on an object mesh (MetaGraspNet-style, paper "Data
// preparation"), and region-conditioned contact matching against a hand.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <array>
#include <cstdint>
#include <memory>
#include <numbers>
#include <vector>

#include "labels/gripper.hpp"
#include "labels/mesh.hpp"
#include "labels/raycast.hpp"

namespace hgf::labels {

struct Grasp {
  Eigen::Isometry3d T_obj_grasp;            // gripper frame G -> object frame
  double width = 0;                         // opening between the contacts, metres
  std::array<Eigen::Vector3d, 2> contacts;  // jaw contact points (x < 0 jaw first), object frame
};

struct AntipodalOptions {
  int64_t num_points = 400;             // area-weighted surface samples
  int rays_per_point = 2;               // inward rays per sample, perturbed within `cone`
  double cone = std::numbers::pi / 16;  // ray perturbation half-angle (rad)
  double friction = 0.4;                // μ; friction-cone half-angle atan(μ)
  int approaches = 24;                  // approach directions ⟂ the closing axis per contact pair
  double min_width = 0.002;             // m
  uint64_t seed = 0;
};

struct AntipodalStats {
  int64_t rays = 0;       // rays cast
  int64_t pairs = 0;      // opposite hits within the gripper's opening
  int64_t antipodal = 0;  // pairs inside both friction cones
  int64_t tried = 0;      // gripper poses collision-checked
  int64_t accepted = 0;   // collision-free grasps returned
};

struct AntipodalResult {
  std::vector<Grasp> grasps;
  AntipodalStats stats;
};

// Collision of the gripper (fingers opened to width + margin, palm) with one mesh, via FCL.
class GripperCollision {
 public:
  GripperCollision(const TriMesh& mesh, const Gripper& gripper);
  ~GripperCollision();
  bool collides(const Eigen::Isometry3d& T_obj_grasp, double width) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Deterministic for a given seed and mesh.
AntipodalResult sample_antipodal(const RayCaster& caster, const Gripper& gripper,
                                 const AntipodalOptions& opts);

// --- Region-conditioned contact matching ----------------------------------------------------

struct JawRegion {
  int region = -1;  // majority region of the in-contact hand vertices near the jaw, -1 if none
  int votes = 0;
};

struct ContactMatch {
  bool accepted = false;  // both jaws assigned and to different regions
  std::array<JawRegion, 2> jaws;
};

// hand_vertices [Nv, 3] and the jaw points in the same frame; in_contact[v] marks contact
// vertices; regions[v] their region ids. Ties of the majority go to the smaller region id.
ContactMatch match_contacts(const std::array<Eigen::Vector3d, 2>& jaw_points,
                            const Eigen::MatrixX3d& hand_vertices,
                            const std::vector<bool>& in_contact, const std::vector<int>& regions,
                            double radius = 0.015);

}  // namespace hgf::labels
