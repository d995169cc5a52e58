// Analytic solids: the procedural primitives of labels/mesh.hpp together with their exact signed
// distance functions, so the synthetic world can place objects against a hand and label contacts
// without a mesh query (negative inside, metres, object frame centred at the origin).
#pragma once

#include <Eigen/Core>

#include <string>

#include "labels/mesh.hpp"

namespace hgf::labels {

struct Primitive {
  enum class Kind { Box, Cylinder, Sphere, Capsule, Torus };
  Kind kind = Kind::Box;
  // Box: full extents (x, y, z). Cylinder: (radius, height, -), axis z. Sphere: (radius, -, -).
  // Capsule: (radius, straight height, -), axis z. Torus: (major, minor, -), axis z.
  Eigen::Vector3d dims{0.05, 0.05, 0.05};

  TriMesh mesh() const;
  // Exact signed distance of p (object frame); negative inside.
  double sdf(const Eigen::Vector3d& p) const;
  // Radius of the smallest origin-centred sphere containing the solid.
  double bounding_radius() const;
  std::string describe() const;  // e.g. "cylinder r=0.015 h=0.160"
};

const char* kind_name(Primitive::Kind k);

}  // namespace hgf::labels
