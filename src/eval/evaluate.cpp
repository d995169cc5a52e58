#include "eval/evaluate.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <numbers>
#include <optional>
#include <sstream>

#include "core/error.hpp"
#include "core/fs.hpp"
#include "core/progress.hpp"
#include "core/rng.hpp"
#include "data/preview.hpp"
#include "data/taxonomy.hpp"
#include "eval/baselines.hpp"
#include "eval/geometric_peer.hpp"
#include "eval/ranking.hpp"
#include "geometry/se3.hpp"
#include "hand/mano.hpp"
#include "hand/procedural.hpp"
#include "labels/antipodal.hpp"
#include "labels/gripper.hpp"
#include "render/camera.hpp"
#include "render/depth_noise.hpp"
#include "render/plot.hpp"
#include "sim/simulator.hpp"
#include "train/features.hpp"
#include "train/trainer.hpp"

namespace hgf::eval {

namespace sfs = std::filesystem;

nlohmann::json EvalOptions::to_json() const {
  return {
      {"split", split},
      {"max_samples", max_samples},
      {"hands_per_batch", hands_per_batch},
      {"sampler", sampler.to_json()},
      {"coverage_radius", coverage_radius},
      {"near_translation", near_translation},
      {"near_rotation", near_rotation},
      {"hand_model", hand_model},
      {"baselines", baselines},
      {"simulate", simulate},
      {"sim", simulate ? sim::to_json(sim) : nlohmann::json()},
      {"sim_max_labels", sim_max_labels},
      {"sim_ranked_only", sim_ranked_only},
      {"hand_clearance", rank.hand_clearance},
      {"ranking", rank.to_json()},
      // The hand the rankings read contacts on (recorded so that compare lists the change
      // against evaluations that ranked on the true hand and do not record it).
      {"ranking_hand", "estimated"},
      {"wrist", wrist_name(wrist)},
      {"icp_rigid", wrist == Wrist::Estimated ? nlohmann::json(icp_rigid) : nlohmann::json()},
      {"icp_rigid_vertices", wrist == Wrist::Estimated && icp_rigid
                                 ? nlohmann::json(render::rigid_vertices_name(icp_rigid_vertices))
                                 : nlohmann::json()},
      {"icp_rigid_restart_angle", wrist == Wrist::Estimated && icp_rigid
                                      ? nlohmann::json(icp_rigid_options.restart_angle)
                                      : nlohmann::json()},
      {"icp_rigid_restart_axes", wrist == Wrist::Estimated && icp_rigid
                                     ? nlohmann::json(icp_rigid_options.restart_axes)
                                     : nlohmann::json()},
      {"icp_rigid_solver", wrist == Wrist::Estimated && icp_rigid
                               ? nlohmann::json(render::rigid_solver_name(icp_rigid_options.solver))
                               : nlohmann::json()},
      {"depth_noise", simulate ? depth_noise.to_json() : nlohmann::json()}};
}

std::vector<Eigen::Vector3d> crop_points(const data::Sample& s, int S, int only_label,
                                         Eigen::Vector3d& camera) {
  const auto cam = crop_camera(s, S);
  const Eigen::Matrix4d T_wrist_cam = s.T_cam_wrist.inverse();
  camera = T_wrist_cam.block<3, 1>(0, 3);
  std::vector<Eigen::Vector3d> out;
  for (int v = 0; v < S; ++v)
    for (int u = 0; u < S; ++u) {
      const size_t i = static_cast<size_t>(v) * static_cast<size_t>(S) + static_cast<size_t>(u);
      if ((only_label >= 0 && s.mask[i] != only_label) || !(s.depth[i] > 0)) continue;
      const Eigen::Vector3d x = s.depth[i] * cam.ray(u + 0.5, v + 0.5);
      out.push_back((T_wrist_cam * x.homogeneous()).head<3>());
    }
  return out;
}

namespace {

nlohmann::json sim_counts_json(const SimCounts& c) {
  nlohmann::json o = nlohmann::json::object();
  for (int k = 0; k < sim::kNumOutcomes; ++k)
    o[sim::outcome_name(static_cast<sim::Outcome>(k))] = c.outcomes[static_cast<size_t>(k)];
  return {{"trials", c.trials}, {"success", c.success}, {"outcomes", o}};
}

SimCounts sim_counts_from_json(const nlohmann::json& j) {
  SimCounts c;
  c.trials = j.at("trials");
  c.success = j.at("success");
  // "unstable" is absent from evaluations written before it was an outcome: then a state
  // MuJoCo reset stopped the whole evaluation, so every stored one had none.
  for (int k = 0; k < sim::kNumOutcomes; ++k)
    c.outcomes[static_cast<size_t>(k)] =
        j.at("outcomes").value(sim::outcome_name(static_cast<sim::Outcome>(k)), int64_t{0});
  return c;
}

SimCounts count(const std::vector<sim::TrialResult>& r, size_t begin, size_t end) {
  SimCounts c;
  for (size_t i = begin; i < end; ++i) {
    ++c.trials;
    c.success += r[i].outcome == sim::Outcome::Success;
    ++c.outcomes[static_cast<size_t>(r[i].outcome)];
  }
  return c;
}

// The observed object points (depth crop pixels labelled object), what the geometry-only peer
// plans on.
std::vector<Eigen::Vector3d> observed_object(const data::Sample& s, int S,
                                             Eigen::Vector3d& camera) {
  return crop_points(s, S, 2, camera);
}

// Pads of a grasp that closed on the object (stall width from the trial) at two different
// regions of the human's contact.
bool touches_intent(const Eigen::Matrix4d& T_wrist_grasp, const sim::TrialResult& r,
                    const Eigen::MatrixX3d& verts, const std::vector<bool>& in_contact,
                    const std::vector<int>& regions) {
  if (r.outcome == sim::Outcome::Collision || r.outcome == sim::Outcome::Missed ||
      r.outcome == sim::Outcome::Unstable)
    return false;
  const Eigen::Vector3d o = T_wrist_grasp.block<3, 1>(0, 3), x = T_wrist_grasp.block<3, 1>(0, 0);
  const std::array<Eigen::Vector3d, 2> jaws = {o - 0.5 * r.width * x, o + 0.5 * r.width * x};
  return labels::match_contacts(jaws, verts, in_contact, regions).accepted;
}

}  // namespace

TrialPlan plan_trials(size_t n_generated, const std::vector<int>& rgb_order,
                      const std::vector<int>& depth_order, size_t top_k, bool ranked_only,
                      size_t baselines, bool shared) {
  TrialPlan p;
  p.trial_of.assign(n_generated, n_generated);
  p.trial_of_depth.assign(n_generated, n_generated);
  auto simulate = [&](int g, std::vector<size_t>& list, size_t first,
                      std::vector<size_t>& trial_of) {
    const auto k = static_cast<size_t>(g);
    check(g >= 0 && k < n_generated, "eval --simulate", "a ranking names a grasp out of range");
    if (trial_of[k] != n_generated) return;
    trial_of[k] = first + list.size();
    list.push_back(k);
  };
  if (ranked_only) {
    for (size_t k = 0; k < std::min(top_k, rgb_order.size()); ++k)
      simulate(rgb_order[k], p.before, 0, p.trial_of);
  } else {
    for (size_t k = 0; k < n_generated; ++k) simulate(static_cast<int>(k), p.before, 0, p.trial_of);
  }
  if (shared) p.trial_of_depth = p.trial_of;
  const size_t first_after = p.before.size() + baselines;
  for (size_t k = 0; k < std::min(top_k, depth_order.size()); ++k)
    simulate(depth_order[k], p.after, first_after, p.trial_of_depth);
  if (shared)  // the grasps added after the baselines run for both rankings
    for (size_t k : p.after) p.trial_of[k] = p.trial_of_depth[k];
  return p;
}

namespace {

SampleSim simulate_sample(const sim::Simulator& simulator, const data::Sample& s, int64_t index,
                          int crop_size, const PoseSet& generated,
                          const std::vector<float>& contact_prob, const PoseSet& prior,
                          const PoseSet& thumb_index, const std::vector<int>& regions,
                          const Eigen::MatrixX3d& hand, const WristPlacement* placement,
                          const EvalOptions& o) {
  const int64_t max_labels = o.sim_max_labels;
  const bool peer_baseline = o.baselines, ranked_only = o.sim_ranked_only;
  const Eigen::Matrix4d T_obj_wrist = s.T_wrist_obj.inverse();
  // The rankings infer makes, before any trial: they only decide which grasps count for
  // success@1 / @10. Both see what infer sees: the estimated hand (`hand`, its wrist frame) and
  // its predicted contacts. Without depth (an RGB frame), and with the sample's depth crop as
  // the RGB-D frame's points around the hand, less those within hand_clearance of the
  // estimated hand (infer's rule: the demonstrating hand is gone when the robot grasps).
  // With a `placement` (Wrist::Estimated) the estimated hand and its grasps sit where infer
  // puts them in the true wrist frame: the reconstructed wrist for the RGB ranking, the
  // ICP-corrected one for the RGB-D ranking (eval/placement.hpp); the depth points stay put.
  struct Placed {
    PoseSet grasps;
    std::vector<Eigen::Vector3d> hand, contacts;
  };
  auto place = [&](const Eigen::Matrix4d* E) {
    Placed p;
    for (Eigen::Index v = 0; v < hand.rows(); ++v) {
      const Eigen::Vector3d x = hand.row(v).transpose();
      p.hand.push_back(E ? Eigen::Vector3d((*E * x.homogeneous()).head<3>()) : x);
      if (contact_prob[static_cast<size_t>(v)] >= o.rank.contact_threshold)
        p.contacts.push_back(p.hand.back());
    }
    if (!E) {
      p.grasps = generated;
    } else {
      for (const auto& T : generated) p.grasps.push_back(*E * T);
    }
    return p;
  };
  Placed rgb = place(placement ? &placement->T_wrist_rgb : nullptr);
  const Placed depth = place(placement ? &placement->T_wrist_depth : nullptr);
  const auto& gripper = labels::default_gripper();
  // The density is a function of the grasps' pairwise distances, which one rigid placement of
  // them all leaves unchanged.
  const auto density = grasp_density(generated);
  const auto ranking = rank_grasps(rgb.grasps, density, rgb.contacts, {}, false, gripper, o.rank);
  Eigen::Vector3d camera_unused;
  auto scene = crop_points(s, crop_size, -1, camera_unused);
  const auto observed = drop_hand_points(scene, depth.hand, o.rank.hand_clearance);
  const auto ranking_depth =
      rank_grasps(depth.grasps, density, depth.contacts, observed, true, gripper, o.rank);
  constexpr size_t kTopK = 10;  // success@10's grasps: planned, simulated and tallied alike
  const size_t top = std::min(kTopK, ranking.order.size());
  const size_t top_depth = std::min(kTopK, ranking_depth.order.size());
  std::vector<Eigen::Isometry3d> poses;
  auto add = [&](const PoseSet& set, const Eigen::Matrix4d& E = Eigen::Matrix4d::Identity()) {
    for (const auto& T : set) poses.emplace_back(T_obj_wrist * E * T);
  };
  // The prior's and the template's grasps are the estimate's like the generated ones; the
  // labels and the peer (planned on the observed points) are in the true wrist frame.
  const Eigen::Matrix4d E_rgb = placement ? placement->T_wrist_rgb : Eigen::Matrix4d::Identity();
  PoseSet labels;
  const int64_t G = s.num_grasps(), L = std::min<int64_t>(G, max_labels);
  for (int64_t k = 0; k < L; ++k) labels.push_back(s.T_wrist_grasp[static_cast<size_t>(k * G / L)]);
  PoseSet peer;
  if (peer_baseline) {
    Eigen::Vector3d camera;
    for (const auto& g :
         geometric_grasps(observed_object(s, crop_size, camera), camera, labels::default_gripper()))
      peer.push_back(g.T_frame_grasp);
  }
  const auto plan = plan_trials(
      generated.size(), ranking.order, ranking_depth.order, kTopK, ranked_only,
      labels.size() + prior.size() + thumb_index.size() + peer.size(), placement == nullptr);
  const auto& trial_of = plan.trial_of;
  for (size_t k : plan.before) poses.emplace_back(T_obj_wrist * rgb.grasps[k]);
  const size_t n_gen = poses.size();
  add(labels);
  const size_t n_lab = poses.size();
  add(prior, E_rgb);
  const size_t n_pri = poses.size();
  add(thumb_index, E_rgb);
  const size_t n_thu = poses.size();
  add(peer);
  const size_t n_peer = poses.size();
  for (size_t k : plan.after) poses.emplace_back(T_obj_wrist * depth.grasps[k]);
  const auto results = simulator.run_all(poses);
  if (o.on_ranking_case && !ranked_only) {
    RankingCase c;
    c.index = index;
    c.object = s.object_instance;
    c.generated = generated;
    c.contact_prob = contact_prob;
    c.hand_vertices = std::move(rgb.hand);
    c.scene = std::move(scene);
    for (size_t k = 0; k < generated.size(); ++k)
      c.outcomes.push_back(results[trial_of[k]].outcome);
    o.on_ranking_case(std::move(c));
  }
  SampleSim out;
  out.simulated = true;
  out.has_depth_ranking = true;
  auto tally = [&](const Ranking& r, const std::vector<size_t>& trial, size_t n, bool& top1,
                   SimCounts& top10) {
    for (size_t k = 0; k < n; ++k) {
      const auto outcome = results[trial[static_cast<size_t>(r.order[k])]].outcome;
      if (k == 0) top1 = outcome == sim::Outcome::Success;
      ++top10.trials;
      top10.success += outcome == sim::Outcome::Success;
      ++top10.outcomes[static_cast<size_t>(outcome)];
    }
  };
  tally(ranking, trial_of, top, out.top1, out.top10);
  tally(ranking_depth, plan.trial_of_depth, top_depth, out.top1_depth, out.top10_depth);
  if (placement) {
    out.has_placement = true;
    out.wrist_rotation_error = placement->rotation_error;
    out.wrist_translation_error = placement->translation_error;
    out.wrist_translation_error_icp = placement->translation_error_icp;
    out.wrist_rotation_error_icp = placement->rotation_error_icp;
    out.icp_applied = placement->icp.applied;
    out.rigid_applied = placement->rigid.applied;
    out.palm_applied = placement->palm.applied;
  }
  if (!ranked_only) out.generated = count(results, 0, n_gen);  // else: no trials, null rates
  out.labels = count(results, n_gen, n_lab);
  out.prior = count(results, n_lab, n_pri);
  out.thumb_index = count(results, n_pri, n_thu);
  out.peer = count(results, n_thu, n_peer);
  out.peer_top1 = !peer.empty() && results[n_thu].outcome == sim::Outcome::Success;
  Eigen::MatrixX3d V(static_cast<Eigen::Index>(s.hand_vertices.size() / 3), 3);
  for (Eigen::Index v = 0; v < V.rows(); ++v)
    for (int a = 0; a < 3; ++a) V(v, a) = s.hand_vertices[static_cast<size_t>(v * 3 + a)];
  std::vector<bool> touched(s.contact.size());
  for (size_t v = 0; v < touched.size(); ++v) touched[v] = s.contact[v] >= 0.5f;
  if (!ranked_only)
    for (size_t k = 0; k < n_gen; ++k)
      out.intent_generated += touches_intent(rgb.grasps[k], results[k], V, touched, regions);
  for (size_t k = 0; k < peer.size(); ++k)
    out.intent_peer += touches_intent(peer[k], results[n_thu + k], V, touched, regions);
  return out;
}

}  // namespace

SampleSim sample_sim_from_json(const nlohmann::json& j) {
  SampleSim s;
  if (j.is_null()) return s;
  s.simulated = true;
  s.top1 = j.at("top1");
  s.top10 = sim_counts_from_json(j.at("top10"));
  s.generated = sim_counts_from_json(j.at("generated"));
  s.labels = sim_counts_from_json(j.at("labels"));
  s.prior = sim_counts_from_json(j.at("prior"));
  s.thumb_index = sim_counts_from_json(j.at("thumb_index"));
  s.peer_top1 = j.at("peer_top1");
  s.peer = sim_counts_from_json(j.at("peer"));
  s.intent_generated = j.at("intent_generated");
  s.intent_peer = j.at("intent_peer");
  if (j.contains("top10_depth")) {
    s.has_depth_ranking = true;
    s.top1_depth = j.at("top1_depth");
    s.top10_depth = sim_counts_from_json(j.at("top10_depth"));
  }
  if (j.contains("wrist")) {
    const auto& w = j.at("wrist");
    s.has_placement = true;
    s.wrist_rotation_error = w.at("rotation_error");
    s.wrist_translation_error = w.at("translation_error");
    s.wrist_translation_error_icp = w.at("translation_error_icp");
    s.icp_applied = w.at("icp_applied");
    // Absent from evaluations written before the rigid refinement: the Z-only ICP alone, which
    // moves no rotation.
    s.wrist_rotation_error_icp = w.value("rotation_error_icp", s.wrist_rotation_error);
    s.rigid_applied = w.value("rigid_applied", false);
    s.palm_applied = w.value("palm_applied", false);  // absent before the palm's stage
  }
  return s;
}

nlohmann::json SampleMetrics::to_json() const {
  auto num = [](double x) { return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(); };
  nlohmann::json sim_json;
  if (sim.simulated) {
    sim_json = {{"top1", sim.top1},
                {"peer_top1", sim.peer_top1},
                {"peer", sim_counts_json(sim.peer)},
                {"intent_generated", sim.intent_generated},
                {"intent_peer", sim.intent_peer},
                {"top10", sim_counts_json(sim.top10)},
                {"generated", sim_counts_json(sim.generated)},
                {"labels", sim_counts_json(sim.labels)},
                {"prior", sim_counts_json(sim.prior)},
                {"thumb_index", sim_counts_json(sim.thumb_index)}};
    if (sim.has_depth_ranking) {
      sim_json["top1_depth"] = sim.top1_depth;
      sim_json["top10_depth"] = sim_counts_json(sim.top10_depth);
    }
    if (sim.has_placement)
      sim_json["wrist"] = {{"rotation_error", sim.wrist_rotation_error},
                           {"translation_error", sim.wrist_translation_error},
                           {"translation_error_icp", sim.wrist_translation_error_icp},
                           {"rotation_error_icp", sim.wrist_rotation_error_icp},
                           {"icp_applied", sim.icp_applied},
                           {"rigid_applied", sim.rigid_applied},
                           {"palm_applied", sim.palm_applied}};
  }
  nlohmann::json j = {
      {"index", index},
      {"class_id", class_id},
      {"emd", emd.emd},
      {"emd_rotation", emd.rotation},
      {"emd_translation", emd.translation},
      {"generated", emd.n},
      {"ground_truth", emd.m},
      {"coverage", cov.coverage},
      {"precision", cov.precision},
      {"emd_symmetric", emd_sym.emd},
      {"emd_symmetric_rotation", emd_sym.rotation},
      {"emd_symmetric_translation", emd_sym.translation},
      {"coverage_symmetric", cov_sym.coverage},
      {"precision_symmetric", cov_sym.precision},
      {"coverage_near", cov_near.coverage},
      {"precision_near", cov_near.precision},
      {"class_rank", rank},
      {"predicted_class", predicted_class},
      {"contact", {{"tp", contact.tp}, {"fp", contact.fp}, {"fn", contact.fn}, {"tn", contact.tn}}},
      {"prior_emd", num(prior_emd)},
      {"template_emd", num(template_emd)},
      {"floor_emd", num(floor_emd)},
      {"prior_emd_symmetric", num(prior_emd_sym)},
      {"template_emd_symmetric", num(template_emd_sym)},
      {"floor_emd_symmetric", num(floor_emd_sym)},
      {"sim", sim_json}};
  if (object >= 0) j["object"] = object;
  return j;
}

SampleMetrics SampleMetrics::from_json(const nlohmann::json& j) {
  auto opt = [&](const char* key) {
    const auto& v = j.at(key);
    return v.is_null() ? std::numeric_limits<double>::quiet_NaN() : v.get<double>();
  };
  SampleMetrics s;
  s.index = j.at("index");
  s.class_id = j.at("class_id");
  if (j.contains("object")) s.object = j.at("object");
  // to_json writes a NaN (not measured) as null.
  s.emd.emd = opt("emd");
  s.emd.rotation = opt("emd_rotation");
  s.emd.translation = opt("emd_translation");
  s.emd.n = j.at("generated");
  s.emd.m = j.at("ground_truth");
  s.emd_sym = s.emd;
  s.emd_sym.emd = opt("emd_symmetric");
  s.emd_sym.rotation = opt("emd_symmetric_rotation");
  s.emd_sym.translation = opt("emd_symmetric_translation");
  s.cov = {opt("coverage"), opt("precision")};
  s.cov_sym = {opt("coverage_symmetric"), opt("precision_symmetric")};
  s.cov_near = {opt("coverage_near"), opt("precision_near")};
  s.rank = j.at("class_rank");
  s.predicted_class = j.at("predicted_class");
  const auto& c = j.at("contact");
  s.contact = {c.at("tp"), c.at("fp"), c.at("fn"), c.at("tn")};
  s.prior_emd = opt("prior_emd");
  s.template_emd = opt("template_emd");
  s.floor_emd = opt("floor_emd");
  s.prior_emd_sym = opt("prior_emd_symmetric");
  s.template_emd_sym = opt("template_emd_symmetric");
  s.floor_emd_sym = opt("floor_emd_symmetric");
  if (!j.at("sim").is_null()) s.sim = sample_sim_from_json(j.at("sim"));
  return s;
}

namespace {
nlohmann::json stats_json(const std::vector<double>& v) {
  const auto s = stats(v);
  return {{"mean", s.mean}, {"std", s.std}, {"median", s.median}, {"n", s.n}};
}
}  // namespace

nlohmann::json EvalResult::summary() const {
  nlohmann::json j;
  j["name"] = name;
  j["method"] = method;
  j["variant"] = variant;
  j["samples"] = samples.size();
  j["seconds"] = seconds;
  ContactCounts c;
  int64_t top1 = 0, top3 = 0;
  for (const auto& s : samples) {
    c += s.contact;
    top1 += s.rank < 1;
    top3 += s.rank < 3;
  }
  const double n = std::max<double>(1.0, static_cast<double>(samples.size()));
  j["ta_top1"] = 100.0 * static_cast<double>(top1) / n;
  j["ta_top3"] = 100.0 * static_cast<double>(top3) / n;
  j["ca"] = 100.0 * c.accuracy();
  j["contact_precision"] = 100.0 * c.precision();
  j["contact_recall"] = 100.0 * c.recall();
  j["contact_f1"] = 100.0 * c.f1();
  j["emd"] = stats_json(finite_values(samples, [](const auto& s) { return s.emd.emd; }));
  j["emd_rotation"] =
      stats_json(finite_values(samples, [](const auto& s) { return s.emd.rotation; }));
  j["emd_translation"] =
      stats_json(finite_values(samples, [](const auto& s) { return s.emd.translation; }));
  j["emd_symmetric"] =
      stats_json(finite_values(samples, [](const auto& s) { return s.emd_sym.emd; }));
  j["emd_symmetric_rotation"] =
      stats_json(finite_values(samples, [](const auto& s) { return s.emd_sym.rotation; }));
  auto mean_pct = [&](auto f) { return 100.0 * stats(finite_values(samples, f)).mean; };
  j["coverage"] = mean_pct([](const auto& s) { return s.cov.coverage; });
  j["precision"] = mean_pct([](const auto& s) { return s.cov.precision; });
  j["coverage_symmetric"] = mean_pct([](const auto& s) { return s.cov_sym.coverage; });
  j["precision_symmetric"] = mean_pct([](const auto& s) { return s.cov_sym.precision; });
  j["coverage_near"] = mean_pct([](const auto& s) { return s.cov_near.coverage; });
  j["precision_near"] = mean_pct([](const auto& s) { return s.cov_near.precision; });
  auto base = [&](auto f) { return stats_json(finite_values(samples, f)); };
  j["baselines"] = {
      {"prior", base([](const auto& s) { return s.prior_emd; })},
      {"thumb_index", base([](const auto& s) { return s.template_emd; })},
      {"gt_split_half", base([](const auto& s) { return s.floor_emd; })},
      {"prior_symmetric", base([](const auto& s) { return s.prior_emd_sym; })},
      {"thumb_index_symmetric", base([](const auto& s) { return s.template_emd_sym; })},
      {"gt_split_half_symmetric", base([](const auto& s) { return s.floor_emd_sym; })}};
  // Simulated execution: rates in % over the simulated samples (success@1: share of samples
  // whose top-ranked grasp held; the others pool the trials).
  auto sim_block = [](const std::vector<const SampleMetrics*>& v) {
    SimCounts top10, top10_depth, gen, lab, pri, thu, peer;
    int64_t ns = 0, held1 = 0, peer_top1 = 0, intent_gen = 0, intent_peer = 0;
    int64_t n_depth = 0, held1_depth = 0;                // samples with the depth ranking measured
    std::vector<double> rot, trans, trans_icp, rot_icp;  // Wrist::Estimated's errors
    int64_t icp_applied = 0, rigid_applied = 0, palm_applied = 0;
    auto pool = [](SimCounts& a, const SimCounts& b) {
      a.trials += b.trials;
      a.success += b.success;
      for (size_t k = 0; k < a.outcomes.size(); ++k) a.outcomes[k] += b.outcomes[k];
    };
    for (const auto* s : v) {
      if (!s->sim.simulated) continue;
      ++ns;
      held1 += s->sim.top1;
      pool(top10, s->sim.top10);
      if (s->sim.has_depth_ranking) {
        ++n_depth;
        held1_depth += s->sim.top1_depth;
        pool(top10_depth, s->sim.top10_depth);
      }
      if (s->sim.has_placement) {
        rot.push_back(s->sim.wrist_rotation_error * 180.0 / std::numbers::pi);
        trans.push_back(1e3 * s->sim.wrist_translation_error);
        trans_icp.push_back(1e3 * s->sim.wrist_translation_error_icp);
        rot_icp.push_back(s->sim.wrist_rotation_error_icp * 180.0 / std::numbers::pi);
        icp_applied += s->sim.icp_applied;
        rigid_applied += s->sim.rigid_applied;
        palm_applied += s->sim.palm_applied;
      }
      pool(gen, s->sim.generated);
      pool(lab, s->sim.labels);
      pool(pri, s->sim.prior);
      pool(thu, s->sim.thumb_index);
      pool(peer, s->sim.peer);
      peer_top1 += s->sim.peer_top1;
      intent_gen += s->sim.intent_generated;
      intent_peer += s->sim.intent_peer;
    }
    auto share = [](int64_t a, int64_t b) {
      return b ? nlohmann::json(100.0 * static_cast<double>(a) / static_cast<double>(b))
               : nlohmann::json();
    };
    auto pct = [](const SimCounts& sc) {
      return sc.trials ? nlohmann::json(100.0 * sc.rate()) : nlohmann::json();
    };
    nlohmann::json outcomes = nlohmann::json::object();
    for (int k = 0; k < sim::kNumOutcomes; ++k)
      outcomes[sim::outcome_name(static_cast<sim::Outcome>(k))] =
          gen.outcomes[static_cast<size_t>(k)];
    return nlohmann::json(
        {{"samples", ns},
         {"success_at_1",
          ns ? nlohmann::json(100.0 * static_cast<double>(held1) / static_cast<double>(ns))
             : nlohmann::json()},
         {"success_at_10", pct(top10)},
         // Ranked with the depth crop: only when every simulated sample has
         // it (a mix would compare different sample sets).
         {"success_at_1_depth",
          n_depth && n_depth == ns ? share(held1_depth, ns) : nlohmann::json()},
         {"success_at_10_depth", n_depth && n_depth == ns ? pct(top10_depth) : nlohmann::json()},
         {"success_all", pct(gen)},
         {"labels", pct(lab)},
         {"prior", pct(pri)},
         {"thumb_index", pct(thu)},
         {"peer_at_1", peer.trials ? share(peer_top1, ns) : nlohmann::json()},
         {"peer_all", pct(peer)},
         {"intent_generated", share(intent_gen, gen.trials)},
         {"intent_peer", share(intent_peer, peer.trials)},
         {"outcomes", outcomes},
         // Wrist::Estimated: medians over the simulated samples of the estimate's wrist error
         // (degrees, millimetres) before and after the ICP, and the share the ICP corrected.
         {"wrist",
          rot.empty()
              ? nlohmann::json()
              : nlohmann::json(
                    {{"samples", rot.size()},
                     {"rotation_error_deg", stats(rot).median},
                     {"translation_error_mm", stats(trans).median},
                     {"translation_error_icp_mm", stats(trans_icp).median},
                     {"rotation_error_icp_deg", stats(rot_icp).median},
                     {"icp_applied", share(icp_applied, static_cast<int64_t>(rot.size()))},
                     {"rigid_applied", share(rigid_applied, static_cast<int64_t>(rot.size()))},
                     {"palm_applied", share(palm_applied, static_cast<int64_t>(rot.size()))}})}});
  };
  std::vector<const SampleMetrics*> all;
  for (const auto& s : samples) all.push_back(&s);
  j["sim"] = sim_block(all);
  // Wrist::Estimated: the same rates over the quarters of the simulated samples by the
  // estimate's wrist rotation error (what the ICP, a translation, cannot correct).
  std::vector<const SampleMetrics*> placed;
  for (const auto* x : all)
    if (x->sim.simulated && x->sim.has_placement) placed.push_back(x);
  if (placed.size() >= 4) {
    std::stable_sort(placed.begin(), placed.end(), [](const auto* a, const auto* b) {
      return a->sim.wrist_rotation_error < b->sim.wrist_rotation_error;
    });
    nlohmann::json bins = nlohmann::json::array();
    const size_t P = placed.size();
    for (size_t q = 0; q < 4; ++q) {
      const std::vector<const SampleMetrics*> v(
          placed.begin() + static_cast<long>(q * P / 4),
          placed.begin() + static_cast<long>((q + 1) * P / 4));
      constexpr double deg = 180.0 / std::numbers::pi;
      bins.push_back({{"rotation_error_deg_min", v.front()->sim.wrist_rotation_error * deg},
                      {"rotation_error_deg_max", v.back()->sim.wrist_rotation_error * deg},
                      {"sim", sim_block(v)}});
    }
    j["sim_by_wrist_rotation"] = bins;
  }
  std::map<int, std::vector<const SampleMetrics*>> by_type;
  for (const auto& s : samples) by_type[s.class_id].push_back(&s);
  nlohmann::json pt = nlohmann::json::object();
  for (const auto& [id, v] : by_type) {
    ContactCounts cc;
    std::vector<double> e, es_sym;
    int64_t hit = 0;
    for (const auto* s : v) {
      cc += s->contact;
      e.push_back(s->emd.emd);
      es_sym.push_back(s->emd_sym.emd);
      hit += s->rank < 1;
    }
    const auto es = stats(e);
    pt[std::to_string(id)] = {
        {"name", data::grasp_type_name(id)},
        {"samples", v.size()},
        {"ca", 100.0 * cc.accuracy()},
        {"contact_f1", 100.0 * cc.f1()},
        {"ta_top1", 100.0 * static_cast<double>(hit) / static_cast<double>(v.size())},
        {"emd", es.mean},
        {"emd_std", es.std},
        {"emd_symmetric", stats(es_sym).mean},
        {"sim", sim_block(v)}};
  }
  j["per_type"] = pt;
  std::map<std::pair<int, int>, int64_t> pairs;
  for (const auto& s : samples) ++pairs[{s.class_id, s.predicted_class}];
  nlohmann::json confusion = nlohmann::json::array();
  for (const auto& [tp, count] : pairs)
    confusion.push_back({{"true", tp.first}, {"predicted", tp.second}, {"count", count}});
  j["confusion"] = confusion;
  return j;
}

sampling::HandInputs hand_inputs(const model::GraspModel& m, const data::Dataset& ds,
                                 const std::vector<int64_t>& idx) {
  const auto& pc = m->config().perception;
  const bool with_image = pc.uses_image();
  std::unique_ptr<train::FeatureStore> feats;
  if (with_image && pc.backbone.kind == "dinov2" && sfs::exists(sfs::path(ds.dir()) / "features"))
    feats = std::make_unique<train::FeatureStore>(ds, train::feature_key(pc.backbone));
  const auto b = train::make_batch(ds, idx, 0, 1, with_image, feats.get());
  sampling::HandInputs in;
  in.hand = b.hand;
  in.image = b.image;
  in.tokens = b.tokens;
  if (pc.variant == model::Variant::ContactOracle) in.contact = b.contact;
  return in;
}

namespace {
// M draws of the generator's untrained prior, in metres.
PoseSet prior_poses(model::GraspModel& m, int64_t M, uint64_t seed) {
  torch::NoGradGuard g;
  auto gen = at::detail::createCPUGenerator(Rng::derive(seed, stream::kEvalPrior, 0));
  const auto& mc = m->config();
  const auto x = mc.method == model::Method::Flow
                     ? generative::sample_prior(M, mc.prior, torch::TensorOptions(), gen)
                     : generative::sde_prior(M, mc.score, torch::TensorOptions(), gen);
  return se3::to_pose_set(se3::from_rt(
      x.R.to(torch::kDouble), m->denormalize(x.p.to(m->device())).to(torch::kCPU, torch::kDouble)));
}
}  // namespace

std::vector<int64_t> eval_indices(int64_t split_size, int64_t max_samples) {
  const int64_t n = max_samples > 0 ? std::min(max_samples, split_size) : split_size;
  std::vector<int64_t> idx;
  for (int64_t k = 0; k < n; ++k) idx.push_back(k * split_size / n);
  return idx;
}

std::optional<data::ObjectOverlap> training_overlap(const std::string& model_dir,
                                                    const data::Dataset& ds, int64_t max_samples) {
  const auto path = (std::filesystem::path(model_dir) / data::kTrainingObjectsFile).string();
  if (!std::filesystem::exists(path)) return std::nullopt;
  const auto t = data::read_training_objects(path);
  return data::object_overlap(ds, eval_indices(ds.size(), max_samples), t.objects);
}

EvalResult evaluate(model::GraspModel& m, const data::Dataset& ds, const EvalOptions& o,
                    const std::string& name, bool quiet) {
  check(ds.size() > 0, ds.dir(), "the '" + o.split + "' split is empty");
  check(o.hands_per_batch >= 1, "eval", "hands_per_batch must be >= 1");
  check(o.coverage_radius > 0, "eval", "coverage_radius must be > 0");
  check(o.near_translation > 0 && o.near_rotation > 0, "eval",
        "near_translation and near_rotation must be > 0");
  o.rank.validate("eval ranking");
  // The ranking sweep re-ranks the generated grasps in the true wrist frame (RankingCase).
  check(!(o.on_ranking_case && o.wrist == Wrist::Estimated), "eval",
        "the ranking sweep ranks at the true wrist; it cannot run with the estimated wrist");
  const auto idx = eval_indices(ds.size(), o.max_samples);
  const auto n = static_cast<int64_t>(idx.size());
  EvalResult r;
  r.name = name;
  r.method = model::method_name(m->config().method);
  r.variant = model::variant_name(m->config().perception.variant);
  check(o.hand_model != "procedural" || ds.source() != "hograspnet", ds.dir(),
        "the samples' hands are MANO hands (source hograspnet): pass their MANO model "
        "(eval --hand MANO_RIGHT.npz --regions merged_vertex_assignment.txt)");
  // The labeller's fingertip convention (label-hograspnet), for MANO; the procedural hand has one.
  const auto hand_ptr =
      hand::make_hand_model(o.hand_model, o.hand_regions, hand::FingertipConvention::HOGraspNet);
  const hand::HandModel& hand_model = *hand_ptr;
  const auto& tips = hand_model.data().fingertips;
  const Eigen::Vector3d palm(o.sampler.guidance.palm_axis[0], o.sampler.guidance.palm_axis[1],
                             o.sampler.guidance.palm_axis[2]);
  std::map<int, std::unique_ptr<sim::Simulator>> simulators;  // per object instance
  std::vector<int> regions;  // the hand model's region per vertex (what the labels used)
  {
    const auto rt = hand_model.data().regions.to(torch::kInt).contiguous();
    regions.assign(rt.data_ptr<int>(), rt.data_ptr<int>() + rt.numel());
  }
  // The hand model's faces, for the ICP's camera-facing vertices.
  const Eigen::MatrixX3i faces =
      o.wrist == Wrist::Estimated ? hand::faces_matrix(hand_model) : Eigen::MatrixX3i();
  const std::vector<bool> palm_flags = o.wrist == Wrist::Estimated && o.icp_rigid &&
                                               o.icp_rigid_vertices != render::RigidVertices::Hand
                                           ? hand::palm_vertices(hand_model)
                                           : std::vector<bool>();
  std::optional<Progress> bar;
  if (!quiet) bar.emplace("eval " + name, n, "samples");
  const auto t0 = std::chrono::steady_clock::now();
  for (int64_t b0 = 0; b0 < n; b0 += o.hands_per_batch) {
    const int64_t b1 = std::min(n, b0 + o.hands_per_batch);
    const std::vector<int64_t> chunk(idx.begin() + b0, idx.begin() + b1);
    auto so = o.sampler;
    so.seed = Rng::derive(o.sampler.seed, stream::kEvalHands, static_cast<uint64_t>(b0));
    const auto gs = sampling::sample_grasps(m, hand_inputs(m, ds, chunk), so);
    const auto probs = torch::sigmoid(gs.perception.contact_logits).contiguous();
    const auto logits = gs.perception.class_logits.contiguous();
    for (int64_t k = 0; k < b1 - b0; ++k) {
      auto s = ds.get(chunk[static_cast<size_t>(k)]);
      if (o.simulate && o.depth_noise.enabled()) {
        // What a depth camera would have measured, before the ICP, the rankings or the peer
        // read the crop (eval/evaluate.hpp, EvalOptions::depth_noise).
        auto rng = Rng::of(o.sampler.seed, stream::kDepthNoise,
                           static_cast<uint64_t>(chunk[static_cast<size_t>(k)]));
        render::add_depth_noise(s.depth, ds.crop_size(), ds.crop_size(), o.depth_noise, rng);
      }
      const Eigen::MatrixX3d hand =
          o.baselines || o.simulate ? estimated_hand_vertices(hand_model, s) : Eigen::MatrixX3d();
      SampleMetrics sm;
      sm.index = chunk[static_cast<size_t>(k)];
      sm.class_id = s.class_id;
      sm.object = s.object_instance;
      const auto gen = se3::to_pose_set(gs.T_wrist_grasp[k]);
      constexpr auto sym = Symmetry::FingerSwap;
      sm.emd = emd(gen, s.T_wrist_grasp);
      sm.cov = coverage(gen, s.T_wrist_grasp, o.coverage_radius);
      sm.emd_sym = emd(gen, s.T_wrist_grasp, 1.0, sym);
      sm.cov_sym = coverage(gen, s.T_wrist_grasp, o.coverage_radius, sym);
      sm.cov_near = coverage_within(gen, s.T_wrist_grasp, o.near_translation, o.near_rotation, sym);
      const float* lp = logits[k].data_ptr<float>();
      const std::vector<float> class_logits(lp, lp + logits.size(1));
      sm.rank = class_rank(class_logits, s.class_id - 1);
      sm.predicted_class = static_cast<int>(top_class(class_logits) + 1);
      const float* pp = probs[k].data_ptr<float>();
      sm.contact = contact_counts(std::vector<float>(pp, pp + probs.size(1)), s.contact);
      PoseSet prior, thumb;
      if (o.baselines) {
        prior = prior_poses(m, o.sampler.grasps, static_cast<uint64_t>(sm.index));
        sm.prior_emd = emd(prior, s.T_wrist_grasp).emd;
        sm.prior_emd_sym = emd(prior, s.T_wrist_grasp, 1.0, sym).emd;
        thumb = {thumb_index_grasp(hand, tips, palm).T_wrist_grasp};
        sm.template_emd = emd(thumb, s.T_wrist_grasp).emd;
        sm.template_emd_sym = emd(thumb, s.T_wrist_grasp, 1.0, sym).emd;
        sm.floor_emd = split_half_emd(s.T_wrist_grasp, static_cast<uint64_t>(sm.index));
        sm.floor_emd_sym = split_half_emd(s.T_wrist_grasp, static_cast<uint64_t>(sm.index), sym);
      }
      if (o.simulate && s.object_shape[0] >= 0) {
        auto& simulator = simulators[s.object_instance];
        if (!simulator) {
          labels::Primitive shape;
          shape.kind = static_cast<labels::Primitive::Kind>(static_cast<int>(s.object_shape[0]));
          shape.dims = {s.object_shape[1], s.object_shape[2], s.object_shape[3]};
          simulator = std::make_unique<sim::Simulator>(
              labels::default_gripper(), sim::SimObject::from_primitive(shape), o.sim);
        }
        std::optional<WristPlacement> placement;
        if (o.wrist == Wrist::Estimated)
          placement = estimated_wrist(
              s, ds.crop_size(), hand, faces, {}, o.icp_rigid ? &o.icp_rigid_options : nullptr,
              o.icp_rigid_vertices, palm_flags.empty() ? nullptr : &palm_flags);
        sm.sim = simulate_sample(*simulator, s, sm.index, ds.crop_size(), gen,
                                 std::vector<float>(pp, pp + probs.size(1)), prior, thumb, regions,
                                 hand, placement ? &*placement : nullptr, o);
      }
      r.samples.push_back(sm);
    }
    if (bar) bar->advance(b1 - b0);
  }
  r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (bar) bar->finish();
  return r;
}

}  // namespace hgf::eval
