// What `simulate` reports: outcome counts and results.json (schema "hograspflow.simulate/1",
// docs/simulation.md). Torch-free.
#pragma once

#include <nlohmann/json.hpp>

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "labels/gripper.hpp"
#include "labels/primitive.hpp"
#include "sim/simulator.hpp"

namespace hgf::sim {

inline constexpr const char* kResultsSchema = "hograspflow.simulate/1";

struct OutcomeCounts {
  int64_t trials = 0;
  std::array<int64_t, kNumOutcomes> count{};  // indexed by Outcome
  double success_rate() const { return trials ? double(count[0]) / double(trials) : 0.0; }
  void add(Outcome o) {
    ++trials;
    ++count[static_cast<size_t>(o)];
  }
  nlohmann::json to_json() const;  // {"trials", "success_rate", "success": n, ...}
};
OutcomeCounts count_outcomes(const std::vector<TrialResult>& results);

// The whole report: object (name, source, collision model, convexity, mass), gripper, options,
// the frame convention, the summary and one entry per trial.
nlohmann::json results_json(const SimObject& object, double object_mass, double convexity,
                            const labels::Gripper& gripper, const SimOptions& options,
                            const std::vector<TrialResult>& results);

}  // namespace hgf::sim
