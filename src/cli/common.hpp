// Options shared by several sub-commands: the sampler flags (sample, eval, infer) and output
// folders.
#pragma once

#include <CLI/CLI.hpp>
#include <cstdint>
#include <string>

#include "sampling/grasp_sampler.hpp"

namespace hgf::cli {

struct SamplerArgs {
  std::string file, solver;
  int64_t grasps = 0, steps = 0;
  double cfg = std::numeric_limits<double>::quiet_NaN();
  bool no_guidance = false, probability_flow = false;
  uint64_t seed = 0;
};

void add_sampler_args(CLI::App* sub, SamplerArgs& a);
// `base` (defaults, or a model's bundled sampler.json) overridden by the file, then the flags.
sampling::SamplerOptions sampler_options(const SamplerArgs& a,
                                         const sampling::SamplerOptions& base = {});
// Reads a sampler options JSON file; errors name the file.
sampling::SamplerOptions load_sampler_options(const std::string& path);

// Creates the folder (and parents); an hgf::Error naming it when that fails.
void make_dir(const std::string& d);

}  // namespace hgf::cli
