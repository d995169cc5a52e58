#include "eval/metrics.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <string>

#include "core/error.hpp"

namespace hgf::eval {

ContactCounts& ContactCounts::operator+=(const ContactCounts& o) {
  tp += o.tp;
  fp += o.fp;
  fn += o.fn;
  tn += o.tn;
  return *this;
}
double ContactCounts::accuracy() const {
  const int64_t all = tp + fp + fn + tn;
  return all ? static_cast<double>(tp + tn) / static_cast<double>(all) : 0.0;
}
double ContactCounts::precision() const {
  return tp + fp ? static_cast<double>(tp) / static_cast<double>(tp + fp) : (fn ? 0.0 : 1.0);
}
double ContactCounts::recall() const {
  return tp + fn ? static_cast<double>(tp) / static_cast<double>(tp + fn) : 1.0;
}
double ContactCounts::f1() const {
  const double p = precision(), r = recall();
  return p + r > 0 ? 2 * p * r / (p + r) : 0.0;
}

ContactCounts contact_counts(const std::vector<float>& probs, const std::vector<float>& labels,
                             double threshold) {
  check(probs.size() == labels.size(), "contact_counts",
        "prediction has " + std::to_string(probs.size()) + " vertices, labels " +
            std::to_string(labels.size()));
  ContactCounts c;
  for (size_t v = 0; v < probs.size(); ++v) {
    const bool p = probs[v] >= threshold, t = labels[v] >= 0.5f;
    if (p && t) ++c.tp;
    if (p && !t) ++c.fp;
    if (!p && t) ++c.fn;
    if (!p && !t) ++c.tn;
  }
  return c;
}

int64_t class_rank(const std::vector<float>& logits, int64_t label) {
  check(label >= 0 && label < static_cast<int64_t>(logits.size()), "class_rank",
        "label " + std::to_string(label) + " outside the " + std::to_string(logits.size()) +
            " classes");
  const float x = logits[static_cast<size_t>(label)];
  // A NaN logit is a miss, wherever it is (every comparison with NaN is false; top_class makes
  // no prediction from one either).
  for (float v : logits)
    if (std::isnan(v)) return static_cast<int64_t>(logits.size());
  int64_t rank = 0;
  for (size_t k = 0; k < logits.size(); ++k)
    if (static_cast<int64_t>(k) != label && logits[k] >= x) ++rank;
  return rank;
}

int64_t top_class(const std::vector<float>& logits) {
  check(!logits.empty(), "top_class", "no classes");
  int64_t best = 0;
  bool shared = false;
  for (float x : logits)
    if (std::isnan(x)) return -1;  // no prediction from a NaN (class_rank misses it too)
  for (size_t k = 1; k < logits.size(); ++k) {
    if (logits[k] > logits[static_cast<size_t>(best)]) {
      best = static_cast<int64_t>(k);
      shared = false;
    } else if (logits[k] == logits[static_cast<size_t>(best)]) {
      shared = true;
    }
  }
  return shared ? -1 : best;
}

Stats stats(std::vector<double> v) {
  Stats s;
  s.n = static_cast<int64_t>(v.size());
  if (v.empty()) return s;
  for (double x : v) s.mean += x;
  s.mean /= static_cast<double>(v.size());
  if (v.size() > 1) {
    double ss = 0;
    for (double x : v) ss += (x - s.mean) * (x - s.mean);
    s.std = std::sqrt(ss / static_cast<double>(v.size() - 1));
  }
  std::sort(v.begin(), v.end());
  const size_t h = v.size() / 2;
  s.median = v.size() % 2 ? v[h] : 0.5 * (v[h - 1] + v[h]);
  return s;
}

std::string format_fixed(double x, int digits) {
  if (!std::isfinite(x)) return "n/a";
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(digits);
  s << x;
  return s.str();
}

}  // namespace hgf::eval
