#include "labels/primitive.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "core/error.hpp"

namespace hgf::labels {

const char* kind_name(Primitive::Kind k) {
  switch (k) {
    case Primitive::Kind::Box:
      return "box";
    case Primitive::Kind::Cylinder:
      return "cylinder";
    case Primitive::Kind::Sphere:
      return "sphere";
    case Primitive::Kind::Capsule:
      return "capsule";
    case Primitive::Kind::Torus:
      return "torus";
  }
  return "?";
}

TriMesh Primitive::mesh() const {
  switch (kind) {
    case Kind::Box:
      return make_box(dims);
    case Kind::Cylinder:
      return make_cylinder(dims.x(), dims.y());
    case Kind::Sphere:
      return make_sphere(dims.x());
    case Kind::Capsule:
      return make_capsule(dims.x(), dims.y());
    case Kind::Torus:
      return make_torus(dims.x(), dims.y());
  }
  throw Error("Primitive::mesh: unknown kind");
}

double Primitive::sdf(const Eigen::Vector3d& p) const {
  switch (kind) {
    case Kind::Box: {
      const Eigen::Vector3d q = p.cwiseAbs() - 0.5 * dims;
      return q.cwiseMax(0.0).norm() + std::min(q.maxCoeff(), 0.0);
    }
    case Kind::Cylinder: {
      // 2-D box distance in (radial, axial).
      const double dr = std::hypot(p.x(), p.y()) - dims.x();
      const double dz = std::abs(p.z()) - 0.5 * dims.y();
      return std::hypot(std::max(dr, 0.0), std::max(dz, 0.0)) + std::min(std::max(dr, dz), 0.0);
    }
    case Kind::Sphere:
      return p.norm() - dims.x();
    case Kind::Capsule: {
      const double h = 0.5 * dims.y();
      const Eigen::Vector3d c(0, 0, std::clamp(p.z(), -h, h));
      return (p - c).norm() - dims.x();
    }
    case Kind::Torus: {
      const double q = std::hypot(p.x(), p.y()) - dims.x();
      return std::hypot(q, p.z()) - dims.y();
    }
  }
  throw Error("Primitive::sdf: unknown kind");
}

double Primitive::bounding_radius() const {
  switch (kind) {
    case Kind::Box:
      return 0.5 * dims.norm();
    case Kind::Cylinder:
      return std::hypot(dims.x(), 0.5 * dims.y());
    case Kind::Sphere:
      return dims.x();
    case Kind::Capsule:
      return dims.x() + 0.5 * dims.y();
    case Kind::Torus:
      return dims.x() + dims.y();
  }
  return 0;
}

std::string Primitive::describe() const {
  std::ostringstream s;
  s.precision(3);
  s << std::fixed << kind_name(kind);
  switch (kind) {
    case Kind::Box:
      s << " " << dims.x() << "x" << dims.y() << "x" << dims.z();
      break;
    case Kind::Cylinder:
    case Kind::Capsule:
      s << " r=" << dims.x() << " h=" << dims.y();
      break;
    case Kind::Sphere:
      s << " r=" << dims.x();
      break;
    case Kind::Torus:
      s << " R=" << dims.x() << " r=" << dims.y();
      break;
  }
  return s.str();
}

}  // namespace hgf::labels
