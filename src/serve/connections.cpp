#include "serve/connections.hpp"

#include <arpa/inet.h>
#include <dirent.h>
#include <netdb.h>
#include <netinet/in.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <sys/stat.h>

#include <cstdlib>
#include <iostream>
#include <vector>

namespace hgf::serve {

namespace {

using Clock = std::chrono::steady_clock;

Clock::duration seconds(double s) {
  return std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(s));
}

int port_of(const sockaddr_storage& a) {
  if (a.ss_family == AF_INET) return ntohs(reinterpret_cast<const sockaddr_in&>(a).sin_port);
  if (a.ss_family == AF_INET6) return ntohs(reinterpret_cast<const sockaddr_in6&>(a).sin6_port);
  return -1;
}

}  // namespace

std::string ConnectionDeadlines::peer_key(const std::string& address, int port) {
  return address + ":" + std::to_string(port);
}

ConnectionDeadlines::ConnectionDeadlines(int port, const Options& o) : port_(port), o_(o) {
  thread_ = std::thread([this] { loop(); });
}

ConnectionDeadlines::~ConnectionDeadlines() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  thread_.join();
}

void ConnectionDeadlines::set(const std::string& peer, Phase phase, double s) {
  std::lock_guard<std::mutex> lock(mu_);
  auto& c = conns_[peer];
  if (c.phase == Phase::Closing) return;
  c.phase = phase;
  c.deadline = Clock::now() + seconds(s);
}

void ConnectionDeadlines::headers_read(const std::string& peer, uint64_t body_bytes) {
  set(peer, Phase::Body, o_.head_s + static_cast<double>(body_bytes) / o_.min_bytes_per_s);
}

void ConnectionDeadlines::computing(const std::string& peer) {
  set(peer, Phase::Computing, 0);
}

void ConnectionDeadlines::replying(const std::string& peer, uint64_t reply_bytes) {
  set(peer, Phase::Reply, o_.head_s + static_cast<double>(reply_bytes) / o_.min_bytes_per_s);
}

void ConnectionDeadlines::answered(const std::string& peer) {
  set(peer, Phase::Head, o_.head_s);
}

void ConnectionDeadlines::close_soon(const std::string& peer) {
  set(peer, Phase::Head, 0);
}

void ConnectionDeadlines::loop() {
  std::unique_lock<std::mutex> lock(mu_);
  while (!stop_) {
    lock.unlock();
    scan();
    lock.lock();
    cv_.wait_for(lock, seconds(o_.poll_s), [this] { return stop_; });
  }
}

void ConnectionDeadlines::scan() {
  struct Found {
    int fd;
    uint64_t inode;
    std::string peer;
    bool unread;  // bytes the client sent wait to be read
  };
  std::vector<Found> found;
  DIR* dir = ::opendir("/proc/self/fd");
  if (dir == nullptr) {
    static std::once_flag once;
    std::call_once(once, [] {
      std::cerr << "serve: /proc/self/fd is not readable: slow clients are not cut off (only the "
                   "per-read timeout applies)\n";
    });
    return;
  }
  const int dir_fd = ::dirfd(dir);
  while (const dirent* e = ::readdir(dir)) {
    char* end = nullptr;
    const long fd = std::strtol(e->d_name, &end, 10);
    if (end == e->d_name || *end != '\0' || fd == dir_fd) continue;
    struct stat st {};
    if (::fstat(static_cast<int>(fd), &st) != 0 || !S_ISSOCK(st.st_mode)) continue;
    int listening = 0;
    socklen_t len = sizeof listening;
    if (::getsockopt(static_cast<int>(fd), SOL_SOCKET, SO_ACCEPTCONN, &listening, &len) != 0 ||
        listening != 0)
      continue;
    sockaddr_storage local{}, peer{};
    socklen_t local_len = sizeof local, peer_len = sizeof peer;
    if (::getsockname(static_cast<int>(fd), reinterpret_cast<sockaddr*>(&local), &local_len) != 0 ||
        port_of(local) != port_)
      continue;
    if (::getpeername(static_cast<int>(fd), reinterpret_cast<sockaddr*>(&peer), &peer_len) != 0)
      continue;  // a client socket of this process to some server has another local port
    char host[NI_MAXHOST];
    if (::getnameinfo(reinterpret_cast<sockaddr*>(&peer), peer_len, host, sizeof host, nullptr, 0,
                      NI_NUMERICHOST) != 0)
      continue;
    int unread = 0;
    if (::ioctl(static_cast<int>(fd), FIONREAD, &unread) != 0) unread = 0;
    found.push_back({static_cast<int>(fd), static_cast<uint64_t>(st.st_ino),
                     peer_key(host, port_of(peer)), unread > 0});
  }
  ::closedir(dir);

  const auto now = Clock::now();
  std::lock_guard<std::mutex> lock(mu_);
  for (auto& [peer, c] : conns_) c.seen = false;
  for (const auto& f : found) {
    auto it = conns_.find(f.peer);
    if (it == conns_.end()) {
      it = conns_.emplace(f.peer, Conn{}).first;
      it->second.deadline = now + seconds(o_.head_s);
    } else if (it->second.inode != 0 && it->second.inode != f.inode) {
      it->second = Conn{};  // a new connection from the port of an old one
      it->second.deadline = now + seconds(o_.head_s);
    }
    auto& c = it->second;
    c.inode = f.inode;
    c.seen = true;
    // Sent but not read: the connection waits for a pool thread (behind slow ones, perhaps),
    // which is not its client's doing. Its clock starts once a thread reads it.
    if (c.phase == Phase::Head && f.unread) c.deadline = now + seconds(o_.head_s);
    if (c.phase == Phase::Computing || c.phase == Phase::Closing || now < c.deadline) continue;
    // The fd may have been closed and reused since the listing: shut it down only if it is still
    // the same socket (the window left is the two system calls below).
    struct stat st {};
    if (::fstat(f.fd, &st) != 0 || static_cast<uint64_t>(st.st_ino) != f.inode) continue;
    ::shutdown(f.fd, SHUT_RDWR);
    c.phase = Phase::Closing;
    ++closed_;
  }
  // Forget closed connections; an entry an event made before any scan saw its socket (inode 0)
  // is kept for a while, since its socket may just not have been listed yet.
  for (auto it = conns_.begin(); it != conns_.end();) {
    const bool fresh = it->second.inode == 0 && it->second.phase != Phase::Closing &&
                       now < it->second.deadline + seconds(60);
    if (!it->second.seen && !fresh)
      it = conns_.erase(it);
    else
      ++it;
  }
}

}  // namespace hgf::serve
