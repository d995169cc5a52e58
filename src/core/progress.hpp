// Progress of long jobs (dataset synthesis, training, evaluation): a one-line bar with count, rate
// and ETA on stderr (redrawn in place on a terminal, a line every few seconds otherwise), and a
// JSONL log of events next to the job's outputs. Thread-safe.
#pragma once

#include <chrono>
#include <cstdint>
#include <fstream>
#include <mutex>
#include <string>

namespace hgf {

class Progress {
 public:
  Progress(std::string label, int64_t total, std::string unit = "it");
  ~Progress();
  void advance(int64_t n = 1, const std::string& note = "");
  void finish(const std::string& note = "");
  double rate() const;  // items per second so far
  double elapsed() const;

 private:
  void draw(bool final);
  std::string label_, unit_, note_;
  int64_t total_, done_ = 0;
  std::chrono::steady_clock::time_point start_, last_draw_;
  bool tty_, finished_ = false;
  mutable std::mutex mu_;
};

// Appends one JSON object per line; each line is flushed, so a killed job leaves whole lines.
class JsonlLog {
 public:
  explicit JsonlLog(const std::string& path, bool append = true);
  void write(const std::string& json_object_line);
  const std::string& path() const { return path_; }

 private:
  std::string path_;
  std::ofstream out_;
  std::mutex mu_;
};

std::string format_duration(double seconds);  // "1h02m", "3m07s", "12s"

}  // namespace hgf
