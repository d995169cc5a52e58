// Sampling-time guidance chosen by validation: classifier-free guidance w (cfg_weight) × approach
// guidance λ_gd (guidance.weight) evaluated on a split (the validation split by default), one
// evaluate() per grid point with the same seeds, and the point with the lowest finger-swap
// symmetric EMD chosen (or, with simulation, the highest success@10, ties broken by the EMD).
// Writes sweep.md (the grid as a table, the choice), sweep.jsonl (one line per point) and
// sweep.png (symmetric EMD against w, one line per λ_gd).
#pragma once

#include <string>
#include <vector>

#include "eval/evaluate.hpp"

namespace hgf::eval {

struct GuidanceSweepOptions {
  std::vector<double> cfg_weights{1.0, 1.5, 2.0, 3.0};
  std::vector<double> guidance_weights{0.0, 1e-3, 1e-2, 3e-2, 1e-1};
  EvalOptions eval = [] {
    EvalOptions e;
    e.split = "val";
    e.max_samples = 40;
    e.baselines = false;  // the prior and the template do not depend on the sampler
    return e;
  }();
};

struct SweepPoint {
  double cfg_weight = 1, guidance_weight = 0;
  nlohmann::json summary;  // EvalResult::summary() of the point
  double emd_symmetric() const;
  double success_at_10() const;  // NaN without simulation
};

struct GuidanceSweep {
  std::vector<SweepPoint> points;  // cfg-major: points[i * |λ| + j] = (w_i, λ_j)
  size_t best = 0;
  std::string criterion;  // "success@10, then symmetric EMD" or "symmetric EMD"
};

// Throws when a list is empty or holds a value the sampler refuses (w not finite, λ < 0).
GuidanceSweep sweep_guidance(model::GraspModel& m, const data::Dataset& ds,
                             const GuidanceSweepOptions& o, bool quiet = false);

void write_guidance_sweep(const GuidanceSweep& s, const GuidanceSweepOptions& o,
                          const std::string& out_dir, const std::string& title);

}  // namespace hgf::eval
