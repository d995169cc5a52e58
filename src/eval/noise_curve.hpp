// The ablation's metrics as a function of the hand-noise level (#16): several `ablate` folders,
// one per `--hand-noise` level and otherwise the same budget, read back from their
// `ablate_config.json` and `metrics.json` and drawn as curves (TA, contact F1, symmetric EMD,
// simulated success@10 against the noise scale) with a table of who degrades how fast.
// Nothing is re-run: the numbers are the ablations' own. Torch-free.
#pragma once

#include <nlohmann/json.hpp>

#include <map>
#include <string>
#include <vector>

namespace hgf::eval {

// Leaves of a JSON object as "a.b.c" → value (arrays are leaves, compared whole): how two
// ablation configurations are compared field by field (here and by ablate's check_same_runs).
std::map<std::string, nlohmann::json> config_leaves(const nlohmann::json& j);

// One ablation folder.
struct NoiseLevel {
  std::string dir;
  std::string level;  // "none" | "wilor" | "2x" | "4x" (ablate_config.json hand_noise.level)
  // σ of the global orientation relative to the wilor level's: 0 (true hand), 1, 2, 4. The
  // joint, orientation and shape σ scale together (data/hand_noise.hpp; 4x keeps 2x's depth
  // error, which the wrist-frame metrics do not read), so one number places a level.
  double scale = 0;
  nlohmann::json config;                // ablate_config.json
  std::vector<nlohmann::json> results;  // metrics.json "results" (EvalResult::summary)
};

// The curve's metrics, in plot order: {key in a result summary ("a.b" = nested), label}.
struct CurveMetric {
  std::string key, label;
  bool higher_is_better = true;
};
const std::vector<CurveMetric>& curve_metrics();

// A metric of one summary (NaN when absent or not a number, e.g. success without simulation).
double curve_value(const nlohmann::json& summary, const std::string& key);

// Reads the folders (sorted by scale). Refused, naming the folder and the field: a missing or
// malformed file, two folders at the same level, or budgets that differ outside the hand noise
// (the curve would compare different trainings). Keys only one folder records (written by a
// version that did not have them) are listed in `unrecorded`, not compared.
struct NoiseCurve {
  std::vector<NoiseLevel> levels;
  std::vector<std::string> unrecorded;
};
NoiseCurve read_noise_curve(const std::vector<std::string>& ablation_dirs);

// report.md, curve.json and one PNG per metric (`<key>.png`, dots replaced) in out_dir; variants
// (method / conditioning) present at two levels or more are drawn. Returns the report's
// Markdown.
std::string write_noise_curve(const NoiseCurve& c, const std::string& out_dir);

}  // namespace hgf::eval
