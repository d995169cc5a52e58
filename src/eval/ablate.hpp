// The paper's ablation ("Grasp generation performance with ablations") on the synthetic
// benchmark: 4 conditionings (hand-only, image, image+codebook, contact-oracle) × {flow,
// diffusion}, each trained with the same budget and seed and evaluated on the test split; one
// comparison report with the checks the issue asks for, stated with their numbers.
// Budgets: `smoke` (tiny, runs inside the test suite) and `full` (the committed
// docs/results/ablation report). Resumable: finished datasets and runs are reused, and so are
// evaluations made with the same evaluation options (each cache records them).
#pragma once

#include <nlohmann/json.hpp>

#include <string>
#include <vector>

#include "eval/evaluate.hpp"
#include "train/trainer.hpp"

namespace hgf::eval {

struct AblateBudget {
  std::string name;
  int64_t samples = 0;  // synthetic samples generated (all splits)
  uint64_t data_seed = 0;
  // The hand the networks read (data/hand_noise.hpp): "none" (the true hand, the committed
  // report) or an estimate at "wilor" / "2x" / "4x" noise; labels and contacts stay the true
  // hand's.
  std::string hand_noise = "none";
  // Object instances per family in the synthetic catalogue (data::SynthOptions; more instances,
  // more training objects). Recorded only when not the default, which every earlier folder used.
  static constexpr int kDefaultInstancesPerFamily = 12;  // = data::SynthOptions's (a test says)
  static constexpr int kMinInstancesPerFamily = 4, kMaxInstancesPerFamily = 1000;
  int instances_per_family = kDefaultInstancesPerFamily;
  train::TrainConfig train;  // shared by the 8 runs; method and variant are set per run
  EvalOptions eval;
  // The fields override_training() replaced in `train` (null: none), stated in the report.
  nlohmann::json train_overrides;
  nlohmann::json to_json() const;
};
// `name`: "smoke" | "full"; `hand_noise`: one of data::hand_noise_levels().
AblateBudget ablate_budget(const std::string& name, const std::string& hand_noise = "none");

// Replaces fields of the budget's training config by those of `overrides`, an object of
// TrainConfig fields whose nested objects merge field by field (RFC 7386 without deletion), e.g.
// {"lr": 1e-3, "cond_drop": 0.1, "model": {"t_schedule": "logit-normal"}}: one recipe for all
// 8 runs. The method and the conditioning are each run's own and cannot be overridden; unknown
// fields, nulls and values out of range are errors naming `where` and the field.
void override_training(AblateBudget& b, const nlohmann::json& overrides, const std::string& where);

// The catalogue's instances per family an ablation folder's configuration (ablate_config.json
// or AblateBudget::to_json()) records: the default when absent (every folder before the key). A
// value that is not a whole number in [kMin, kMax]InstancesPerFamily (48.0 is 48) is an error
// naming `where`, the field and the value.
int ablate_instances(const nlohmann::json& config, const std::string& where);

// Refuses to reuse a folder whose runs came from another budget: `before` (the folder's
// ablate_config.json) and `now` (AblateBudget::to_json()) must agree on what makes the data and
// the trained runs (budget, samples, data_seed, hand_noise, train, train_overrides,
// instances_per_family: the default when absent), else an
// error naming `where` and the first differing field. Keys only `before` or only `now` has
// inside those (a version that did not write them yet behaved as their default) are not
// compared; train_overrides is (null when absent). The evaluation options may differ: ablate()
// evaluates the chosen variants again where their caches' options no longer match, and leaves
// the others out of the report.
void check_same_runs(const nlohmann::json& before, const nlohmann::json& now,
                     const std::string& where);

// The 8 variants as "<method>/<variant>", in report order (diffusion first, as in the paper).
std::vector<std::string> ablation_variants();

// Runs everything into out_dir: data/, runs/<method>-<variant>/, eval/<method>-<variant>.jsonl,
// report.md + metrics.json + emd_hist_{flow,diffusion}.png + denoising.png, ablate_config.json.
// `variants` (names from ablation_variants(); empty = all 8) limits the runs to a subset, e.g.
// the two rows of the noise-level curve; the report holds every variant the folder has an
// evaluation of with these evaluation options, so a subset run with the same options never
// shrinks it and running the rest later completes it (one with other options reports its own
// variants and those evaluated with them, naming the ones left out on stderr).
// Returns the Markdown of the checks.
std::string ablate(const AblateBudget& b, const std::string& out_dir, bool quiet = false,
                   const std::vector<std::string>& variants = {});

}  // namespace hgf::eval
