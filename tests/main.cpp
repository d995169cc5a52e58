// Test entry point: the same start-up as the CLI (thread count from HGF_THREADS or cores).
// A process whose tests all passed removes its scratch folders (tests/support/scratch.hpp and
// the suites' own <tmp>/hgf_<suite>_<pid>...): repeated runs must not fill the temporary
// folder. A failing process keeps them, for a look at what it wrote.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cctype>
#include <filesystem>
#include <string>
#include <system_error>

#include "core/runtime.hpp"

namespace {

// Names of this process's scratch entries: hgf_<suite>_<pid> or hgf_<suite>_<pid>_<rest>, the
// suite made of letters and underscores (so another process's pid cannot match).
bool ours(const std::string& name, const std::string& pid) {
  if (name.rfind("hgf_", 0) != 0) return false;
  const std::string tag = "_" + pid;
  const size_t at = name.find(tag, 4);
  if (at == std::string::npos || at == 4) return false;
  for (size_t i = 4; i < at; ++i)
    if (!(std::isalpha(static_cast<unsigned char>(name[i])) || name[i] == '_')) return false;
  const size_t end = at + tag.size();
  return end == name.size() || name[end] == '_';
}

void remove_scratch() {
  namespace sfs = std::filesystem;
  std::error_code ec;
  const auto tmp = sfs::temp_directory_path(ec);
  if (ec) return;
  const std::string pid = std::to_string(::getpid());
  for (auto it = sfs::directory_iterator(tmp, ec); !ec && it != sfs::directory_iterator();
       it.increment(ec))
    if (ours(it->path().filename().string(), pid)) {
      std::error_code rm;  // one that cannot go does not stop the others
      sfs::remove_all(it->path(), rm);
    }
}

}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  hgf::init_runtime();
  const int rc = RUN_ALL_TESTS();
  if (rc == 0) remove_scratch();
  return rc;
}
