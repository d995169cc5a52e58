#include "serve/metrics.hpp"

#include <cstdio>
#include <sstream>

namespace hgf::serve {

namespace {

// Prometheus floats: shortest round-trip-ish text; "+Inf" for the implied last bucket.
std::string number(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.9g", v);
  return buf;
}

}  // namespace

void Metrics::count_request(const std::string& endpoint, int status) {
  std::lock_guard<std::mutex> lock(mu_);
  ++requests_[{endpoint, status}];
}

void Metrics::observe(const std::string& stage, double seconds) {
  std::lock_guard<std::mutex> lock(mu_);
  auto& h = stages_[stage];
  for (size_t b = 0; b < kBuckets.size(); ++b)
    if (seconds <= kBuckets[b]) {
      ++h.le[b];
      break;
    }
  ++h.count;
  h.sum += seconds;
}

std::string Metrics::render(int queue_depth, int in_flight) const {
  std::lock_guard<std::mutex> lock(mu_);
  std::ostringstream o;
  o << "# HELP hgf_requests_total Requests answered, by endpoint and HTTP status.\n"
       "# TYPE hgf_requests_total counter\n";
  for (const auto& [key, n] : requests_)
    o << "hgf_requests_total{endpoint=\"" << key.first << "\",status=\"" << key.second << "\"} "
      << n << "\n";
  o << "# HELP hgf_stage_seconds Wall-clock seconds per /v1/infer request: the whole request "
       "(stage=\"request\"), reading its inputs (\"decode\") and each pipeline stage summed over "
       "the frame's hands.\n"
       "# TYPE hgf_stage_seconds histogram\n";
  for (const auto& [stage, h] : stages_) {
    uint64_t cumulative = 0;
    for (size_t b = 0; b < kBuckets.size(); ++b) {
      cumulative += h.le[b];
      o << "hgf_stage_seconds_bucket{stage=\"" << stage << "\",le=\"" << number(kBuckets[b])
        << "\"} " << cumulative << "\n";
    }
    o << "hgf_stage_seconds_bucket{stage=\"" << stage << "\",le=\"+Inf\"} " << h.count << "\n";
    o << "hgf_stage_seconds_sum{stage=\"" << stage << "\"} " << number(h.sum) << "\n";
    o << "hgf_stage_seconds_count{stage=\"" << stage << "\"} " << h.count << "\n";
  }
  o << "# HELP hgf_queue_depth /v1/infer requests waiting for a worker.\n"
       "# TYPE hgf_queue_depth gauge\n"
       "hgf_queue_depth "
    << queue_depth
    << "\n"
       "# HELP hgf_in_flight /v1/infer requests being computed by a worker.\n"
       "# TYPE hgf_in_flight gauge\n"
       "hgf_in_flight "
    << in_flight << "\n";
  return o.str();
}

}  // namespace hgf::serve
