#include "labels/gripper.hpp"

#include <cmath>
#include <fstream>
#include <initializer_list>
#include <nlohmann/json.hpp>

#include "core/error.hpp"
#include "core/json_io.hpp"

namespace hgf::labels {

std::vector<Box> Gripper::boxes(double width) const {
  const double w = width + collision_margin;
  std::vector<Box> out;
  const double zc = finger_tip_depth - finger_length / 2;
  for (int s : {-1, 1}) {
    Box b;
    b.size = {finger_thickness, finger_width, finger_length};
    b.pose = Eigen::Isometry3d::Identity();
    b.pose.translation() = Eigen::Vector3d(s * (w / 2 + finger_thickness / 2), 0, zc);
    out.push_back(b);
  }
  Box palm;
  palm.size = palm_size;
  palm.pose = Eigen::Isometry3d::Identity();
  palm.pose.translation() =
      Eigen::Vector3d(0, 0, finger_tip_depth - finger_length - palm_size.z() / 2);
  out.push_back(palm);
  return out;
}

int64_t Gripper::points_inside(double width, const std::vector<Eigen::Vector3d>& points_G,
                               double inflation) const {
  int64_t n = 0;
  for (const auto& b : boxes(width)) {
    const Eigen::Matrix3d Rb = b.pose.linear().transpose();
    const Eigen::Vector3d hs = b.size / 2 + Eigen::Vector3d::Constant(inflation);
    for (const auto& q : points_G) {
      const Eigen::Vector3d u = Rb * (q - b.pose.translation());
      n += std::abs(u.x()) <= hs.x() && std::abs(u.y()) <= hs.y() && std::abs(u.z()) <= hs.z();
    }
  }
  return n;
}

void Gripper::validate(const std::string& where) const {
  auto pos = [&](double v, const char* key) {
    check(std::isfinite(v) && v > 0 && v < 1.0, where + ":" + key,
          "expected a positive length below 1 m, got " + std::to_string(v));
  };
  pos(max_opening, "max_opening");
  pos(finger_thickness, "finger.thickness");
  pos(finger_width, "finger.width");
  pos(finger_length, "finger.length");
  pos(palm_size.x(), "palm.size[0]");
  pos(palm_size.y(), "palm.size[1]");
  pos(palm_size.z(), "palm.size[2]");
  check(
      std::isfinite(finger_tip_depth) && finger_tip_depth >= 0 && finger_tip_depth < finger_length,
      where + ":finger.tip_depth", "expected 0 <= tip_depth < finger.length");
  check(std::isfinite(collision_margin) && collision_margin >= 0 && collision_margin < 0.05,
        where + ":collision_margin", "expected 0 <= margin < 0.05 m");
}

Gripper default_gripper() {
  return Gripper{};
}

Gripper load_gripper(const std::string& path) {
  const auto j = read_json_file(path, "gripper file");
  auto num = [&](const nlohmann::json& o, const char* key, const std::string& ctx) {
    check(o.is_object() && o.contains(key), path, "missing key '" + ctx + key + "'");
    check(o[key].is_number(), path + ":" + ctx + key, "expected a number");
    return o[key].get<double>();
  };
  Gripper g;
  check(j.is_object(), path, "expected a JSON object");
  // Every level is strict: a misspelt "collision_margn" must not leave the default in place.
  auto only = [&](const nlohmann::json& o, std::initializer_list<const char*> keys,
                  const std::string& ctx) {
    if (!o.is_object()) return;
    for (const auto& item : o.items()) {
      bool known = false;
      for (const char* k : keys) known = known || item.key() == k;
      check(known, path, "unknown key '" + ctx + item.key() + "'");
    }
  };
  only(j, {"name", "max_opening", "finger", "palm", "collision_margin"}, "");
  if (j.contains("finger"))
    only(j["finger"], {"thickness", "width", "length", "tip_depth"}, "finger.");
  if (j.contains("palm")) only(j["palm"], {"size"}, "palm.");
  if (j.contains("name")) {
    check(j["name"].is_string(), path + ":name", "expected a string");
    g.name = j["name"].get<std::string>();
  }
  g.max_opening = num(j, "max_opening", "");
  check(j.contains("finger"), path, "missing key 'finger'");
  g.finger_thickness = num(j["finger"], "thickness", "finger.");
  g.finger_width = num(j["finger"], "width", "finger.");
  g.finger_length = num(j["finger"], "length", "finger.");
  g.finger_tip_depth = num(j["finger"], "tip_depth", "finger.");
  check(j.contains("palm") && j["palm"].is_object() && j["palm"].contains("size") &&
            j["palm"]["size"].is_array() && j["palm"]["size"].size() == 3,
        path, "missing or malformed key 'palm.size' (expected [x, y, z])");
  for (int k = 0; k < 3; ++k) {
    check(j["palm"]["size"][static_cast<size_t>(k)].is_number(), path + ":palm.size",
          "expected numbers");
    g.palm_size[k] = j["palm"]["size"][static_cast<size_t>(k)].get<double>();
  }
  g.collision_margin = num(j, "collision_margin", "");
  g.validate(path);
  return g;
}

nlohmann::json gripper_json(const labels::Gripper& g) {
  return {{"name", g.name},
          {"max_opening", g.max_opening},
          {"frame",
           "origin at the TCP midway between the finger pads; z = approach (palm to fingertips), "
           "x = closing axis (fingers at x = +-width/2), y = z cross x (docs/gripper.md)"}};
}

}  // namespace hgf::labels
