#include "core/fs.hpp"

#include <fcntl.h>
#include <signal.h>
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
  check_output_target(path);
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

namespace {

// ".<name>.tmp.<pid>" → pid (0 if the name is not one of ours).
long temporary_pid(const std::string& file) {
  const auto at = file.rfind(".tmp.");
  if (file.size() < 2 || file[0] != '.' || at == std::string::npos || at == 0) return 0;
  const auto digits = file.substr(at + 5);
  if (digits.empty() || digits.size() > 10 ||
      digits.find_first_not_of("0123456789") != std::string::npos)
    return 0;
  return std::stol(digits);
}

std::string temporary_name(const std::string& dir, const std::string& name) {
  std::ostringstream s;
  s << dir << "/." << name << ".staged.tmp." << ::getpid();
  return s.str();
}

}  // namespace

int clean_stale_temporaries(const std::string& dir) {
  namespace stdfs = std::filesystem;
  std::error_code ec;
  int removed = 0;
  for (stdfs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const long pid = temporary_pid(it->path().filename().string());
    // kill(pid, 0) fails with ESRCH only when no such process exists.
    if (pid <= 0 || pid == ::getpid() || ::kill(static_cast<pid_t>(pid), 0) == 0 || errno != ESRCH)
      continue;
    std::error_code rm;
    if (it->is_regular_file(rm) && stdfs::remove(it->path(), rm)) ++removed;
  }
  return removed;
}

void write_files_together(const std::string& dir, const std::vector<OutputFile>& files) {
  namespace stdfs = std::filesystem;
  std::error_code ec;
  stdfs::create_directories(dir, ec);
  check(!ec, dir, "cannot create the output folder: " + ec.message());
  clean_stale_temporaries(dir);
  // A target that exists as anything but a regular file (a folder, say) would fail its rename
  // after the others were moved: refused before anything is written.
  for (const auto& f : files) check_output_target((stdfs::path(dir) / f.name).string());
  std::vector<std::string> staged;
  auto discard = [&] {
    for (const auto& t : staged) {
      std::error_code rm;
      stdfs::remove(t, rm);
    }
  };
  try {
    for (const auto& f : files) {
      staged.push_back(temporary_name(dir, f.name));
      f.write(staged.back());
    }
  } catch (...) {
    discard();
    throw;
  }
  // Renames within one folder do not fail in practice once every file is written; if one did,
  // the files renamed before it would already be in place (named in the error).
  for (size_t k = 0; k < files.size(); ++k) {
    stdfs::rename(staged[k], stdfs::path(dir) / files[k].name, ec);
    if (ec) {
      discard();
      throw Error(dir + "/" + files[k].name +
                  ": cannot move the finished file into place: " + ec.message());
    }
  }
}

void check_output_target(const std::string& path) {
  namespace stdfs = std::filesystem;
  const stdfs::path target(path);
  const auto dir = target.has_parent_path() ? target.parent_path() : stdfs::path(".");
  std::error_code ec;
  const auto st = stdfs::status(dir, ec);
  check(stdfs::is_directory(st), path,
        stdfs::exists(st) ? "the output folder " + dir.string() + " is a file, not a folder"
        : ec == std::errc::not_a_directory
            ? "a part of the output folder " + dir.string() + " is a file, not a folder"
            : "output directory does not exist: " + dir.string());
  // Checked here so that the message names the file asked for, not the temporary that would be
  // written first (".x.png.staged.tmp.123: cannot write PNG").
  // (The result and errno first: the message's arguments may be evaluated before the call.)
  const bool writable = ::access(dir.c_str(), W_OK | X_OK) == 0;
  const int why = errno;
  check(writable, path,
        "the output folder " + dir.string() + " is not writable (" + std::strerror(why) + ")");
  std::error_code ts;
  const auto tst = stdfs::symlink_status(target, ts);
  check(!stdfs::exists(tst) || stdfs::is_regular_file(tst), path,
        "exists and is not a regular file; cannot replace it");
}

void check_regular_file(const std::string& path, const std::string& what) {
  std::error_code ec;
  const bool exists = std::filesystem::exists(path, ec);
  check(!ec, path, what + " cannot be read (" + ec.message() + ")");  // e.g. permission denied
  check(exists, path, what + " does not exist");
  check(std::filesystem::is_regular_file(path, ec), path,
        what + " is not a regular file (a folder, device or FIFO?)");
}

std::string read_input_file(const std::string& path, const std::string& what,
                            std::size_t max_bytes) {
  check_regular_file(path, what);
  std::error_code ec;
  const auto size = std::filesystem::file_size(path, ec);
  check(!ec, path, what + " cannot be read (" + ec.message() + ")");
  check(size <= max_bytes, path,
        what + " is " + std::to_string(size) + " bytes, above the limit of " +
            std::to_string(max_bytes) + " (docs/robustness.md, Limits)");
  std::ifstream in(path, std::ios::binary);
  check(in.good(), path, what + " cannot be opened (" + std::strerror(errno) + ")");
  std::string bytes(static_cast<std::size_t>(size), '\0');
  in.read(bytes.data(), static_cast<std::streamsize>(size));
  check(static_cast<std::size_t>(in.gcount()) == size, path,
        what + " changed size while it was read");
  return bytes;
}

}  // namespace hgf::fs
