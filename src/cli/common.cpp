#include "cli/common.hpp"

#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <filesystem>

#include "core/device.hpp"
#include "core/error.hpp"
#include "core/json_io.hpp"
#include "core/launch.hpp"
#include "core/message.hpp"

namespace hgf::cli {

void add_device_option(CLI::App* sub, std::string& device) {
  sub->add_option("--device", device,
                  "cpu (default), cuda (cuda:LOCAL_RANK under a launcher, else cuda:0), cuda:N, or "
                  "auto (CUDA when this LibTorch has it and a GPU is visible, else cpu)");
}

CLI::Option* add_restart_axes_option(CLI::App* sub, int& axes, const std::string& prefix) {
  return sub
      ->add_option("--icp-rigid-restart-axes", axes,
                   prefix +
                       "the restarts' axes: 3 (the camera's x, y, z; infer's default), 7 (+ the "
                       "cube's diagonals) or 13 (+ its faces' diagonals)")
      ->check(CLI::IsMember({3, 7, 13}));
}

std::string command_device(const std::string& spec, const std::string& command) {
  // The default needs no launcher: a malformed RANK must not fail a CPU command.
  if (spec == "cpu") return spec;
  // Only the local rank matters here (one process per GPU on a node): no rendezvous.
  return resolve_device(spec, launch_from_env({}, false).local_rank, command);
}

void add_sampler_args(CLI::App* sub, SamplerArgs& a) {
  sub->add_option("--sampler", a.file, "sampler options JSON (docs/evaluation.md)");
  sub->add_option("--grasps", a.grasps,
                  "grasps generated per hand (default: the model's sampler.json, else 100)")
      ->check(CLI::Range(int64_t{1}, sampling::SamplerOptions::kMaxGrasps));
  sub->add_option("--solver", a.solver, "flow ODE solver")->check(CLI::IsMember({"euler", "rk4"}));
  sub->add_option("--steps", a.steps,
                  "solver steps (default: the model's sampler.json, else flow 40, diffusion "
                  "100; sets the one the model uses)")
      ->check(CLI::Range(int64_t{1}, sampling::SamplerOptions::kMaxSteps));
  sub->add_option("--cfg", a.cfg, "classifier-free guidance weight w (1 = conditional only)");
  sub->add_flag("--no-guidance", a.no_guidance, "disable approach guidance");
  sub->add_flag("--probability-flow", a.probability_flow,
                "diffusion: deterministic probability-flow ODE instead of Euler-Maruyama");
  sub->add_option("--seed", a.seed, "sampling seed");
}

namespace {
CLI::Validator sign_check(bool strict) {
  return CLI::Validator(
      [strict](std::string& s) -> std::string {
        char* end = nullptr;
        const double v = std::strtod(s.c_str(), &end);
        if (end == s.c_str() || *end != '\0') return quoted_input(s) + " is not a number";
        if (strict ? v > 0 : v >= 0) return "";
        return "must be " + std::string(strict ? "> 0" : ">= 0") + ", got " + quoted_input(s);
      },
      strict ? "POSITIVE" : "NONNEGATIVE");
}
}  // namespace

const CLI::Validator& non_negative() {
  static const CLI::Validator v = sign_check(false);
  return v;
}
const CLI::Validator& positive() {
  static const CLI::Validator v = sign_check(true);
  return v;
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

void check_numeric_options(const CLI::App& app) {
  for (const CLI::Option* opt : app.get_options()) {
    if (opt->count() == 0) continue;
    const std::string type = opt->get_type_name();
    const bool is_float = type.rfind("FLOAT", 0) == 0, is_uint = type.rfind("UINT", 0) == 0,
               is_int = !is_uint && type.rfind("INT", 0) == 0;
    if (!is_float && !is_uint && !is_int) continue;
    for (const std::string& v : opt->results()) {
      const std::string where = app.get_name() + " " + opt->get_name();
      const std::string shown = quoted_input(v);  // a huge argument is cut, control bytes escaped
      errno = 0;
      char* end = nullptr;
      if (is_float) {
        const double x = std::strtod(v.c_str(), &end);
        check(end != v.c_str() && *end == '\0' && std::isfinite(x) && errno != ERANGE, where,
              shown + " is not a finite number");
      } else {
        const auto first = v.find_first_not_of(" \t");
        check(!(is_uint && first != std::string::npos && v[first] == '-'), where,
              shown + " is negative; expected a non-negative integer");
        if (is_uint)
          (void)std::strtoull(v.c_str(), &end, 0);
        else
          (void)std::strtoll(v.c_str(), &end, 0);
        check(errno != ERANGE, where, shown + " does not fit in a 64-bit integer");
      }
    }
  }
  for (const CLI::App* sub : app.get_subcommands()) check_numeric_options(*sub);
}

namespace {

// A command-line token that starts an option, not a value (a negative number is a value).
bool is_option_token(const std::string& t) {
  if (t.size() < 2 || t[0] != '-') return false;
  return !(std::isdigit(static_cast<unsigned char>(t[1])) || t[1] == '.');
}

}  // namespace

void check_list_options(const CLI::App& app, const std::vector<std::string>& args) {
  for (const CLI::Option* opt : app.get_options()) {
    if (opt->count() == 0 || opt->get_delimiter() != ',') continue;
    std::vector<std::string> flags;
    for (const auto& n : opt->get_lnames()) flags.push_back("--" + n);
    for (const auto& n : opt->get_snames()) flags.push_back("-" + n);
    const auto check_value = [&](const std::string& flag, std::string v) {
      const std::string shown = quoted_input(v);
      if (v.size() >= 2 && v.front() == '[' && v.back() == ']') v = v.substr(1, v.size() - 2);
      check(v.empty() || (v.front() != ',' && v.back() != ',' && v.find(",,") == std::string::npos),
            app.get_name() + " " + flag,
            shown + " has an empty item (a leading, trailing or doubled comma)");
    };
    for (size_t i = 0; i < args.size(); ++i) {
      if (args[i] == "--") break;  // what follows is positional
      for (const auto& flag : flags) {
        if (args[i].rfind(flag + "=", 0) == 0) {
          check_value(flag, args[i].substr(flag.size() + 1));
        } else if (args[i] == flag) {
          // A vector option takes every value up to the next option: "--x 1 2,,3".
          for (size_t j = i + 1; j < args.size() && !is_option_token(args[j]) && args[j] != "--";
               ++j)
            check_value(flag, args[j]);
        }
      }
    }
  }
  for (const CLI::App* sub : app.get_subcommands()) check_list_options(*sub, args);
}

void make_dir(const std::string& d) {
  std::error_code ec;
  std::filesystem::create_directories(d, ec);
  check(!ec, d, "cannot create the output folder: " + ec.message());
}

}  // namespace hgf::cli
