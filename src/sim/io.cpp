#include "sim/io.hpp"

#include "core/error.hpp"

namespace hgf::sim {

nlohmann::json OutcomeCounts::to_json() const {
  nlohmann::json j = {{"trials", trials}, {"success_rate", success_rate()}};
  for (int k = 0; k < kNumOutcomes; ++k)
    j[outcome_name(static_cast<Outcome>(k))] = count[static_cast<size_t>(k)];
  return j;
}

OutcomeCounts count_outcomes(const std::vector<TrialResult>& results) {
  OutcomeCounts c;
  for (const auto& r : results) c.add(r.outcome);
  return c;
}

nlohmann::json results_json(const SimObject& object, double object_mass, double convexity,
                            const labels::Gripper& gripper, const SimOptions& options,
                            const std::vector<TrialResult>& results) {
  nlohmann::json obj = {
      {"name", object.name},
      {"source", object.primitive ? "primitive" : "mesh"},
      {"collision_model", object.uses_convex_hull() ? "convex hull" : "exact primitive"},
      {"convexity", convexity},
      {"mass_kg", object_mass}};
  if (object.primitive) obj["primitive"] = labels::primitive_to_json(*object.primitive);
  nlohmann::json trials = nlohmann::json::array();
  for (size_t i = 0; i < results.size(); ++i) {
    const auto& r = results[i];
    trials.push_back({{"index", i},
                      {"outcome", outcome_name(r.outcome)},
                      {"time_s", r.time},
                      {"final_offset_m", r.final_offset},
                      {"width_m", r.width},
                      {"penetration_m", r.penetration}});
  }
  return {{"schema", kResultsSchema},
          {"frame",
           "T_obj_grasp: gripper frame G (TCP origin, z approach, x closing) in the object "
           "frame O; the trial's world frame is O at t = 0 with gravity along -z of O; metres, "
           "seconds"},
          {"object", obj},
          {"gripper", labels::gripper_json(gripper)},
          {"options", to_json(options)},
          {"summary", count_outcomes(results).to_json()},
          {"trials", trials}};
}

}  // namespace hgf::sim
