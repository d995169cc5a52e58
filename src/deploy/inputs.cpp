#include "deploy/inputs.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <fstream>
#include <initializer_list>
#include <iterator>
#include <numbers>

#include "core/error.hpp"
#include "core/json_io.hpp"
#include "core/limits.hpp"
#include "core/message.hpp"
#include "geometry/pose_io.hpp"
#include "geometry/so3_eigen.hpp"

namespace hgf::deploy {

namespace {

std::string dims(const nlohmann::json& j) {
  if (!j.is_array()) return j.is_number() ? "a number" : std::string("a ") + j.type_name();
  std::string s = std::to_string(j.size());
  if (!j.empty() && j[0].is_array()) s += "x" + dims(j[0]);
  return s;
}

std::vector<double> numbers(const nlohmann::json& j, size_t n, const std::string& where) {
  check(j.is_array() && j.size() == n, where,
        "expected " + std::to_string(n) + " numbers, got " + dims(j));
  std::vector<double> v;
  for (size_t k = 0; k < n; ++k) {
    check(j[k].is_number(), where, "entry " + std::to_string(k) + " is not a number");
    v.push_back(j[k].get<double>());
    check(std::isfinite(v.back()), where, "entry " + std::to_string(k) + " is NaN or infinite");
  }
  return v;
}

// The top level of a file is as strict as its entries: a misspelt "focal_lenght" is an error,
// not a silently absent focal length.
void only_fields(const nlohmann::json& j, std::initializer_list<const char*> allowed,
                 const std::string& where) {
  for (const auto& item : j.items()) {
    bool known = false;
    std::string list;
    for (const char* a : allowed) {
      known = known || item.key() == a;
      list += (list.empty() ? "" : ", ") + std::string(a);
    }
    check(known, where, "unknown field " + quoted_input(item.key()) + " (expected " + list + ")");
  }
}

Eigen::Matrix3d rotation_matrix(const nlohmann::json& j, const std::string& where) {
  check(j.is_array() && j.size() == 3 && j[0].is_array(), where,
        "expected a 3x3 rotation matrix, got " + dims(j));
  Eigen::Matrix3d R;
  for (int r = 0; r < 3; ++r) {
    const auto row = numbers(j[static_cast<size_t>(r)], 3, where + "[" + std::to_string(r) + "]");
    for (int c = 0; c < 3; ++c) R(r, c) = row[static_cast<size_t>(c)];
  }
  // WiLoR's float32 matrices are rotations to ~1e-6; 1e-3 (docs/deployment.md) refuses anything
  // that is not one, and the projection makes the accepted ones exact.
  return checked_rotation(R, 1e-3, where, "");
}

Eigen::Matrix3d axis_angle(const std::vector<double>& v, size_t at, const std::string& where) {
  const Eigen::Vector3d w(v[at], v[at + 1], v[at + 2]);
  check(w.norm() <= 2 * std::numbers::pi, where,
        "axis-angle of norm " + std::to_string(w.norm()) +
            " rad is out of range (at most 2π; degrees given?)");
  return so3::exp(w);
}

void check_fields(const nlohmann::json& h, const std::string& where, bool boxes_only) {
  check(h.is_object(), where, "must be an object");
  const std::vector<std::string> reconstruction = {"global_orient", "hand_pose", "betas", "cam_t"};
  check(h.contains("box"), where, "missing field 'box'");
  if (!boxes_only)
    for (const auto& k : reconstruction) check(h.contains(k), where, "missing field '" + k + "'");
  for (const auto& [k, v] : h.items()) {
    (void)v;
    const bool rec =
        std::find(reconstruction.begin(), reconstruction.end(), k) != reconstruction.end();
    check(!(boxes_only && rec), where,
          "field " + quoted_input(k) +
              " is computed by the reconstructor; a boxes file holds only is_right, "
              "box and score");
    check(rec || k == "is_right" || k == "box" || k == "score", where,
          "unknown field " + quoted_input(k));
  }
}

// is_right, box and score of one hand.
HandDetection parse_box(const nlohmann::json& h, const std::string& where,
                        const std::optional<std::array<int, 2>>& size) {
  HandDetection d;
  if (h.contains("is_right")) {
    const auto& r = h["is_right"];
    check(r.is_boolean() || r.is_number(), where + ".is_right", "must be true/false or 1/0");
    const double x = r.is_boolean() ? (r.get<bool>() ? 1.0 : 0.0) : r.get<double>();
    check(x == 0 || x == 1, where + ".is_right", "must be true/false or 1/0");
    d.right = x == 1;
  }
  const auto box = numbers(h["box"], 4, where + ".box");
  for (int k = 0; k < 4; ++k) d.box[static_cast<size_t>(k)] = box[static_cast<size_t>(k)];
  check(box[2] > box[0] && box[3] > box[1], where + ".box",
        "must be [x0, y0, x1, y1] with x1 > x0 and y1 > y0");
  if (size)
    check(box[2] > 0 && box[3] > 0 && box[0] < (*size)[0] && box[1] < (*size)[1], where + ".box",
          "lies outside the " + std::to_string((*size)[0]) + "x" + std::to_string((*size)[1]) +
              " image");
  if (h.contains("score")) {
    check(h["score"].is_number(), where + ".score", "must be a number");
    d.score = h["score"].get<double>();
    check(d.score >= 0 && d.score <= 1, where + ".score", "must be in [0, 1]");
  }
  return d;
}

HandDetection parse_hand(const nlohmann::json& h, const std::string& where,
                         const std::optional<std::array<int, 2>>& size) {
  check_fields(h, where, false);
  HandDetection d = parse_box(h, where, size);
  // global_orient: 3x3, [1, 3, 3] (WiLoR's tensor layout) or axis-angle [3].
  const auto& go = h["global_orient"];
  const auto gw = where + ".global_orient";
  if (go.is_array() && go.size() == 1 && go[0].is_array() && go[0].size() == 3 &&
      go[0][0].is_array())
    d.global_orient = rotation_matrix(go[0], gw);
  else if (go.is_array() && go.size() == 3 && go[0].is_array())
    d.global_orient = rotation_matrix(go, gw);
  else
    d.global_orient = axis_angle(numbers(go, 3, gw + " (3x3, 1x3x3 or axis-angle [3])"), 0, gw);
  // hand_pose: [15, 3, 3], [15, 3] or [45].
  const auto& hp = h["hand_pose"];
  const auto hw = where + ".hand_pose";
  if (hp.is_array() && hp.size() == 15 && hp[0].is_array() && !hp[0].empty() &&
      hp[0][0].is_array()) {
    for (size_t k = 0; k < 15; ++k)
      d.hand_pose[k] = rotation_matrix(hp[k], hw + "[" + std::to_string(k) + "]");
  } else if (hp.is_array() && hp.size() == 15 && hp[0].is_array()) {
    for (size_t k = 0; k < 15; ++k) {
      const auto jw = hw + "[" + std::to_string(k) + "]";
      d.hand_pose[k] = axis_angle(numbers(hp[k], 3, jw), 0, jw);
    }
  } else {
    check(hp.is_array() && hp.size() == 45 && !hp[0].is_array(), hw,
          "expected 15x3x3 rotation matrices, 15x3 or 45 axis-angle values, got " + dims(hp));
    const auto v = numbers(hp, 45, hw);
    for (size_t k = 0; k < 15; ++k)
      d.hand_pose[k] = axis_angle(v, 3 * k, hw + "[" + std::to_string(k) + "]");
  }
  const auto b = numbers(h["betas"], 10, where + ".betas");
  for (size_t k = 0; k < 10; ++k) {
    check(std::abs(b[k]) <= limits::kMaxShapeCoefficient, where + ".betas",
          "entry " + std::to_string(k) + " = " + std::to_string(b[k]) +
              " is beyond ±10 standard deviations of the MANO shape space");
    d.betas[k] = b[k];
  }
  const auto t = numbers(h["cam_t"], 3, where + ".cam_t");
  d.cam_t = Eigen::Vector3d(t[0], t[1], t[2]);
  check(t[2] > 0, where + ".cam_t", "z must be positive (the hand is in front of the camera)");
  check(d.cam_t.norm() < 20, where + ".cam_t",
        "is " + std::to_string(d.cam_t.norm()) +
            " m from the camera (metres expected; millimetres given?)");
  return d;
}

}  // namespace

std::array<double, 45> HandDetection::pose_axis_angle() const {
  std::array<double, 45> out{};
  for (size_t k = 0; k < 15; ++k) {
    const Eigen::Vector3d w = so3::log(hand_pose[k]);
    for (int a = 0; a < 3; ++a) out[3 * k + static_cast<size_t>(a)] = w[a];
  }
  return out;
}

nlohmann::json read_json(const std::string& path) {
  return read_json_file(path, "the file");
}

HandsFile parse_hands(const nlohmann::json& j, const std::string& where, bool boxes_only) {
  check(j.is_object(), where, "the hands file must be a JSON object with a 'hands' list");
  only_fields(j, {"hands", "image_size", "focal_length"}, where);
  HandsFile f;
  if (j.contains("image_size")) {
    const auto s = numbers(j["image_size"], 2, where + ": image_size");
    check(s[0] >= 1 && s[1] >= 1 && s[0] == std::floor(s[0]) && s[1] == std::floor(s[1]),
          where + ": image_size", "must be two positive integers [width, height]");
    check(s[0] <= limits::kMaxImageSide && s[1] <= limits::kMaxImageSide, where + ": image_size",
          "is " + format_number(s[0]) + "x" + format_number(s[1]) + ", above the limit of " +
              std::to_string(limits::kMaxImageSide) + " pixels a side");
    f.image_size = std::array<int, 2>{static_cast<int>(s[0]), static_cast<int>(s[1])};
  }
  if (j.contains("focal_length")) {
    check(j["focal_length"].is_number(), where + ": focal_length", "must be a number");
    f.focal_length = j["focal_length"].get<double>();
    check(std::isfinite(*f.focal_length) && *f.focal_length > 0, where + ": focal_length",
          "must be positive");
    // A focal length of more than 1000 image sides is a field of view under 0.06°: the unit or
    // the field is wrong (pixels expected).
    check(*f.focal_length <= 1000.0 * limits::kMaxImageSide, where + ": focal_length",
          "is " + format_number(*f.focal_length) + " px, above the limit of " +
              format_number(1000.0 * limits::kMaxImageSide) + " (pixels expected)");
  }
  check(j.contains("hands") && j["hands"].is_array(), where, "missing the 'hands' list");
  check(static_cast<int64_t>(j["hands"].size()) <= limits::kMaxHandsPerFrame, where + ": hands",
        "lists " + std::to_string(j["hands"].size()) + " hands, above the limit of " +
            std::to_string(limits::kMaxHandsPerFrame) + " per frame");
  for (size_t k = 0; k < j["hands"].size(); ++k) {
    const auto hw = where + ": hands[" + std::to_string(k) + "]";
    if (boxes_only) {
      check_fields(j["hands"][k], hw, true);
      f.hands.push_back(parse_box(j["hands"][k], hw, f.image_size));
    } else {
      f.hands.push_back(parse_hand(j["hands"][k], hw, f.image_size));
    }
  }
  return f;
}

HandsFile load_hands(const std::string& path, bool boxes_only) {
  return parse_hands(read_json(path), path, boxes_only);
}

render::Intrinsics parse_intrinsics(const nlohmann::json& j, const std::string& where) {
  check(j.is_object(), where, "intrinsics must be an object {fx, fy, cx, cy, width, height}");
  only_fields(j, {"fx", "fy", "cx", "cy", "width", "height"}, where);
  render::Intrinsics c;
  auto get = [&](const char* k) {
    check(j.contains(k), where, std::string("missing field '") + k + "'");
    check(j[k].is_number(), where, std::string("field '") + k + "' must be a number");
    const double v = j[k].get<double>();
    check(std::isfinite(v), where, std::string("field '") + k + "' is NaN or infinite");
    return v;
  };
  c.fx = get("fx");
  c.fy = get("fy");
  c.cx = get("cx");
  c.cy = get("cy");
  const double w = get("width"), h = get("height");
  check(w >= 1 && h >= 1 && w == std::floor(w) && h == std::floor(h), where,
        "width and height must be positive integers");
  check(w <= limits::kMaxImageSide && h <= limits::kMaxImageSide, where,
        "width x height is " + format_number(w) + "x" + format_number(h) + ", above the limit of " +
            std::to_string(limits::kMaxImageSide) + " pixels a side");
  c.width = static_cast<int>(w);
  c.height = static_cast<int>(h);
  c.validate(where);
  check(c.cx >= 0 && c.cx <= c.width && c.cy >= 0 && c.cy <= c.height, where,
        "the principal point (cx, cy) lies outside the width x height image");
  return c;
}

render::Intrinsics load_intrinsics(const std::string& path) {
  return parse_intrinsics(read_json(path), path);
}

Eigen::Matrix4d load_extrinsics(const std::string& path) {
  const auto j = read_json(path);
  check(j.is_object() && j.contains("T_base_cam"), path, "missing field 'T_base_cam' (4x4)");
  only_fields(j, {"T_base_cam"}, path);
  return pose_from_json(j["T_base_cam"], path + ": T_base_cam");
}

}  // namespace hgf::deploy
