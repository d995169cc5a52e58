// core/fs: a run's outputs are all-or-nothing (#17). A failing writer leaves the previous run's
// files byte for byte and no temporaries; a killed run's temporaries (named for a process that
// no longer exists, made here by a child that has exited) are cleaned, a live process's and other
// files are not.
#include "core/fs.hpp"

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <set>
#include <vector>

#include "core/error.hpp"
#include "support/scratch.hpp"

namespace hgf {
namespace {

namespace sfs = std::filesystem;

std::string read(const std::string& p) {
  std::ifstream in(p);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

std::set<std::string> names(const std::string& dir) {
  std::set<std::string> s;
  for (const auto& e : sfs::directory_iterator(dir)) s.insert(e.path().filename().string());
  return s;
}

fs::OutputFile text(const std::string& name, const std::string& body) {
  return {name, [body](const std::string& p) { fs::write_file_atomic(p, body); }};
}

TEST(Fs, OutputsAreCommittedTogetherOrNotAtAll) {
  const auto dir = test::scratch_dir("fs", "together");
  fs::write_files_together(dir, {text("a.txt", "old a"), text("b.txt", "old b")});
  EXPECT_EQ(read(dir + "/a.txt"), "old a");
  // The second writer fails: the first file's new version must not appear.
  const std::vector<fs::OutputFile> failing = {
      text("a.txt", "new a"),
      {"b.txt", [](const std::string&) { throw Error("b.txt: the renderer failed"); }}};
  EXPECT_THROW(fs::write_files_together(dir, failing), Error);
  EXPECT_EQ(read(dir + "/a.txt"), "old a");
  EXPECT_EQ(read(dir + "/b.txt"), "old b");
  EXPECT_EQ(names(dir), (std::set<std::string>{"a.txt", "b.txt"}));  // no temporaries left
  fs::write_files_together(dir, {text("a.txt", "new a"), text("b.txt", "new b")});
  EXPECT_EQ(read(dir + "/a.txt") + read(dir + "/b.txt"), "new anew b");
  // A target that is a folder is refused before anything moves: a.txt keeps "new a".
  sfs::create_directories(dir + "/c.txt");
  EXPECT_THROW(fs::write_files_together(dir, {text("a.txt", "third a"), text("c.txt", "c")}),
               Error);
  EXPECT_EQ(read(dir + "/a.txt"), "new a");
  EXPECT_EQ(names(dir), (std::set<std::string>{"a.txt", "b.txt", "c.txt"}));
}

TEST(Fs, TemporariesOfKilledRunsAreCleanedAndNothingElse) {
  const auto dir = test::scratch_dir("fs", "stale");
  const pid_t child = fork();
  if (child == 0) _exit(0);
  ASSERT_GT(child, 0);
  int status = 0;
  ASSERT_EQ(waitpid(child, &status, 0), child);  // the pid now names no process
  const auto dead = std::to_string(child), live = std::to_string(getppid());
  for (const std::string& n : std::vector<std::string>{
           ".grasps.json.tmp." + dead, ".scene.ply.staged.tmp." + dead, ".grasps.json.tmp." + live,
           "grasps.json.tmp." + dead, "notes.txt", ".x.tmp.12ab"})
    std::ofstream(dir + "/" + n) << "x";
  EXPECT_EQ(fs::clean_stale_temporaries(dir), 2);
  EXPECT_EQ(names(dir),
            (std::set<std::string>{".grasps.json.tmp." + live, "grasps.json.tmp." + dead,
                                   "notes.txt", ".x.tmp.12ab"}));
}

}  // namespace
}  // namespace hgf
