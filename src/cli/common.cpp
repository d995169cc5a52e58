#include "cli/common.hpp"

#include <cmath>
#include <filesystem>

#include "core/error.hpp"
#include "core/json_io.hpp"

namespace hgf::cli {

void add_sampler_args(CLI::App* sub, SamplerArgs& a) {
  sub->add_option("--sampler", a.file, "sampler options JSON (docs/evaluation.md)");
  sub->add_option("--grasps", a.grasps, "grasps generated per hand (default 100)")
      ->check(CLI::Range(int64_t{1}, sampling::SamplerOptions::kMaxGrasps));
  sub->add_option("--solver", a.solver, "flow ODE solver")->check(CLI::IsMember({"euler", "rk4"}));
  sub->add_option("--steps", a.steps,
                  "solver steps (default: flow 40, diffusion 100; sets the one the model uses)")
      ->check(CLI::Range(int64_t{1}, sampling::SamplerOptions::kMaxSteps));
  sub->add_option("--cfg", a.cfg, "classifier-free guidance weight w (1 = conditional only)");
  sub->add_flag("--no-guidance", a.no_guidance, "disable approach guidance");
  sub->add_flag("--probability-flow", a.probability_flow,
                "diffusion: deterministic probability-flow ODE instead of Euler-Maruyama");
  sub->add_option("--seed", a.seed, "sampling seed");
}

sampling::SamplerOptions load_sampler_options(const std::string& path) {
  return sampling::SamplerOptions::from_json(read_json_file(path, "the sampler options"), path);
}

sampling::SamplerOptions sampler_options(const SamplerArgs& a,
                                         const sampling::SamplerOptions& base) {
  auto o = a.file.empty() ? base : load_sampler_options(a.file);
  if (a.grasps > 0) o.grasps = a.grasps;
  if (!a.solver.empty()) o.ode.solver = generative::parse_ode_solver(a.solver);
  if (a.steps > 0) {
    o.ode.steps = o.sde.steps = a.steps;
    o.ode.grid.clear();  // an explicit grid fixes its own step count
  }
  if (std::isfinite(a.cfg)) o.cfg_weight = a.cfg;
  if (a.no_guidance) o.guidance.enabled = false;
  if (a.probability_flow) o.sde.probability_flow = true;
  if (a.seed) o.seed = a.seed;
  o.validate("sampler options");
  return o;
}

void make_dir(const std::string& d) {
  std::error_code ec;
  std::filesystem::create_directories(d, ec);
  check(!ec, d, "cannot create the output folder: " + ec.message());
}

}  // namespace hgf::cli
