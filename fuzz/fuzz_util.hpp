// Shared pieces of the fuzz targets (fuzz/README.md). A parser under test may reject its input
// only with hgf::Error (the message users see); any other exception, a crash or a sanitizer
// report is a finding. Path-based loaders get the bytes through a per-process temporary file.
#pragma once

#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <fstream>
#include <string>

#include "core/error.hpp"

namespace hgf::fuzz {

// Runs f; hgf::Error is the expected rejection, anything else aborts with its message.
template <class F>
void expect_clean(F&& f) {
  try {
    f();
  } catch (const hgf::Error&) {
  } catch (const std::exception& e) {
    std::fprintf(stderr, "non-hgf exception escaped the parser: %s\n", e.what());
    std::abort();
  }
}

// The bytes as a file named `stem` + `ext` in a per-process temporary folder.
inline std::string temp_file(const uint8_t* data, size_t size, const std::string& ext) {
  const auto dir = std::filesystem::temp_directory_path() /
                   ("hgf-fuzz-" + std::to_string(static_cast<long long>(::getpid())));
  std::filesystem::create_directories(dir);
  const auto path = (dir / ("input" + ext)).string();
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  return path;
}

inline std::string as_string(const uint8_t* data, size_t size) {
  return std::string(reinterpret_cast<const char*>(data), size);
}

}  // namespace hgf::fuzz
