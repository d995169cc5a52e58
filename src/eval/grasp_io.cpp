#include "eval/grasp_io.hpp"

#include <cmath>
#include <fstream>

#include "core/error.hpp"
#include "core/json_io.hpp"
#include "core/limits.hpp"

namespace hgf::eval {

PoseSet read_pose_set(const std::string& path, const std::string& key, int hand) {
  const auto j = read_json_file(path, "the grasp file");
  PoseSet out;
  auto bounded = [&](const nlohmann::json& list, const std::string& where) {
    check(static_cast<int64_t>(list.size()) <= limits::kMaxGrasps, where,
          "lists " + std::to_string(list.size()) + " grasps, above the limit of " +
              std::to_string(limits::kMaxGrasps));
  };
  if (j.is_array()) {
    bounded(j, path);
    for (size_t k = 0; k < j.size(); ++k)
      out.push_back(pose_from_json(j[k], path + ": pose " + std::to_string(k)));
    check(!out.empty(), path, "the grasp set is empty");
    return out;
  }
  const nlohmann::json* list = nullptr;
  std::string where = path;
  if (j.is_object() && j.contains("schema") && j["schema"] == "hograspflow.infer/1") {
    check(j.contains("hands") && j["hands"].is_array(), path, "infer document without 'hands'");
    const auto n = static_cast<int>(j["hands"].size());
    check(n > 0, path, "the infer document lists no hands");
    check(hand >= 0 || n == 1, path,
          "the infer document lists " + std::to_string(n) + " hands: choose one with --hand");
    const int h = hand < 0 ? 0 : hand;
    check(h < n, path,
          "--hand " + std::to_string(h) + " is out of range (" + std::to_string(n) + " hands)");
    where = path + ": hands[" + std::to_string(h) + "]";
    const auto& hj = j["hands"][static_cast<size_t>(h)];
    check(hj.is_object() && hj.contains("grasps") && hj["grasps"].is_array(), where,
          "has no 'grasps' list");
    list = &hj["grasps"];
  } else {
    check(j.is_object() && j.contains("grasps") && j["grasps"].is_array(), path,
          "expected a list of 4x4 poses, an object with a 'grasps' list or infer's grasps.json");
    list = &j["grasps"];
  }
  const auto& g = *list;
  bounded(g, where);
  for (size_t k = 0; k < g.size(); ++k) {
    const auto w = where + ": grasps[" + std::to_string(k) + "]";
    check(g[k].is_object() && g[k].contains(key), w, "has no '" + key + "'");
    out.push_back(pose_from_json(g[k][key], w + "." + key));
  }
  check(!out.empty(), where, "the grasp set is empty");
  return out;
}

}  // namespace hgf::eval
