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
#include <limits>
#include <set>
#include <string>
#include <type_traits>
#include <vector>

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

// A JSON number as the integer type I, or "" with the reason it is not one. nlohmann's own
// conversion truncates 1.5 to 1 and wraps -1 to 2^64 - 1 for an unsigned field; a count, a
// seed or a step number given that way is a mistake to report, not to round. An integral float
// (1e3, 1000.0, as Python or a spreadsheet writes it) is accepted.
std::string json_integer_error(const nlohmann::json& v, long double lo, long double hi);

// v as T; `field` names it in "<where>: field '<field>' ..." errors.
template <class T>
std::decay_t<T> json_as(const nlohmann::json& v, const std::string& where,
                        const std::string& field) {
  using U = std::decay_t<T>;
  if constexpr (std::is_integral_v<U> && !std::is_same_v<U, bool>) {
    const auto why = json_integer_error(v, static_cast<long double>(std::numeric_limits<U>::min()),
                                        static_cast<long double>(std::numeric_limits<U>::max()));
    if (!why.empty()) throw Error(where + ": field '" + field + "' " + why);
    return v.is_number_float() ? static_cast<U>(v.get<double>()) : v.get<U>();
  } else {
    try {
      return v.get<U>();
    } catch (const nlohmann::json::exception&) {
      throw Error(where + ": field '" + field + "' has the wrong type");
    }
  }
}

// j[key] into v when present (absent: v unchanged); a wrong type names the field.
template <class T>
void json_get(const nlohmann::json& j, const std::string& key, T& v, const std::string& where) {
  if (!j.contains(key)) return;
  v = json_as<T>(j.at(key), where, key);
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
    asked(key);
    if (!j_.contains(key)) return *this;
    v = json_as<T>(j_.at(key), where_, prefix_ + key);
    return *this;
  }
  // The value under `key` as it is, for a parser of its own; call only when has(key).
  const nlohmann::json& raw(const std::string& key) {
    asked(key);
    return j_.at(key);
  }
  // The reader of the object under `key` (which must be an object); call only when has(key).
  JsonFields child(const std::string& key);
  // Throws "<where>: unknown field '<prefix><key>' (expected <the fields asked for>)" for the
  // first field never asked for.
  void finish() const;
  const std::string& where() const { return where_; }

 private:
  void asked(const std::string& key) {
    if (read_.insert(key).second) order_.push_back(key);
  }
  const nlohmann::json& j_;
  std::string where_, prefix_;
  std::set<std::string> read_;
  std::vector<std::string> order_;  // the fields asked for, in the order the reader asked
};

}  // namespace hgf
