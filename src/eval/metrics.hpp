// Per-sample contact and taxonomy metrics (paper "Metrics": CA, TA), accumulated over a split.
// Contact: a vertex is predicted in contact when sigmoid(logit) >= 0.5 and is in contact in the
// ground truth when its label >= 0.5 (labels are binary for the synthetic set, < 5 mm from the
// object). CA is the per-vertex accuracy over all 778 vertices; since most vertices are not in
// contact, precision / recall / F1 of the contact class are reported next to it.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace hgf::eval {

struct ContactCounts {
  int64_t tp = 0, fp = 0, fn = 0, tn = 0;
  ContactCounts& operator+=(const ContactCounts& o);
  double accuracy() const;   // (tp + tn) / all
  double precision() const;  // tp / (tp + fp); 1 when nothing is predicted and nothing is true
  double recall() const;     // tp / (tp + fn); 1 when there is no true contact
  double f1() const;
};
// probs and labels [Nv]; probabilities in [0, 1].
ContactCounts contact_counts(const std::vector<float>& probs, const std::vector<float>& labels,
                             double threshold = 0.5);

// Rank of the true class among the logits (0 = top-1); ties count against the true class, and
// logits holding a NaN rank it last.
int64_t class_rank(const std::vector<float>& logits, int64_t label);
// Index of the largest logit, or -1 when the largest value is shared or a logit is NaN (no
// unique prediction; class_rank counts both as misses, so "top_class == label" is
// "class_rank == 0").
int64_t top_class(const std::vector<float>& logits);

// Mean and sample standard deviation (0 for fewer than two values); median.
struct Stats {
  double mean = 0, std = 0, median = 0;
  int64_t n = 0;
};
Stats stats(std::vector<double> v);

// Fixed-point text with `digits` decimals for reports; "n/a" for NaN / infinity.
std::string format_fixed(double x, int digits);

}  // namespace hgf::eval
