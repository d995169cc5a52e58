// Test entry point: the same start-up as the CLI (thread count from HGF_THREADS or cores).
// A process whose tests all passed removes its scratch folders (tests/support/scratch.hpp and
// the suites' own <tmp>/hgf_<suite>_<pid>...): repeated runs must not fill the temporary
// folder. A failing process keeps them, for a look at what it wrote.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <string>
#include <system_error>

#include "core/runtime.hpp"

namespace {

// Names of this process's scratch entries: hgf_<suite>_<pid> or hgf_<suite>_<pid>_<rest>.
bool ours(const std::string& name, const std::string& pid) {
  if (name.rfind("hgf_", 0) != 0) return false;
  const std::string tag = "_" + pid;
  for (size_t at = name.find(tag); at != std::string::npos; at = name.find(tag, at + 1)) {
    const size_t end = at + tag.size();
    if (end == name.size() || name[end] == '_' || name[end] == '.') return true;
  }
  return false;
}

void remove_scratch() {
  namespace sfs = std::filesystem;
  std::error_code ec;
  const auto tmp = sfs::temp_directory_path(ec);
  if (ec) return;
  const std::string pid = std::to_string(::getpid());
  for (auto it = sfs::directory_iterator(tmp, ec); !ec && it != sfs::directory_iterator();
       it.increment(ec))
    if (ours(it->path().filename().string(), pid)) sfs::remove_all(it->path(), ec);
}

}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  hgf::init_runtime();
  const int rc = RUN_ALL_TESTS();
  if (rc == 0) remove_scratch();
  return rc;
}
