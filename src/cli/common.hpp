// Options shared by several sub-commands: the sampler flags (sample, eval, infer) and output
// folders.
#pragma once

#include <CLI/CLI.hpp>
#include <cstdint>
#include <string>
#include <vector>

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

// ">= 0" and "> 0" checks for numeric options. CLI11's NonNegativeNumber / PositiveNumber are
// ranges up to DBL_MAX, which their message prints as a 309-digit number.
const CLI::Validator& non_negative();
const CLI::Validator& positive();
// `base` (defaults, or a model's bundled sampler.json) overridden by the file, then the flags.
sampling::SamplerOptions sampler_options(const SamplerArgs& a,
                                         const sampling::SamplerOptions& base = {});
// Reads a sampler options JSON file; errors name the file.
sampling::SamplerOptions load_sampler_options(const std::string& path);

// --device for a single-process command (sample, eval, sweeps, infer, serve, features): the
// words of train's (core/device.hpp); "cuda" is cuda:LOCAL_RANK when a launcher set it, else
// cuda:0. command_device resolves it, errors naming the command.
void add_device_option(CLI::App* sub, std::string& device);
// --icp-rigid-restart-axes for infer, eval and eval-wrist (render::RigidIcpOptions::restart_axes:
// 3, 7 or 13); `prefix` starts the help (e.g. "--wrist estimated: ").
CLI::Option* add_restart_axes_option(CLI::App* sub, int& axes, const std::string& prefix = "");
std::string command_device(const std::string& spec, const std::string& command);

// Creates the folder (and parents); an hgf::Error naming it when that fails.
void make_dir(const std::string& d);

// The numeric options of every parsed (sub)command, checked after CLI11 has parsed them, since
// its conversions let through what a user would not mean: a FLOAT must be a finite number (CLI11
// accepts "nan" and "inf", and its range checks pass NaN); an UINT must not be negative (strtoull
// wraps "-1" to 2^64 - 1) and no integer may overflow (strtoll saturates). Throws hgf::Error
// naming the command, the option and the value.
void check_numeric_options(const CLI::App& app);

// The comma-separated options (delimiter ',') of every parsed (sub)command, checked against the
// command line `args` (argv without the program), since CLI11 drops empty items: "10,,5" would
// be two values and "0.5," one. Every value of `--x=v`, `--x v1 v2 …` (up to the next option or
// `--`) and the short names' `-x v` forms is checked, brackets "[…]" stripped. Throws hgf::Error
// naming the command, the option and the value.
void check_list_options(const CLI::App& app, const std::vector<std::string>& args);

}  // namespace hgf::cli
