#include "eval/report.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <sstream>
#include <tuple>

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
#include "hand/procedural.hpp"
#include "labels/antipodal.hpp"
#include "labels/gripper.hpp"
#include "render/camera.hpp"
#include "render/plot.hpp"
#include "sim/simulator.hpp"
#include "train/features.hpp"
#include "train/trainer.hpp"

namespace hgf::eval {

namespace sfs = std::filesystem;

void write_emd_histogram(const std::vector<EvalResult>& results, const std::string& path,
                         const std::string& title) {
  std::vector<std::pair<std::string, std::vector<double>>> sets;
  for (const auto& r : results)
    sets.emplace_back(r.name, finite_values(r.samples, [](const auto& s) { return s.emd.emd; }));
  if (!results.empty()) {
    auto pr = finite_values(results[0].samples, [](const auto& s) { return s.prior_emd; });
    auto tp = finite_values(results[0].samples, [](const auto& s) { return s.template_emd; });
    if (!pr.empty()) sets.emplace_back("untrained prior", pr);
    if (!tp.empty()) sets.emplace_back("thumb-index template", tp);
    auto fl = finite_values(results[0].samples, [](const auto& s) { return s.floor_emd; });
    if (!fl.empty()) sets.emplace_back("GT split halves (reference)", fl);
  }
  double hi = 0;
  for (const auto& [_, v] : sets)
    for (double x : v) hi = std::max(hi, x);
  if (hi <= 0) hi = 1;
  constexpr int bins = 30;
  std::vector<render::Series> series;
  for (const auto& [label, v] : sets) {
    render::Series s{label, {}, {}};
    std::vector<double> count(bins, 0.0);
    for (double x : v)
      count[static_cast<size_t>(std::min(bins - 1, static_cast<int>(x / hi * bins)))] += 1;
    for (int b = 0; b < bins; ++b) {
      const double f =
          v.empty() ? 0.0 : count[static_cast<size_t>(b)] / static_cast<double>(v.size());
      s.x.push_back(hi * b / bins);
      s.y.push_back(f);
      s.x.push_back(hi * (b + 1) / bins);
      s.y.push_back(f);
    }
    series.push_back(std::move(s));
  }
  render::line_plot(path, series,
                    {title, "EMD per sample (m + rad)", "frequency", false, 900, 500});
}

namespace {
std::string fmt(double x, int prec = 2) {
  return format_fixed(x, prec);
}
std::string variant_label(const std::string& v) {
  if (v == "hand-only") return "w/o image (hand only)";
  if (v == "image") return "w/ image";
  if (v == "image+codebook") return "w/ image CB";
  if (v == "contact-oracle") return "w/ Contact (oracle)";
  return v;
}
std::string method_label(const std::string& m) {
  return m == "flow" ? "HOGraspFlow" : "HOGraspDiff";
}
}  // namespace

void write_report(const std::vector<EvalResult>& results, const EvalOptions& o,
                  const std::string& out_dir, const std::string& title, const std::string& notes) {
  std::error_code ec;
  sfs::create_directories(out_dir, ec);
  check(!ec, out_dir, "cannot create the report folder: " + ec.message());
  nlohmann::json metrics = {{"options", o.to_json()}, {"results", nlohmann::json::array()}};
  std::vector<nlohmann::json> sums;
  for (const auto& r : results) {
    sums.push_back(r.summary());
    metrics["results"].push_back(sums.back());
    if (r.seen_in_training)
      metrics["results"].back()["seen_in_training"] = r.seen_in_training->to_json();
  }
  fs::write_file_atomic((sfs::path(out_dir) / "metrics.json").string(), metrics.dump(2) + "\n");
  std::ostringstream per;
  for (const auto& r : results)
    for (const auto& s : r.samples) {
      auto j = s.to_json();
      j["result"] = r.name;
      per << j.dump() << "\n";
    }
  fs::write_file_atomic((sfs::path(out_dir) / "per_sample.jsonl").string(), per.str());
  write_emd_histogram(results, (sfs::path(out_dir) / "emd_hist.png").string(),
                      "EMD per sample, split " + o.split);

  std::ostringstream md;
  md << "# " << title << "\n\n";
  md << "Split `" << o.split << "`, " << (results.empty() ? 0 : results[0].samples.size())
     << " samples; " << o.sampler.grasps << " generated grasps per sample against all of its "
     << "ground-truth grasps. EMD: exact optimal transport with uniform weights, cost "
     << "sqrt(|Log(R_aᵀR_b)|² + |p_a − p_b|²) in radians and metres (1:1), wrist frame. "
     << "CA: per-vertex contact accuracy (predicted sigmoid ≥ 0.5 vs label ≥ 0.5); TA: taxonomy "
     << "accuracy. Flow: " << generative::ode_solver_name(o.sampler.ode.solver) << ", "
     << o.sampler.ode.steps << " steps; diffusion: "
     << (o.sampler.sde.probability_flow ? "probability-flow ODE" : "Euler–Maruyama") << ", "
     << o.sampler.sde.steps << " steps; CFG w = " << o.sampler.cfg_weight << "; approach guidance "
     << (o.sampler.guidance.enabled ? "θ_thr = " + fmt(o.sampler.guidance.threshold) +
                                          ", λ_gd = " + fmt(o.sampler.guidance.weight, 4)
                                    : std::string("off"))
     << ".\n\n";
  for (const auto& r : results) {
    if (!r.seen_in_training) continue;
    const auto& seen = *r.seen_in_training;
    const std::string who = results.size() > 1 ? r.name + ": " : "";
    if (seen.objects_seen == 0)
      md << who << "Seen in training: " << seen.describe()
         << " (the model folder's training_objects.json): every sample measures an unseen "
            "object.\n\n";
    else
      md << "**" << who << "Seen in training: " << seen.describe()
         << " are in the model's training split** (its training_objects.json): those samples "
            "measure objects the model was trained on, not unseen ones.\n\n";
  }
  md << "Symmetric: the same with the finger-swap invariant distance (the minimum over a grasp and "
        "its half turn about the approach axis, which is the same physical grasp; eval/emd.hpp). "
        "F1: contact F1 of the in-contact class, the headline contact number (CA is inflated by "
        "the "
        "many non-contact vertices).\n\n";
  md << "## Table 1 layout: TA, CA, EMD\n\n| Baseline | TA(%) ↑ | CA(%) ↑ | contact F1(%) ↑ | EMD "
        "↓ | "
        "EMD symmetric ↓ |\n| --- | --- | --- | --- | --- | --- |\n";
  auto mean_std = [](const nlohmann::json& st) {
    return fmt(st["mean"].get<double>(), 3) + " ± " + fmt(st["std"].get<double>(), 3);
  };
  for (const std::string method : {"diffusion", "flow"}) {
    bool any = false;
    for (size_t k = 0; k < results.size(); ++k) {
      if (results[k].method != method) continue;
      if (!any) md << "| *" << method_label(method) << "* | | | | | |\n";
      any = true;
      const auto& s = sums[k];
      md << "| " << variant_label(results[k].variant) << " | " << fmt(s["ta_top1"].get<double>())
         << " | " << fmt(s["ca"].get<double>()) << " | " << fmt(s["contact_f1"].get<double>())
         << " | " << mean_std(s["emd"]) << " | " << mean_std(s["emd_symmetric"]) << " |\n";
    }
  }
  if (!results.empty() && o.baselines) {
    std::map<std::string, bool> seen;
    for (size_t k = 0; k < results.size(); ++k) {
      if (seen[results[k].method]) continue;
      seen[results[k].method] = true;
      const auto& b = sums[k]["baselines"];
      md << "| untrained prior (" << method_label(results[k].method) << ") | – | – | – | "
         << mean_std(b["prior"]) << " | " << mean_std(b["prior_symmetric"]) << " |\n";
    }
    const auto& b = sums[0]["baselines"];
    md << "| thumb–index template | – | – | – | " << mean_std(b["thumb_index"]) << " | "
       << mean_std(b["thumb_index_symmetric"]) << " |\n";
    md << "| ground truth vs ground truth, split halves (scale reference) | – | – | – | "
       << mean_std(b["gt_split_half"]) << " | " << mean_std(b["gt_split_half_symmetric"]) << " |\n";
  }
  const std::string near = fmt(100.0 * o.near_translation, 0) + " cm & " +
                           fmt(o.near_rotation * 180.0 / 3.14159265358979323846, 0) + "°";
  md << "\n## All metrics\n\nCoverage: share of the labels with a generated grasp near them; "
        "precision: share of the generated grasps near some label. `@ "
     << fmt(o.coverage_radius) << "`: within " << fmt(o.coverage_radius)
     << " of the mixed distance (m + rad); `" << near << "`: translation within "
     << fmt(100.0 * o.near_translation, 0) << " cm and rotation within "
     << fmt(o.near_rotation * 180.0 / 3.14159265358979323846, 0)
     << "° (each on its own, finger-swap symmetric), what a robot user reads directly.\n\n"
     << "| model | TA top-3 | contact P / R / F1 (%) | EMD median | EMD rot (rad) | EMD trans (m) "
        "| symmetric EMD rot (rad) | coverage / precision (%) @ "
     << fmt(o.coverage_radius) << " | symmetric @ " << fmt(o.coverage_radius) << " | " << near
     << " | s / sample |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n";
  auto cp = [](const nlohmann::json& s, const std::string& suffix) {
    return fmt(s["coverage" + suffix].get<double>(), 1) + " / " +
           fmt(s["precision" + suffix].get<double>(), 1);
  };
  for (size_t k = 0; k < results.size(); ++k) {
    const auto& s = sums[k];
    md << "| " << results[k].name << " | " << fmt(s["ta_top3"].get<double>()) << " | "
       << fmt(s["contact_precision"].get<double>(), 1) << " / "
       << fmt(s["contact_recall"].get<double>(), 1) << " / "
       << fmt(s["contact_f1"].get<double>(), 1) << " | " << fmt(s["emd"]["median"].get<double>(), 3)
       << " | " << fmt(s["emd_rotation"]["mean"].get<double>(), 3) << " | "
       << fmt(s["emd_translation"]["mean"].get<double>(), 4) << " | "
       << fmt(s["emd_symmetric_rotation"]["mean"].get<double>(), 3) << " | " << cp(s, "") << " | "
       << cp(s, "_symmetric") << " | " << cp(s, "_near") << " | "
       << fmt(results[k].seconds /
                  std::max<double>(1.0, static_cast<double>(results[k].samples.size())),
              3)
       << " |\n";
  }
  // Per-type table (the paper's Table 2 layout): CA and EMD per grasp type.
  std::vector<std::string> types;
  if (!sums.empty())
    for (const auto& [id, _] : sums[0]["per_type"].items()) types.push_back(id);
  std::sort(types.begin(), types.end(),
            [](const auto& a, const auto& b) { return std::stoi(a) < std::stoi(b); });
  // One row per result, one column per grasp type; `cell` formats a result's per-type entry.
  auto per_type_table = [&](const std::string& heading,
                            const std::function<std::string(const nlohmann::json&)>& cell) {
    if (types.empty()) return;
    md << heading << "\n\n| model |";
    for (const auto& id : types)
      md << " " << id << " " << sums[0]["per_type"][id]["name"].get<std::string>()
         << " (n = " << sums[0]["per_type"][id]["samples"].get<int64_t>() << ") |";
    md << "\n| --- |";
    for (size_t k = 0; k < types.size(); ++k) md << " --- |";
    md << "\n";
    for (size_t k = 0; k < results.size(); ++k) {
      md << "| " << results[k].name << " |";
      for (const auto& id : types) {
        const auto& pt = sums[k]["per_type"];
        md << " " << (pt.contains(id) ? cell(pt[id]) : std::string("–")) << " |";
      }
      md << "\n";
    }
  };
  per_type_table("\n## Per grasp type: CA(%) / contact F1(%) / EMD / symmetric EMD",
                 [](const nlohmann::json& e) {
                   return fmt(e["ca"].get<double>(), 1) + " / " +
                          fmt(e["contact_f1"].get<double>(), 1) + " / " +
                          fmt(e["emd"].get<double>(), 3) + " / " +
                          fmt(e["emd_symmetric"].get<double>(), 3);
                 });
  // Which grasp types the taxonomy head confuses: the off-diagonal entries of each model's
  // confusion matrix, most frequent first.
  if (!types.empty()) {
    md << "\n## Taxonomy confusions\n\nThe misclassified test samples of each model, as true "
          "type → predicted type: samples (the off-diagonal entries of the confusion matrix, "
          "`confusion` in metrics.json).\n\n| model | TA(%) | misclassified |\n| --- | --- | --- "
          "|\n";
    auto type_label = [](int id) {
      return id == 0 ? std::string("a tie") : std::to_string(id) + " " + data::grasp_type_name(id);
    };
    for (size_t k = 0; k < results.size(); ++k) {
      std::vector<std::tuple<int64_t, int, int>> off;  // (count, true, predicted)
      for (const auto& e : sums[k]["confusion"])
        if (e["true"] != e["predicted"])
          off.emplace_back(e["count"].get<int64_t>(), e["true"].get<int>(),
                           e["predicted"].get<int>());
      std::sort(off.begin(), off.end(), [](const auto& a, const auto& b) {
        if (std::get<0>(a) != std::get<0>(b)) return std::get<0>(a) > std::get<0>(b);
        return std::make_pair(std::get<1>(a), std::get<2>(a)) <
               std::make_pair(std::get<1>(b), std::get<2>(b));
      });
      std::string cells;
      for (const auto& [count, t, p] : off)
        cells += (cells.empty() ? "" : "; ") + type_label(t) + " → " + type_label(p) + ": " +
                 std::to_string(count);
      md << "| " << results[k].name << " | " << fmt(sums[k]["ta_top1"].get<double>(), 1) << " | "
         << (cells.empty() ? std::string("none") : cells) << " |\n";
    }
  }
  // Simulated execution (docs/simulation.md).
  const bool any_sim = std::any_of(sums.begin(), sums.end(), [](const auto& s) {
    return s["sim"]["samples"].template get<int64_t>() > 0;
  });
  auto pct = [](const nlohmann::json& v) {
    return v.is_number() ? fmt(v.get<double>(), 1) : std::string("–");
  };
  if (any_sim) {
    const auto& s0 = sums[0]["sim"];
    // The RGB-D ranking's columns when some evaluation measured it (older cached ones did not).
    const bool any_depth = std::any_of(sums.begin(), sums.end(), [](const auto& s) {
      return s["sim"].contains("success_at_1_depth") && s["sim"]["success_at_1_depth"].is_number();
    });
    md << "\n## Simulated execution (MuJoCo): success (%)\n\nEach grasp executed on its object "
          "by a simulated parallel-jaw gripper (close under force control, gravity, lift, shake; "
          "docs/simulation.md), on "
       << s0["samples"].get<int64_t>()
       << " samples whose object is an analytic solid. success@1: the top-ranked generated grasp "
          "(ranked as `infer` ranks them on an RGB frame: density^"
       << format_number(o.rank.density_power)
       << " × agreement with the contacts predicted on the estimated hand, σ "
       << format_number(o.rank.contact_sigma * 100) << " cm"
       << (o.rank.contact_obstacles && o.rank.collision_check
               ? std::string("; grasps whose gripper, opened fully") +
                     (o.rank.collision_at_max_opening ? ""
                                                      : " (with depth: to the planned width)") +
                     (o.rank.box_inflation > 0
                          ? " and grown by " + format_number(o.rank.box_inflation * 1000) + " mm"
                          : std::string()) +
                     ", holds more than " + std::to_string(o.rank.max_collision_points) +
                     " of the predicted contact vertices (where the object touches the hand) "
                     "are ranked after the others, in both rankings"
               : std::string())
       << ") held; success@10: the top 10; all: every generated grasp. ";
    if (any_depth)
      md << "RGB-D: the same ranked as `infer` ranks them on an RGB-D frame, the sample's depth "
            "crop (its hand and object pixels, not infer's full-resolution sphere around the "
            "hand) as the frame's depth, less the points within the hand clearance of the "
            "estimated hand ("
         << format_number(o.rank.hand_clearance * 100)
         << " cm: the demonstrating hand is gone when the robot grasps): grasps whose gripper ("
         << (o.rank.collision_at_max_opening ? "opened fully" : "opened to the planned width")
         << (o.rank.box_inflation > 0
                 ? ", its boxes grown by " + format_number(o.rank.box_inflation * 1000) + " mm"
                 : std::string())
         << ") holds more than " << o.rank.max_collision_points
         << " depth points, or whose object does not fit the opening, are dropped before the "
            "top 10 are taken (eval/ranking.hpp); a sample with none left counts as a failure at "
            "@1 and adds no trials at @10. ";
    if (o.wrist == Wrist::True) {
      md << "Placement: the generated grasps read in the sample's true wrist frame (as if the "
            "hand estimate's wrist were right; `eval --wrist estimated` places them as `infer` "
            "does). ";
    } else {
      md << "Placement (`--wrist estimated`): as `infer` places them — generated in the "
            "estimated hand's wrist frame and mapped through the reconstructed wrist (RGB), or "
            "through it after the Z-only ICP on the depth crop (RGB-D), onto the object in its "
            "true place; the prior and the template likewise, the labels and the peer in the "
            "true frame (eval/placement.hpp). ";
      if (o.icp_rigid)
        md << "With `--icp-rigid` the RGB-D placement also has the rigid refinement after the "
              "Z-only ICP (render/icp.hpp: the hand registered to the depth in six degrees of "
              "freedom, kept when more of its vertices agree with the depth; registering "
           << (o.icp_rigid_vertices == render::RigidVertices::Palm
                   ? "the palm's camera-facing vertices"
                   : "every camera-facing vertex")
           << (o.icp_rigid_options.solver == render::RigidSolver::Welsch
                   ? " with the annealed Welsch kernel"
                   : " by trimmed ICP")
           << ", from "
           << (o.icp_rigid_options.restart_angle > 0
                   ? "the estimate and " + std::to_string(2 * o.icp_rigid_options.restart_axes) +
                         " restarts turned by ±" +
                         fmt(o.icp_rigid_options.restart_angle * 180 / 3.14159265358979323846, 0) +
                         "°"
                   : std::string("the estimate alone"))
           << (o.icp_rigid_vertices == render::RigidVertices::HandThenPalm
                   ? "; then the palm's vertices from there, one start, kernel widths " +
                         [&] {
                           std::string w;
                           for (const double x : o.icp_rigid_options.palm_widths)
                             w += (w.empty() ? "" : ", ") + fmt(x * 1e3, 1);
                           return w;
                         }() +
                         " mm"
                   : std::string())
           << "). ";
      const auto& w = s0["wrist"];
      if (w.is_object()) {
        md << "The estimate's wrist error, median over the samples: "
           << fmt(w["rotation_error_deg"].get<double>(), 1) << "° rotation, "
           << fmt(w["translation_error_mm"].get<double>(), 1) << " mm translation; after the "
           << (o.icp_rigid ? "ICP and the rigid refinement " : "ICP ")
           << fmt(w["rotation_error_icp_deg"].get<double>(), 1) << "° and "
           << fmt(w["translation_error_icp_mm"].get<double>(), 1) << " mm (the ICP corrected "
           << pct(w["icp_applied"]) << " % of the samples";
        if (o.icp_rigid) md << ", the rigid refinement " << pct(w["rigid_applied"]) << " %";
        if (o.icp_rigid && o.icp_rigid_vertices == render::RigidVertices::HandThenPalm &&
            w.contains("palm_applied"))
          md << ", its palm stage " << pct(w["palm_applied"]) << " %";
        md << "); success by the estimate's rotation error below. ";
      }
    }
    if (o.depth_noise.enabled())
      md << "Depth (`--depth-noise " << o.depth_noise.level
         << "`): each depth crop carries a time-of-flight camera's errors before the ICP, the "
            "RGB-D ranking and the peer read it (render/depth_noise.hpp): "
         << fmt(1e3 * o.depth_noise.sigma, 1) << " mm per pixel, a per-frame offset of "
         << fmt(1e3 * o.depth_noise.bias_sigma, 1) << " mm (standard deviations), "
         << fmt(100 * o.depth_noise.flying, 0) << " % of the pixels at depth edges mixed, "
         << fmt(100 * o.depth_noise.dropout, 0) << " % dropped. ";
    md << "Outcomes of all generated grasps: success / "
          "collision / missed / slipped / ejected / unstable (MuJoCo reset a state that blew "
          "up: counted as not held).\n\n";
    const std::string dash_depth = any_depth ? "– | – | " : "";
    if (any_depth)
      md << "| model | success@1 ↑ | success@10 ↑ | RGB-D success@1 ↑ | RGB-D success@10 ↑ | "
            "all ↑ | intent (all) ↑ | outcomes (all) |\n"
         << "| --- | --- | --- | --- | --- | --- | --- | --- |\n";
    else
      md << "| model | success@1 ↑ | success@10 ↑ | all ↑ | intent (all) ↑ | outcomes (all) |\n"
         << "| --- | --- | --- | --- | --- | --- |\n";
    for (size_t k = 0; k < results.size(); ++k) {
      const auto& s = sums[k]["sim"];
      const auto& oc = s["outcomes"];
      md << "| " << results[k].name << " | " << pct(s["success_at_1"]) << " | "
         << pct(s["success_at_10"]) << " | ";
      if (any_depth)
        md << pct(s.value("success_at_1_depth", nlohmann::json())) << " | "
           << pct(s.value("success_at_10_depth", nlohmann::json())) << " | ";
      md << pct(s["success_all"]) << " | " << pct(s["intent_generated"]) << " | "
         << oc["success"].get<int64_t>() << " / " << oc["collision"].get<int64_t>() << " / "
         << oc["missed"].get<int64_t>() << " / " << oc["slipped"].get<int64_t>() << " / "
         << oc["ejected"].get<int64_t>() << " / " << oc["unstable"].get<int64_t>() << " |\n";
    }
    md << "| ground-truth labels (validates the simulator and the labels together) | – | – | "
       << dash_depth << pct(s0["labels"]) << " | | |\n";
    if (o.baselines) {
      md << "| untrained prior | – | – | " << dash_depth << pct(s0["prior"]) << " | | |\n";
      md << "| thumb–index template (its one grasp) | " << pct(s0["thumb_index"]) << " | – | "
         << dash_depth << "– | | |\n";
      // The peer plans on the depth points: its best grasp is an RGB-D success@1.
      md << "| geometry-only peer (GPD-style on the observed object points, no human) | "
         << (any_depth ? "– | – | " + pct(s0["peer_at_1"]) + " | – | "
                       : pct(s0["peer_at_1"]) + " | – | ")
         << pct(s0["peer_all"]) << " | " << pct(s0["intent_peer"]) << " | |\n";
    }
    // Wrist::Estimated: success against the estimate's wrist rotation error, in quarters.
    if (sums[0].contains("sim_by_wrist_rotation")) {
      md << "\nBy the estimate's wrist rotation error (" << results[0].name
         << "; quarters of the simulated samples; the RGB-D columns after the ICP"
         << (o.icp_rigid ? " and the rigid refinement" : ", which corrects translation only")
         << "):\n\n"
         << "| rotation error (°) | samples | median after the ICP: rotation (°) | translation "
            "(mm) | success@1 | success@10 | RGB-D success@1 | RGB-D success@10 |\n"
         << "| --- | --- | --- | --- | --- | --- | --- | --- |\n";
      for (const auto& b : sums[0]["sim_by_wrist_rotation"]) {
        const auto& bs = b["sim"];
        md << "| " << fmt(b["rotation_error_deg_min"].get<double>(), 1) << "–"
           << fmt(b["rotation_error_deg_max"].get<double>(), 1) << " | "
           << bs["samples"].get<int64_t>() << " | "
           << fmt(bs["wrist"]["rotation_error_icp_deg"].get<double>(), 1) << " | "
           << fmt(bs["wrist"]["translation_error_icp_mm"].get<double>(), 1) << " | "
           << pct(bs["success_at_1"]) << " | " << pct(bs["success_at_10"]) << " | "
           << pct(bs["success_at_1_depth"]) << " | " << pct(bs["success_at_10_depth"]) << " |\n";
      }
    }
    md << "\nIntent: grasps that closed on the object with their pads at two different regions "
          "of the human's contact (the labelling rule) — where the human grasped, which a "
          "geometry-only grasp planner cannot know.\n";
    per_type_table("\nPer grasp type, success@1 / all (%):", [&](const nlohmann::json& e) {
      return pct(e["sim"]["success_at_1"]) + " / " + pct(e["sim"]["success_all"]);
    });
  }
  md << "\n![EMD histograms](emd_hist.png)\n";
  if (!notes.empty()) md << "\n" << notes << "\n";
  md << "\nMachine-readable: `metrics.json` (aggregates), `per_sample.jsonl` (one line per sample "
        "and model).\n";
  fs::write_file_atomic((sfs::path(out_dir) / "report.md").string(), md.str());
}

void denoising_figure(model::GraspModel& m, const data::Dataset& ds, int64_t i,
                      const sampling::SamplerOptions& o, const std::string& path, int64_t grasps) {
  check(i >= 0 && i < ds.size(), ds.dir(),
        "sample index " + std::to_string(i) + " outside [0, " + std::to_string(ds.size()) + ")");
  auto so = o;
  so.grasps = grasps;
  so.keep_trajectory = true;
  const auto gs = sample_grasps(m, hand_inputs(m, ds, {i}), so);
  const auto s = ds.get(i);
  const int S = ds.crop_size(), scale = 2, P = S * scale;
  const auto probs = torch::sigmoid(gs.perception.contact_logits[0]).contiguous();
  const std::vector<float> contact(probs.data_ptr<float>(),
                                   probs.data_ptr<float>() + probs.numel());
  const auto& traj = gs.trajectory;
  const auto gripper = labels::default_gripper();
  double width = 0;
  for (double w : s.grasp_width) width += w / static_cast<double>(s.grasp_width.size());
  const std::vector<double> widths(static_cast<size_t>(std::max(grasps, s.num_grasps())), width);
  std::vector<render::Image> panels;
  const int K = static_cast<int>(traj.t.size()) - 1;
  for (int q = 0; q <= 4; ++q) {
    const auto k = static_cast<size_t>(q * K / 4);
    const auto T = se3::to_pose_set(se3::from_rt(traj.R[k], traj.p[k]));
    panels.push_back(data::grasp_panel(s, S, T, widths, gripper, scale,
                                       q == 4 ? contact : std::vector<float>{}));
  }
  std::vector<Eigen::Matrix4d> gt;
  for (int64_t g = 0; g < std::min<int64_t>(grasps, s.num_grasps()); ++g)
    gt.push_back(s.T_wrist_grasp[static_cast<size_t>(g * s.num_grasps() /
                                                     std::min<int64_t>(grasps, s.num_grasps()))]);
  panels.push_back(data::grasp_panel(s, S, gt, s.grasp_width, gripper, scale, s.contact));
  const int gap = 6, label_h = 22;
  render::Image img(static_cast<int>(panels.size()) * (P + gap), P + label_h);
  for (size_t k = 0; k < panels.size(); ++k)
    render::blit(img, panels[k], static_cast<int>(k) * (P + gap), label_h);
  // Time ticks: a bar above each panel whose filled length is the panel's t (GT: full, grey).
  for (size_t k = 0; k < panels.size(); ++k) {
    const double frac = k < 5 ? traj.t[static_cast<size_t>(static_cast<int>(k) * K / 4)] : 1.0;
    const double tt = m->config().method == model::Method::Flow ? frac : 1.0 - frac;
    const int x0 = static_cast<int>(k) * (P + gap);
    for (int y = 6; y < 16; ++y)
      for (int x = 0; x < P; ++x)
        img.set(x0 + x, y,
                x < tt * P ? (k < 5 ? std::array<uint8_t, 3>{40, 110, 200}
                                    : std::array<uint8_t, 3>{120, 120, 120})
                           : std::array<uint8_t, 3>{225, 225, 225});
  }
  render::write_png(path, img);
}

}  // namespace hgf::eval
