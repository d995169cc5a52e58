#include "core/safetensors.hpp"

#include <algorithm>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <set>

#include "core/error.hpp"
#include "core/fs.hpp"
#include "core/limits.hpp"

namespace hgf::safetensors {

size_t dtype_size(DType d) {
  switch (d) {
    case DType::F64:
    case DType::I64:
      return 8;
    case DType::F32:
    case DType::I32:
      return 4;
    case DType::F16:
    case DType::BF16:
    case DType::I16:
      return 2;
    case DType::I8:
    case DType::U8:
    case DType::BOOL:
      return 1;
  }
  return 0;
}

const char* dtype_name(DType d) {
  switch (d) {
    case DType::F64:
      return "F64";
    case DType::F32:
      return "F32";
    case DType::F16:
      return "F16";
    case DType::BF16:
      return "BF16";
    case DType::I64:
      return "I64";
    case DType::I32:
      return "I32";
    case DType::I16:
      return "I16";
    case DType::I8:
      return "I8";
    case DType::U8:
      return "U8";
    case DType::BOOL:
      return "BOOL";
  }
  return "?";
}

int64_t Tensor::numel() const {
  int64_t n = 1;
  for (auto s : shape) n *= s;
  return n;
}

namespace {

DType parse_dtype(const std::string& s, const std::string& where) {
  for (DType d : {DType::F64, DType::F32, DType::F16, DType::BF16, DType::I64, DType::I32,
                  DType::I16, DType::I8, DType::U8, DType::BOOL})
    if (s == dtype_name(d)) return d;
  throw Error(where + ": unsupported dtype '" + s + "'");
}

// nlohmann::json silently keeps the last of duplicate keys; the format forbids them, so the
// parser callback records every object key at depth 1 and we reject repeats.
struct KeyCheck {
  std::set<std::string> seen;
  std::string duplicate;
};

}  // namespace

File parse_safetensors(const std::string& bytes, const std::string& where) {
  check(bytes.size() >= 8, where, "file is shorter than the 8-byte header length (truncated?)");
  uint64_t n = 0;
  for (int i = 7; i >= 0; --i)
    n = (n << 8) | static_cast<unsigned char>(bytes[static_cast<size_t>(i)]);
  check(n <= kMaxHeader, where, "header length " + std::to_string(n) + " exceeds the 100 MB limit");
  check(n >= 2 && n <= bytes.size() - 8, where,
        "header length " + std::to_string(n) + " does not fit in the file of " +
            std::to_string(bytes.size()) + " bytes (truncated?)");
  const std::string header = bytes.substr(8, n);
  check(header.front() == '{', where, "header is not a JSON object");
  KeyCheck keys;
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(header,
                              [&](int depth, nlohmann::json::parse_event_t ev, nlohmann::json& v) {
                                if (depth == 1 && ev == nlohmann::json::parse_event_t::key) {
                                  const auto k = v.get<std::string>();
                                  if (!keys.seen.insert(k).second && keys.duplicate.empty())
                                    keys.duplicate = k;
                                }
                                return true;
                              });
  } catch (const nlohmann::json::exception& e) {
    throw Error(where + ": header is not valid JSON: " + e.what());
  }
  check(j.is_object(), where, "header is not a JSON object");
  check(keys.duplicate.empty(), where, "duplicate tensor name '" + keys.duplicate + "'");
  const uint64_t buffer = bytes.size() - 8 - n;
  File f;
  std::vector<std::tuple<uint64_t, uint64_t, std::string>> ranges;
  for (const auto& [name, v] : j.items()) {
    const std::string w = where + ": tensor '" + name + "'";
    if (name == "__metadata__") {
      check(v.is_object(), where, "'__metadata__' must be an object of strings");
      for (const auto& [k, s] : v.items()) {
        check(s.is_string(), where, "'__metadata__." + k + "' must be a string");
        f.metadata[k] = s.get<std::string>();
      }
      continue;
    }
    check(v.is_object() && v.contains("dtype") && v.contains("shape") && v.contains("data_offsets"),
          w, "expected {dtype, shape, data_offsets}");
    check(v["dtype"].is_string(), w, "'dtype' must be a string");
    Tensor t;
    t.dtype = parse_dtype(v["dtype"].get<std::string>(), w);
    check(v["shape"].is_array(), w, "'shape' must be an array");
    uint64_t numel = 1;
    for (const auto& s : v["shape"]) {
      check(s.is_number_integer() && s.get<int64_t>() >= 0, w,
            "'shape' entries must be non-negative integers");
      const auto d = s.get<uint64_t>();
      check(d == 0 || numel <= std::numeric_limits<uint64_t>::max() / d, w, "'shape' overflows");
      numel *= d;
      t.shape.push_back(static_cast<int64_t>(d));
    }
    const auto& off = v["data_offsets"];
    check(off.is_array() && off.size() == 2 && off[0].is_number_unsigned() &&
              off[1].is_number_unsigned(),
          w, "'data_offsets' must be two non-negative integers");
    const auto b = off[0].get<uint64_t>(), e = off[1].get<uint64_t>();
    check(b <= e && e <= buffer, w,
          "'data_offsets' [" + std::to_string(b) + ", " + std::to_string(e) + "] outside the " +
              std::to_string(buffer) + "-byte buffer (truncated?)");
    check(numel <= std::numeric_limits<uint64_t>::max() / dtype_size(t.dtype) &&
              numel * dtype_size(t.dtype) == e - b,
          w,
          "shape x dtype size is " + std::to_string(numel * dtype_size(t.dtype)) +
              " bytes but data_offsets span " + std::to_string(e - b));
    t.bytes = bytes.substr(8 + n + b, e - b);
    ranges.emplace_back(b, e, name);
    f.tensors.emplace(name, std::move(t));
  }
  std::sort(ranges.begin(), ranges.end());
  uint64_t at = 0;
  for (const auto& [b, e, name] : ranges) {
    check(
        b == at, where + ": tensor '" + name + "'",
        b < at ? "overlaps the previous tensor's bytes" : "leaves a hole in the buffer before it");
    at = e;
  }
  check(at == buffer, where,
        "the buffer has " + std::to_string(buffer - at) + " bytes not covered by any tensor");
  return f;
}

File read_safetensors(const std::string& path) {
  return parse_safetensors(
      fs::read_input_file(path, "the safetensors file", limits::kMaxWeightsFileBytes), path);
}

std::string to_bytes(const File& f) {
  nlohmann::json j = nlohmann::json::object();
  if (!f.metadata.empty()) j["__metadata__"] = f.metadata;
  uint64_t at = 0;
  for (const auto& [name, t] : f.tensors) {
    check(t.bytes.size() == static_cast<size_t>(t.numel()) * dtype_size(t.dtype),
          "safetensors: tensor '" + name + "'", "byte size does not match shape x dtype");
    j[name] = {{"dtype", dtype_name(t.dtype)},
               {"shape", t.shape},
               {"data_offsets", {at, at + t.bytes.size()}}};
    at += t.bytes.size();
  }
  std::string header = j.dump();
  header.append((8 - header.size() % 8) % 8, ' ');  // keeps the buffer 8-byte aligned
  std::string out(8, '\0');
  for (int i = 0; i < 8; ++i)
    out[static_cast<size_t>(i)] = static_cast<char>((header.size() >> (8 * i)) & 0xff);
  out += header;
  for (const auto& [name, t] : f.tensors) out += t.bytes;
  return out;
}

void write_safetensors(const std::string& path, const File& f) {
  fs::write_file_atomic(path, to_bytes(f));
}

}  // namespace hgf::safetensors
