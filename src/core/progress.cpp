#include "core/progress.hpp"

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <sstream>

#include "core/error.hpp"

namespace hgf {

std::string format_duration(double s) {
  if (!std::isfinite(s) || s < 0) return "?";
  const auto t = static_cast<int64_t>(std::llround(s));
  char buf[32];
  if (t >= 3600)
    std::snprintf(buf, sizeof buf, "%lldh%02lldm", static_cast<long long>(t / 3600),
                  static_cast<long long>((t / 60) % 60));
  else if (t >= 60)
    std::snprintf(buf, sizeof buf, "%lldm%02llds", static_cast<long long>(t / 60),
                  static_cast<long long>(t % 60));
  else
    std::snprintf(buf, sizeof buf, "%llds", static_cast<long long>(t));
  return buf;
}

Progress::Progress(std::string label, int64_t total, std::string unit)
    : label_(std::move(label)),
      unit_(std::move(unit)),
      total_(total),
      start_(std::chrono::steady_clock::now()),
      last_draw_(start_),
      tty_(isatty(2) != 0) {}

Progress::~Progress() {
  if (!finished_) finish();
}

double Progress::elapsed() const {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
}

double Progress::rate() const {
  const double e = elapsed();
  return e > 0 ? static_cast<double>(done_) / e : 0.0;
}

void Progress::advance(int64_t n, const std::string& note) {
  std::lock_guard<std::mutex> lock(mu_);
  done_ += n;
  if (!note.empty()) note_ = note;
  const auto now = std::chrono::steady_clock::now();
  const double since = std::chrono::duration<double>(now - last_draw_).count();
  if (since >= (tty_ ? 0.25 : 5.0)) {
    last_draw_ = now;
    draw(false);
  }
}

void Progress::finish(const std::string& note) {
  std::lock_guard<std::mutex> lock(mu_);
  if (finished_) return;
  if (!note.empty()) note_ = note;
  finished_ = true;
  draw(true);
}

void Progress::draw(bool final) {
  const double e = elapsed();
  const double r = e > 0 ? static_cast<double>(done_) / e : 0.0;
  const double frac =
      total_ > 0 ? std::min(1.0, static_cast<double>(done_) / static_cast<double>(total_)) : 1.0;
  constexpr int kWidth = 24;
  const int filled = static_cast<int>(frac * kWidth);
  std::ostringstream s;
  s << (tty_ ? "\r" : "") << "[" << label_ << "] " << done_ << "/" << total_ << " |";
  for (int i = 0; i < kWidth; ++i) s << (i < filled ? '#' : '.');
  char buf[96];
  std::snprintf(buf, sizeof buf, "| %5.1f%% %.2f %s/s ", 100.0 * frac, r, unit_.c_str());
  s << buf;
  if (final)
    s << "done in " << format_duration(e);
  else
    s << "ETA " << (r > 0 ? format_duration(static_cast<double>(total_ - done_) / r) : "?");
  if (!note_.empty()) s << "  " << note_;
  s << (tty_ && !final ? "\033[K" : "");
  if (final || !tty_) s << "\n";
  std::fputs(s.str().c_str(), stderr);
  std::fflush(stderr);
}

JsonlLog::JsonlLog(const std::string& path, bool append)
    : path_(path), out_(path, append ? std::ios::app : std::ios::trunc) {
  check(out_.good(), path, "cannot open the log file for writing");
}

void JsonlLog::write(const std::string& line) {
  std::lock_guard<std::mutex> lock(mu_);
  out_ << line << '\n';
  out_.flush();
  check(out_.good(), path_, "writing the log failed (disk full?)");
}

}  // namespace hgf
