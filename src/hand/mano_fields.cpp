#include "hand/mano_fields.hpp"

#include <cmath>

#include "core/error.hpp"

namespace hgf::hand {

namespace {

constexpr int64_t kVerts = 778, kJoints = 16, kBetas = 10, kPose = 45;

const npy::Array& field(const std::map<std::string, npy::Array>& z, const std::string& path,
                        const std::string& name, const std::vector<int64_t>& shape) {
  const auto it = z.find(name);
  check(it != z.end(), path, "missing field '" + name + "'");
  const auto& a = it->second;
  std::string want = "(", got = "(";
  for (auto s : shape) want += std::to_string(s) + ",";
  for (auto s : a.shape) got += std::to_string(s) + ",";
  check(a.shape == shape, path + ":" + name, "expected shape " + want + ") got " + got + ")");
  check(!a.dtype.empty() && (a.dtype[0] == 'f' || a.dtype[0] == 'i' || a.dtype[0] == 'u'),
        path + ":" + name, "expected a numeric array, got dtype " + a.dtype);
  for (const double v : a.data) check(std::isfinite(v), path + ":" + name, "contains NaN or Inf");
  return a;
}

}  // namespace

ManoFields validate_mano_fields(const std::map<std::string, npy::Array>& z,
                                const std::string& path) {
  ManoFields m;
  m.arrays["v_template"] = field(z, path, "v_template", {kVerts, 3});
  m.arrays["shapedirs"] = field(z, path, "shapedirs", {kVerts, 3, kBetas});
  m.arrays["posedirs"] = field(z, path, "posedirs", {kVerts, 3, 135});
  m.arrays["J_regressor"] = field(z, path, "J_regressor", {kJoints, kVerts});
  m.arrays["weights"] = field(z, path, "weights", {kVerts, kJoints});
  const auto f_it = z.find("f");
  check(f_it != z.end(), path, "missing field 'f'");
  check(f_it->second.shape.size() == 2 && f_it->second.shape[1] == 3, path + ":f",
        "expected shape (F, 3)");
  const auto& f = field(z, path, "f", f_it->second.shape);
  for (const double v : f.data)
    check(v >= 0 && v < kVerts && v == std::floor(v), path + ":f",
          "vertex index out of range [0, 778)");
  m.arrays["f"] = f;
  m.arrays["hands_components"] = field(z, path, "hands_components", {kPose, kPose});
  m.arrays["hands_mean"] = field(z, path, "hands_mean", {kPose});
  const auto& kt = field(z, path, "kintree_table", {2, kJoints});
  m.parents.assign(kJoints, -1);
  for (int64_t j = 1; j < kJoints; ++j) {
    const double p = kt.data[static_cast<size_t>(j)];
    check(p >= 0 && p < static_cast<double>(j), path + ":kintree_table",
          "joint " + std::to_string(j) + " has parent " + std::to_string(p) +
              "; parents must precede children");
    m.parents[static_cast<size_t>(j)] = static_cast<int64_t>(p);
  }
  return m;
}

ManoFields read_mano_npz(const std::string& path) {
  return validate_mano_fields(npy::read_npz(path), path);
}

}  // namespace hgf::hand
