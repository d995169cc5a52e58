#include "eval/grasp_io.hpp"

#include <cmath>
#include <fstream>

#include "core/error.hpp"
#include "core/json_io.hpp"
#include "core/limits.hpp"
#include "core/message.hpp"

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
  // Our own documents say which they are; their entries carry more than poses (both are
  // written by this program). A document without a schema is the `grasps` command's, or one a
  // user wrote in its form: read field by field, so a misspelt field is an error.
  const bool has_schema = j.is_object() && j.contains("schema");
  if (has_schema)
    check(j["schema"] == "hograspflow.infer/1" || j["schema"] == "hograspflow.grasp_set/1", path,
          "unknown schema " + quoted_input(j["schema"].dump()) +
              " (expected hograspflow.infer/1 or hograspflow.grasp_set/1)");
  const bool infer = has_schema && j["schema"] == "hograspflow.infer/1";
  if (infer) {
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
    if (!has_schema) {
      JsonFields top(j, path, "the grasp file");
      nlohmann::json ignored;  // read, not used: the frame text, the gripper, the sampler's stats
      top.get("frame", ignored).get("gripper", ignored).get("stats", ignored);
      list = &top.raw("grasps");
      top.finish();
    }
  }
  const auto& g = *list;
  bounded(g, where);
  for (size_t k = 0; k < g.size(); ++k) {
    const auto w = where + ": grasps[" + std::to_string(k) + "]";
    check(g[k].is_object() && g[k].contains(key), w, "has no '" + key + "'");
    if (!has_schema) {
      JsonFields entry(g[k], w, "a grasp");
      nlohmann::json ignored;
      entry.get(key, ignored).get("T_obj_grasp", ignored).get("width", ignored);
      entry.get("contacts", ignored).finish();
    }
    out.push_back(pose_from_json(g[k][key], w + "." + key));
  }
  check(!out.empty(), where, "the grasp set is empty");
  return out;
}

}  // namespace hgf::eval
