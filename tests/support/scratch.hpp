// A fresh, empty scratch folder per test process: <tmp>/hgf_<suite>_<pid>/<name>.
#pragma once

#include <unistd.h>

#include <filesystem>
#include <string>

namespace hgf::test {

inline std::string scratch_dir(const std::string& suite, const std::string& name) {
  const auto d = std::filesystem::temp_directory_path() /
                 ("hgf_" + suite + "_" + std::to_string(::getpid())) / name;
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  return d.string();
}

}  // namespace hgf::test
