// Evaluation of a trained model on a dataset split, the paper's protocol ("Metrics"): per sample,
// `grasps` generated poses (100) against all ground-truth poses by EMD (eval/emd.hpp), contact
// accuracy with P/R/F1 (eval/metrics.hpp), taxonomy top-1 / top-3, coverage and precision of the
// generated set; and the two baselines (untrained prior, thumb–index template) on the same
// samples. Reports: report.md (the paper's Table 1 and per-type table layouts), metrics.json,
// per_sample.jsonl, emd_hist.png (Fig. 3) and denoising.png (Fig. 5).
#pragma once

#include <torch/torch.h>
#include <nlohmann/json.hpp>

#include <limits>
#include <string>
#include <vector>

#include "data/shard.hpp"
#include "eval/emd.hpp"
#include "eval/metrics.hpp"
#include "generative/grasp_sampler.hpp"
#include "model/grasp_model.hpp"

namespace hgf::eval {

struct EvalOptions {
  std::string split = "test";
  int64_t max_samples = 0;      // 0: the whole split; else this many, evenly spaced
  int64_t hands_per_batch = 8;  // hands sampled together (rows = hands × grasps)
  generative::SamplerOptions sampler;
  double coverage_radius = 0.1;  // geodesic cost (m + rad, 1:1) for coverage / precision
  bool baselines = true;         // also score the prior and the thumb–index template
  nlohmann::json to_json() const;
};

struct SampleMetrics {
  int64_t index = 0;  // dataset index within the split
  int class_id = 0;
  EmdResult emd;
  Coverage cov;
  int64_t rank = 0;  // rank of the true grasp type (0 = top-1)
  ContactCounts contact;
  double prior_emd = std::numeric_limits<double>::quiet_NaN();
  double template_emd = std::numeric_limits<double>::quiet_NaN();
  double floor_emd = std::numeric_limits<double>::quiet_NaN();  // eval/baselines.hpp split_half_emd
  nlohmann::json to_json() const;
};

struct EvalResult {
  std::string name;             // row label in reports, e.g. "flow / image+codebook"
  std::string method, variant;  // model::method_name / variant_name
  std::vector<SampleMetrics> samples;
  double seconds = 0;  // wall time of the whole evaluation
  // Aggregates: ta_top1, ta_top3, ca, contact_precision/recall/f1 (all in %), emd / emd_rotation /
  // emd_translation {mean, std, median}, coverage, precision (%), per_type, baselines.
  nlohmann::json summary() const;
};

EvalResult evaluate(model::GraspModel& m, const data::Dataset& ds, const EvalOptions& o,
                    const std::string& name, bool quiet = false);

// report.md, metrics.json, per_sample.jsonl and emd_hist.png in out_dir (created); `notes` is
// Markdown placed after the tables (e.g. the ablation's checks).
void write_report(const std::vector<EvalResult>& results, const EvalOptions& o,
                  const std::string& out_dir, const std::string& title,
                  const std::string& notes = "");

// EMD histograms (step outlines, one per result, plus the baselines of the first result).
void write_emd_histogram(const std::vector<EvalResult>& results, const std::string& path,
                         const std::string& title);

// The denoising process of dataset sample i (paper Fig. 5): panels at t = 0, ¼, ½, ¾, 1 of the
// sampler's trajectory with `grasps` poses, then the ground truth; predicted contacts in red.
void denoising_figure(model::GraspModel& m, const data::Dataset& ds, int64_t i,
                      const generative::SamplerOptions& o, const std::string& path,
                      int64_t grasps = 12);

// Poses [M, 4, 4] float64 (a row of GraspSet::T_wrist_grasp) as Eigen matrices, in one copy.
PoseSet to_pose_set(const torch::Tensor& T);

// The network inputs of dataset samples (image / cached tokens as the model's variant needs).
generative::HandInputs hand_inputs(const model::GraspModel& m, const data::Dataset& ds,
                                   const std::vector<int64_t>& indices);

}  // namespace hgf::eval
