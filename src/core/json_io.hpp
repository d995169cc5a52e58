// The project's one way into JSON: reading a file or a text, and strict typed reads of its
// fields. Everything a user hands us in JSON (configs, sampler and simulation options, hands,
// intrinsics, poses, grasp sets) goes through here, so the rules hold everywhere:
//   * a file must be a regular file of at most JsonLimits::max_bytes (a symlink to /dev/zero or a
//     FIFO is refused before anything is read);
//   * nesting deeper than JsonLimits::max_depth and duplicate object keys are errors (a repeated
//     "fx" would otherwise silently keep the last value);
//   * NaN / Infinity (written by Python's json.dump) are named as such;
//   * a present field of the wrong type, and, through JsonFields, an unknown field, is an error
//     naming the field.
// Messages are "<where>: <what>", e.g. "cam.json: not valid JSON (...)",
// "cam.json: field 'fx' has the wrong type", "cam.json: unknown field 'fz'".
#pragma once

#include <nlohmann/json.hpp>

#include <cstddef>
#include <set>
#include <string>
#include <type_traits>

#include "core/error.hpp"
#include "core/limits.hpp"

namespace hgf {

struct JsonLimits {
  std::size_t max_bytes = limits::kMaxJsonBytes;  // 256 MiB: far above any file we read
  int max_depth = limits::kMaxJsonDepth;          // our deepest format nests 5 levels
};

// Parses `text`; errors are prefixed with `where`.
nlohmann::json parse_json(const std::string& text, const std::string& where,
                          const JsonLimits& limits = {});
// Reads and parses a whole file; `what` names it in "<path>: cannot open <what>".
nlohmann::json read_json_file(const std::string& path, const std::string& what,
                              const JsonLimits& limits = {});

// j[key] into v when present (absent: v unchanged); a wrong type names the field.
template <class T>
void json_get(const nlohmann::json& j, const std::string& key, T& v, const std::string& where) {
  if (!j.contains(key)) return;
  try {
    v = j.at(key).get<std::decay_t<T>>();
  } catch (const nlohmann::json::exception&) {
    throw Error(where + ": field '" + key + "' has the wrong type");
  }
}

// Strict reader of one JSON object: records every field it is asked for, so that finish() can
// reject the ones nobody asked for (a misspelt "stepz" must not be silently ignored). Nested
// objects are read by child readers whose field names carry the parent's ("dit.depth").
class JsonFields {
 public:
  // `what` describes the object in the error when it is not one ("model config").
  JsonFields(const nlohmann::json& j, std::string where, const std::string& what = "the value",
             std::string prefix = "");
  bool has(const std::string& key) const { return j_.contains(key); }
  template <class T>
  JsonFields& get(const std::string& key, T& v) {
    read_.insert(key);
    if (!j_.contains(key)) return *this;
    try {
      v = j_.at(key).get<std::decay_t<T>>();
    } catch (const nlohmann::json::exception&) {
      throw Error(where_ + ": field '" + prefix_ + key + "' has the wrong type");
    }
    return *this;
  }
  // The value under `key` as it is, for a parser of its own; call only when has(key).
  const nlohmann::json& raw(const std::string& key) {
    read_.insert(key);
    return j_.at(key);
  }
  // The reader of the object under `key` (which must be an object); call only when has(key).
  JsonFields child(const std::string& key);
  // Throws "<where>: unknown field '<prefix><key>'" for the first field never asked for.
  void finish() const;
  const std::string& where() const { return where_; }

 private:
  const nlohmann::json& j_;
  std::string where_, prefix_;
  std::set<std::string> read_;
};

}  // namespace hgf
