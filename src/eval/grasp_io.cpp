#include "eval/grasp_io.hpp"

#include <cmath>
#include <fstream>

#include "core/error.hpp"
#include "core/json_io.hpp"

namespace hgf::eval {

PoseSet read_pose_set(const std::string& path, const std::string& key) {
  const auto j = read_json_file(path, "the grasp file");
  PoseSet out;
  if (j.is_array()) {
    for (size_t k = 0; k < j.size(); ++k)
      out.push_back(pose_from_json(j[k], path + ": pose " + std::to_string(k)));
  } else {
    check(j.is_object() && j.contains("grasps") && j["grasps"].is_array(), path,
          "expected a list of 4x4 poses or an object with a 'grasps' list");
    const auto& g = j["grasps"];
    for (size_t k = 0; k < g.size(); ++k) {
      const auto where = path + ": grasps[" + std::to_string(k) + "]";
      check(g[k].is_object() && g[k].contains(key), where, "has no '" + key + "'");
      out.push_back(pose_from_json(g[k][key], where + "." + key));
    }
  }
  check(!out.empty(), path, "the grasp set is empty");
  return out;
}

}  // namespace hgf::eval
