// Typed reads of optional JSON fields for the project's config files: a present key of the wrong
// type is an hgf::Error "<where>: field '<key>' has the wrong type"; an absent key keeps v.
// And one reader of a whole JSON file: "<path>: cannot open <what>" / "<path>: invalid JSON: …".
#pragma once

#include <nlohmann/json.hpp>

#include <fstream>
#include <sstream>
#include <string>
#include <type_traits>

#include "core/error.hpp"

namespace hgf {

inline nlohmann::json read_json_file(const std::string& path, const std::string& what) {
  std::ifstream in(path);
  check(in.good(), path, "cannot open " + what);
  std::ostringstream ss;
  ss << in.rdbuf();
  try {
    return nlohmann::json::parse(ss.str());
  } catch (const std::exception& e) {
    throw Error(path + ": invalid JSON: " + e.what());
  }
}

template <class T>
void json_get(const nlohmann::json& j, const std::string& key, T& v, const std::string& where) {
  if (!j.contains(key)) return;
  try {
    v = j.at(key).get<std::decay_t<T>>();
  } catch (const nlohmann::json::exception&) {
    throw Error(where + ": field '" + key + "' has the wrong type");
  }
}

}  // namespace hgf
