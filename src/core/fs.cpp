#include "core/fs.hpp"

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "core/error.hpp"

namespace hgf::fs {

void atomic_write(const std::string& path, const std::function<void(const std::string&)>& write) {
  namespace stdfs = std::filesystem;
  const stdfs::path target(path);
  const auto dir = target.has_parent_path() ? target.parent_path() : stdfs::path(".");
  check(stdfs::is_directory(dir), path, "output directory does not exist: " + dir.string());
  // (Built with a stream: GCC 12 warns falsely on the equivalent chain of string +.)
  std::ostringstream name;
  name << '.' << target.filename().string() << ".tmp." << ::getpid();
  const std::string tmp = (dir / name.str()).string();
  try {
    write(tmp);
    std::error_code ec;
    stdfs::rename(tmp, target, ec);
    check(!ec, path, "cannot move the finished file into place: " + ec.message());
  } catch (const Error&) {
    std::error_code ec;
    stdfs::remove(tmp, ec);
    throw;
  } catch (const std::exception& e) {
    std::error_code ec;
    stdfs::remove(tmp, ec);
    throw Error(path + ": write failed: " + e.what());
  }
}

void write_file_atomic(const std::string& path, const std::string& bytes) {
  atomic_write(path, [&](const std::string& tmp) {
    std::ofstream f(tmp, std::ios::binary | std::ios::trunc);
    check(f.good(), tmp, "cannot open for writing");
    f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    f.flush();
    check(f.good(), tmp, "write failed (disk full?)");
  });
}

}  // namespace hgf::fs
