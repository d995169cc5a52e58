// Typed reads of optional JSON fields for the project's config files: a present key of the wrong
// type is an hgf::Error "<where>: field '<key>' has the wrong type"; an absent key keeps v.
#pragma once

#include <nlohmann/json.hpp>

#include <string>
#include <type_traits>

#include "core/error.hpp"

namespace hgf {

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
