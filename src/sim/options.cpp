#include "sim/options.hpp"

#include <cmath>
#include <nlohmann/json.hpp>

#include "core/error.hpp"
#include "core/json_io.hpp"
#include "core/message.hpp"

namespace hgf::sim {

namespace {

// Every field once: name, member, lower and upper bound (inclusive).
struct Field {
  const char* key;
  double SimOptions::*member;
  double lo, hi;
};

const Field kFields[] = {
    {"timestep", &SimOptions::timestep, 1e-4, 0.01},
    {"gravity", &SimOptions::gravity, 0, 100},
    {"friction", &SimOptions::friction, 0, 5},
    {"torsional_friction", &SimOptions::torsional_friction, 0, 0.1},
    {"impratio", &SimOptions::impratio, 1, 100},
    {"density", &SimOptions::density, 1, 30000},
    {"mass", &SimOptions::mass, 0, 1000},
    {"grip_force", &SimOptions::grip_force, 20, 235},
    {"closing_speed", &SimOptions::closing_speed, 0.01, 2},
    {"finger_mass", &SimOptions::finger_mass, 1e-3, 10},
    {"palm_mass", &SimOptions::palm_mass, 1e-2, 100},
    {"close_time", &SimOptions::close_time, 0.01, 10},
    {"stall_speed", &SimOptions::stall_speed, 1e-5, 1},
    {"stall_time", &SimOptions::stall_time, 0, 1},
    {"settle_time", &SimOptions::settle_time, 0, 10},
    {"lift_height", &SimOptions::lift_height, 0, 2},
    {"lift_time", &SimOptions::lift_time, 0.01, 10},
    {"shake_amplitude", &SimOptions::shake_amplitude, 0, 0.2},
    {"shake_angle", &SimOptions::shake_angle, 0, 1.5},
    {"shake_frequency", &SimOptions::shake_frequency, 0.1, 20},
    {"hold_time", &SimOptions::hold_time, 0, 10},
    {"collision_tolerance", &SimOptions::collision_tolerance, 0, 0.01},
    {"loss_time", &SimOptions::loss_time, 0, 1},
    {"eject_speed", &SimOptions::eject_speed, 0, 100},
    {"success_offset", &SimOptions::success_offset, 1e-4, 1},
};

}  // namespace

void validate(const SimOptions& o, const std::string& where) {
  for (const auto& f : kFields) {
    const double v = o.*f.member;
    check(std::isfinite(v) && v >= f.lo && v <= f.hi, where + ": field '" + f.key + "'",
          "expected a number in [" + std::to_string(f.lo) + ", " + std::to_string(f.hi) +
              "], got " + std::to_string(v));
  }
  check(o.stall_time >= o.timestep || o.stall_time == 0, where + ": field 'stall_time'",
        "must be 0 or at least one timestep");
  // The whole trial must stay bounded: at most 2 million steps.
  const double total =
      o.close_time + o.settle_time + o.lift_time + 6.0 / o.shake_frequency + o.hold_time;
  check(total / o.timestep <= 2e6, where,
        "the trial would take " + std::to_string(total / o.timestep) +
            " steps (at most 2e6): raise timestep or shorten the phases");
}

SimOptions sim_options_from_json(const nlohmann::json& j, const std::string& where) {
  check(j.is_object(), where, "expected a JSON object of simulation options");
  SimOptions o;
  for (const auto& [key, value] : j.items()) {
    if (key == "seed") {
      check(value.is_number_unsigned() || (value.is_number_integer() && value.get<int64_t>() >= 0),
            where + ": field 'seed'", "expected a non-negative integer");
      o.seed = value.get<uint64_t>();
      continue;
    }
    const Field* f = nullptr;
    for (const auto& k : kFields)
      if (key == k.key) f = &k;
    if (!f) {
      std::string known = "seed";
      for (const auto& k : kFields) known += std::string(", ") + k.key;
      throw Error(where + ": unknown field " + quoted_input(key) + " (known: " + known + ")");
    }
    check(value.is_number(), where + ": field '" + key + "'", "expected a number");
    o.*(f->member) = value.get<double>();
  }
  validate(o, where);
  return o;
}

SimOptions load_sim_options(const std::string& path) {
  return sim_options_from_json(read_json_file(path, "simulation options"), path);
}

nlohmann::json to_json(const SimOptions& o) {
  nlohmann::json j = nlohmann::json::object();
  for (const auto& f : kFields) j[f.key] = o.*f.member;
  j["seed"] = o.seed;
  return j;
}

}  // namespace hgf::sim
