#include "core/fs.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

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
    const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    check(fd >= 0, path, "cannot open " + tmp + " for writing: " + std::strerror(errno));
    auto fail = [&](const char* what) {
      const int e = errno;
      ::close(fd);
      throw Error(path + ": " + what + " (" + std::strerror(e) + "; disk full?)");
    };
    for (size_t off = 0; off < bytes.size();) {
      const ssize_t w = ::write(fd, bytes.data() + off, bytes.size() - off);
      if (w < 0) {
        if (errno == EINTR) continue;
        fail("write failed");
      }
      off += static_cast<size_t>(w);
    }
    // On disk before the rename makes it visible: a crash never exposes a partial file.
    if (::fsync(fd) != 0) fail("fsync failed");
    if (::close(fd) != 0) {
      const int e = errno;
      throw Error(path + ": close failed (" + std::strerror(e) + "; disk full?)");
    }
  });
}

}  // namespace hgf::fs
