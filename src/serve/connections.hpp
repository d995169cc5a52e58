// Deadlines for the server's connections while they send a request or read a reply.
//
// Why: the HTTP library gives each connection a pool thread for as long as it is open, and its
// timeouts are per read: a client that sends one byte of its headers (or of its body) every few
// seconds holds the thread for hours (slowloris), and a dozen such clients stop the server from
// answering anyone, /healthz included. The library has no per-request deadline, so this class
// adds one from outside: a thread looks at the process's open sockets every `poll_s` (Linux:
// /proc/self/fd) and shuts down (shutdown(2), which wakes the library's blocked read or write so
// that it closes the connection itself) every accepted connection of `port` that is past its
// deadline. The deadlines, per connection (peer address and port, as the handlers see them):
//   - request line and headers: `head_s` from when a pool thread starts reading them (while the
//     bytes a client sent wait unread, it is queued behind other connections, not slow);
//   - body: `head_s` plus its declared length at `min_bytes_per_s`, from the end of the headers;
//   - computing (a route's handler runs): none here (the request timeout bounds it);
//   - reply: `head_s` plus its length at `min_bytes_per_s`, from when the handler returned.
// Linux only; elsewhere (no /proc/self/fd) it reports that once and watches nothing.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <map>
#include <mutex>
#include <string>
#include <thread>

namespace hgf::serve {

class ConnectionDeadlines {
 public:
  struct Options {
    double head_s = 10;                     // request line and headers
    double min_bytes_per_s = 256.0 * 1024;  // slowest body upload or reply download allowed
    double poll_s = 0.1;                    // how often the sockets are looked at
  };
  // Watches the accepted connections of the listening `port` until destroyed.
  ConnectionDeadlines(int port, const Options& o);
  ~ConnectionDeadlines();
  ConnectionDeadlines(const ConnectionDeadlines&) = delete;
  ConnectionDeadlines& operator=(const ConnectionDeadlines&) = delete;

  // A connection's phases, keyed by "address:port" of its peer.
  void headers_read(const std::string& peer, uint64_t body_bytes);  // the body starts
  void computing(const std::string& peer);                          // no deadline
  void replying(const std::string& peer, uint64_t reply_bytes);     // the reply is written
  void answered(const std::string& peer);    // written: the next request's headers, or the end
  void close_soon(const std::string& peer);  // written, and the connection must end now

  // Connections shut down so far for being past their deadline.
  int64_t closed() const { return closed_.load(); }

  static std::string peer_key(const std::string& address, int port);

 private:
  enum class Phase { Head, Body, Computing, Reply, Closing };
  struct Conn {
    uint64_t inode = 0;  // the socket's inode (0: known from an event, not yet seen)
    Phase phase = Phase::Head;
    std::chrono::steady_clock::time_point deadline;
    bool seen = false;  // seen by the current scan
  };
  void set(const std::string& peer, Phase phase, double seconds);
  void scan();
  void loop();

  const int port_;
  const Options o_;
  std::mutex mu_;
  std::condition_variable cv_;
  bool stop_ = false;
  std::map<std::string, Conn> conns_;
  std::atomic<int64_t> closed_{0};
  std::thread thread_;
};

}  // namespace hgf::serve
