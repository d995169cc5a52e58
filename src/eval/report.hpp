// What an evaluation shows a person: the Markdown report with its tables, metrics.json and
// per_sample.jsonl, the EMD histogram, and the denoising figure (paper Fig. 5). The numbers come
// from eval/evaluate.hpp; this file only writes them.
#pragma once

#include <string>
#include <vector>

#include "eval/evaluate.hpp"

namespace hgf::eval {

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
                      const sampling::SamplerOptions& o, const std::string& path,
                      int64_t grasps = 12);

}  // namespace hgf::eval
