// The grasp server's counters, in the Prometheus text exposition format (version 0.0.4) that
// GET /metrics returns: requests answered by endpoint and status, latency histograms of the
// whole request and of each stage of the deployment pipeline, and the queue depth and requests
// in flight at the time of the scrape. Torch-free; every member is safe to call from any thread.
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <mutex>
#include <string>
#include <utility>

namespace hgf::serve {

class Metrics {
 public:
  // Upper bounds (seconds) of the latency histogram buckets; +Inf is implied.
  static constexpr std::array<double, 14> kBuckets = {0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5,
                                                      1.0,   2.5,  5.0,   10,   30,  60,   120};

  // One answered request: `endpoint` is the route ("/v1/infer"), or "other" for unknown paths
  // (so a scan of random paths cannot grow the table without bound).
  void count_request(const std::string& endpoint, int status);
  // One observation of `stage` ("request", "decode", "crop", "backbone", "encoder", "sampling",
  // "icp", "ranking") taking `seconds`.
  void observe(const std::string& stage, double seconds);
  // The exposition text; `queue_depth` and `in_flight` are the gauges' current values.
  std::string render(int queue_depth, int in_flight) const;

 private:
  struct Histogram {
    std::array<uint64_t, kBuckets.size()> le{};  // observations <= bound (not cumulative here)
    uint64_t count = 0;
    double sum = 0;
  };
  mutable std::mutex mu_;
  std::map<std::pair<std::string, int>, uint64_t> requests_;
  std::map<std::string, Histogram> stages_;
};

}  // namespace hgf::serve
