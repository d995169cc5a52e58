// Ray casting against a TriMesh through Embree 3: closest hit, all hits along a ray, and an
// inside test by crossing parity (for closed meshes).
#pragma once

#include <Eigen/Core>

#include <memory>
#include <optional>
#include <vector>

#include "labels/mesh.hpp"

namespace hgf::labels {

struct Hit {
  double t = 0;                 // distance along the (unit) ray direction
  Eigen::Vector3d point;        // hit position
  Eigen::Vector3d normal;       // interpolated vertex normal (unit), analytic for primitives
  Eigen::Vector3d face_normal;  // geometric normal of the hit triangle (unit, outward)
  int face = -1;
};

class RayCaster {
 public:
  explicit RayCaster(const TriMesh& mesh);
  ~RayCaster();
  RayCaster(const RayCaster&) = delete;
  RayCaster& operator=(const RayCaster&) = delete;

  // dir need not be unit; t is returned in metres. Hits closer than t_min are ignored.
  std::optional<Hit> closest(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir,
                             double t_min = 0, double t_max = 1e30) const;
  std::vector<Hit> all(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir,
                       double t_max = 1e30) const;
  // Odd number of crossings along a fixed, irrational direction: inside a closed mesh.
  bool inside(const Eigen::Vector3d& p) const;
  const TriMesh& mesh() const { return mesh_; }

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  TriMesh mesh_;
};

}  // namespace hgf::labels
