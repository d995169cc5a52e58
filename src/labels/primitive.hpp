// Analytic solids: the procedural primitives of labels/mesh.hpp together with their exact signed
// distance functions, so the synthetic world can place objects against a hand and label contacts
// without a mesh query (negative inside, metres, object frame centred at the origin).
#pragma once

#include <Eigen/Core>
#include <nlohmann/json_fwd.hpp>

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

// The JSON description users give (`simulate --primitive`), metres:
//   {"type": "box", "size": [x, y, z]} | {"type": "cylinder" | "capsule", "radius", "height"}
//   | {"type": "sphere", "radius"} | {"type": "torus", "major", "minor"}
// (capsule height = the straight part). Every key is required and no other is allowed; lengths
// in (0, 2] m; errors name `where` and the key.
Primitive primitive_from_json(const nlohmann::json& j, const std::string& where);
nlohmann::json primitive_to_json(const Primitive& p);

}  // namespace hgf::labels
