#include "labels/primitive.hpp"

#include <nlohmann/json.hpp>
#include <set>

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

Primitive primitive_from_json(const nlohmann::json& j, const std::string& where) {
  using K = Primitive::Kind;
  check(j.is_object(), where,
        "expected a JSON object such as {\"type\": \"box\", \"size\": "
        "[0.04, 0.06, 0.1]}");
  check(j.contains("type") && j["type"].is_string(), where + ": field 'type'",
        "expected one of box, cylinder, sphere, capsule, torus");
  const std::string type = j["type"].get<std::string>();
  Primitive p;
  std::set<std::string> keys;
  if (type == "box") {
    p.kind = K::Box;
    keys = {"size"};
  } else if (type == "cylinder" || type == "capsule") {
    p.kind = type == "cylinder" ? K::Cylinder : K::Capsule;
    keys = {"radius", "height"};
  } else if (type == "sphere") {
    p.kind = K::Sphere;
    keys = {"radius"};
  } else if (type == "torus") {
    p.kind = K::Torus;
    keys = {"major", "minor"};
  } else {
    throw Error(where + ": field 'type': unknown primitive '" + type +
                "' (known: box, cylinder, sphere, capsule, torus)");
  }
  for (const auto& [k, v] : j.items())
    check(k == "type" || keys.count(k), where + ": field '" + k + "'",
          "not a parameter of a " + type);
  auto length = [&](const nlohmann::json& v, const std::string& key) {
    check(v.is_number(), where + ": field '" + key + "'", "expected a number (metres)");
    const double x = v.get<double>();
    check(std::isfinite(x) && x > 0 && x <= 2.0, where + ": field '" + key + "'",
          "expected a length in (0, 2] m, got " + std::to_string(x));
    return x;
  };
  auto need = [&](const std::string& key) -> const nlohmann::json& {
    check(j.contains(key), where, "missing field '" + key + "' for a " + type);
    return j[key];
  };
  if (p.kind == K::Box) {
    const auto& s = need("size");
    check(s.is_array() && s.size() == 3, where + ": field 'size'", "expected [x, y, z]");
    for (size_t k = 0; k < 3; ++k)
      p.dims[static_cast<Eigen::Index>(k)] = length(s[k], "size[" + std::to_string(k) + "]");
  } else if (p.kind == K::Sphere) {
    p.dims = {length(need("radius"), "radius"), 0, 0};
  } else if (p.kind == K::Torus) {
    p.dims = {length(need("major"), "major"), length(need("minor"), "minor"), 0};
    check(p.dims.y() < p.dims.x(), where + ": field 'minor'", "must be below 'major'");
  } else {
    p.dims = {length(need("radius"), "radius"), length(need("height"), "height"), 0};
  }
  return p;
}

nlohmann::json primitive_to_json(const Primitive& p) {
  using K = Primitive::Kind;
  switch (p.kind) {
    case K::Box:
      return {{"type", "box"}, {"size", {p.dims.x(), p.dims.y(), p.dims.z()}}};
    case K::Cylinder:
      return {{"type", "cylinder"}, {"radius", p.dims.x()}, {"height", p.dims.y()}};
    case K::Capsule:
      return {{"type", "capsule"}, {"radius", p.dims.x()}, {"height", p.dims.y()}};
    case K::Sphere:
      return {{"type", "sphere"}, {"radius", p.dims.x()}};
    default:
      return {{"type", "torus"}, {"major", p.dims.x()}, {"minor", p.dims.y()}};
  }
}

}  // namespace hgf::labels
