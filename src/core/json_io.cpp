#include "core/json_io.hpp"

#include "core/fs.hpp"
#include "core/message.hpp"

#include <cmath>
#include <vector>

namespace hgf {

nlohmann::json parse_json(const std::string& text, const std::string& where,
                          const JsonLimits& limits) {
  check(text.size() <= limits.max_bytes, where,
        "the JSON text is " + std::to_string(text.size()) + " bytes, above the limit of " +
            std::to_string(limits.max_bytes));
  // Keys seen so far in each open object (the parser is iterative, so deep input cannot
  // overflow the stack here; the depth bound protects every recursive consumer after us).
  std::vector<std::set<std::string>> open;
  std::string problem;
  const auto cb = [&](int depth, nlohmann::json::parse_event_t ev, nlohmann::json& v) {
    using E = nlohmann::json::parse_event_t;
    if (ev == E::object_start || ev == E::array_start) {
      if (depth >= limits.max_depth) {
        problem = "nested deeper than " + std::to_string(limits.max_depth) + " levels";
        throw std::runtime_error(problem);
      }
      if (ev == E::object_start) open.emplace_back();
    } else if (ev == E::object_end) {
      if (!open.empty()) open.pop_back();
    } else if (ev == E::key && !open.empty()) {
      const auto key = v.get<std::string>();
      if (!open.back().insert(key).second) {
        problem = "duplicate key '" + key + "'";
        throw std::runtime_error(problem);
      }
    }
    return true;
  };
  try {
    return nlohmann::json::parse(text, cb);
  } catch (const nlohmann::json::exception& e) {
    // Python's json.dump writes NaN / Infinity for non-finite floats; say so.
    const bool non_finite =
        text.find("NaN") != std::string::npos || text.find("Infinity") != std::string::npos;
    throw Error(where + ": not valid JSON" +
                (non_finite ? std::string(": NaN or Infinity is not a JSON number (a non-finite "
                                          "value was written)")
                            : std::string()) +
                " (" + e.what() + ")");
  } catch (const std::runtime_error&) {
    if (problem.empty()) throw;
    throw Error(where + ": " + problem);
  }
}

nlohmann::json read_json_file(const std::string& path, const std::string& what,
                              const JsonLimits& limits) {
  // The one reader of whole files (fs::read_input_file): a missing file, a folder, a FIFO or a
  // device and a file above the limit get the same messages as for every other input.
  return parse_json(fs::read_input_file(path, what, limits.max_bytes), path, limits);
}

JsonFields::JsonFields(const nlohmann::json& j, std::string where, const std::string& what,
                       std::string prefix)
    : j_(j), where_(std::move(where)), prefix_(std::move(prefix)) {
  if (prefix_.empty())
    check(j_.is_object(), where_, what + " must be a JSON object");
  else
    check(j_.is_object(), where_, "field '" + what + "' must be an object");
}

JsonFields JsonFields::child(const std::string& key) {
  asked(key);
  return JsonFields(j_.at(key), where_, prefix_ + key, prefix_ + key + ".");
}

void JsonFields::finish() const {
  for (const auto& [k, v] : j_.items()) {
    if (read_.count(k)) continue;
    std::string expected;
    for (const auto& e : order_) expected += (expected.empty() ? "" : ", ") + prefix_ + e;
    throw Error(where_ + ": unknown field " + quoted_input(prefix_ + k) + " (expected " + expected +
                ")");
  }
}

std::string json_integer_error(const nlohmann::json& v, long double lo, long double hi) {
  const std::string kind = lo == 0 ? "a non-negative integer" : "an integer";
  long double x = 0;
  if (v.is_number_unsigned()) {
    x = static_cast<long double>(v.get<uint64_t>());
  } else if (v.is_number_integer()) {
    x = static_cast<long double>(v.get<int64_t>());
  } else if (v.is_number_float()) {
    const double d = v.get<double>();
    if (!std::isfinite(d) || d != std::floor(d)) return "must be " + kind + ", got " + v.dump();
    x = static_cast<long double>(d);
  } else {
    return "has the wrong type (expected " + kind + ", got " + std::string(v.type_name()) + ")";
  }
  if (x < lo) return "must be " + kind + ", got " + v.dump();
  if (x > hi) return "is too large, got " + v.dump();
  return "";
}

}  // namespace hgf
