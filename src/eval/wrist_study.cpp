#include "eval/wrist_study.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <optional>
#include <sstream>

#include "core/error.hpp"
#include "core/fs.hpp"
#include "core/progress.hpp"
#include "core/rng.hpp"
#include "eval/evaluate.hpp"
#include "eval/placement.hpp"
#include "hand/hand_model.hpp"
#include "hand/mano.hpp"
#include "render/plot.hpp"

namespace hgf::eval {
namespace {

constexpr double kDeg = 180 / 3.14159265358979323846;
// The rotation errors (°) the summary counts samples beyond.
constexpr double kThresholds[] = {4, 6, 8, 10, 15};

double median_of(std::vector<double> v) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

std::string fixed(double x, int prec) {
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(prec);
  s << x;
  return s.str();
}

nlohmann::json record_json(const WristRecord& r) {
  return {{"index", r.index},
          {"object", r.object},
          {"rotation_error_deg", r.rotation_error * kDeg},
          {"translation_error_mm", r.translation_error * 1e3},
          {"rotation_error_icp_deg", r.rotation_error_icp * kDeg},
          {"translation_error_icp_mm", r.translation_error_icp * 1e3},
          {"icp_applied", r.icp_applied},
          {"rigid_applied", r.rigid_applied},
          {"palm_applied", r.palm_applied},
          {"start", r.start},
          {"votes_before", r.votes_before},
          {"votes", r.votes},
          {"ms", r.seconds * 1e3}};
}

}  // namespace

nlohmann::json WristStudyOptions::to_json() const {
  nlohmann::json widths = nlohmann::json::array();
  for (const double w : rigid.welsch_widths) widths.push_back(w);
  nlohmann::json palm_widths = nlohmann::json::array();
  for (const double w : rigid.palm_widths) palm_widths.push_back(w);
  const bool welsch = icp_rigid && rigid.solver == render::RigidSolver::Welsch;
  return {
      {"split", split},
      {"max_samples", max_samples},
      {"hand_model", hand_model},
      {"icp_rigid", icp_rigid},
      {"icp_rigid_solver",
       icp_rigid ? nlohmann::json(render::rigid_solver_name(rigid.solver)) : nlohmann::json()},
      {"icp_rigid_vertices",
       icp_rigid ? nlohmann::json(render::rigid_vertices_name(rigid_vertices)) : nlohmann::json()},
      {"icp_rigid_restart_angle",
       icp_rigid ? nlohmann::json(rigid.restart_angle) : nlohmann::json()},
      {"icp_rigid_restart_axes", icp_rigid ? nlohmann::json(rigid.restart_axes) : nlohmann::json()},
      {"welsch_widths", welsch ? widths : nlohmann::json()},
      {"palm_widths", welsch && rigid_vertices == render::RigidVertices::HandThenPalm
                          ? palm_widths
                          : nlohmann::json()},
      {"welsch_iterations", welsch ? nlohmann::json(rigid.welsch_iterations) : nlohmann::json()},
      {"icp_rigid_threads", icp_rigid ? nlohmann::json(rigid.threads) : nlohmann::json()},
      {"depth_noise", depth_noise.to_json()},
      {"seed", seed}};
}

nlohmann::json WristStudy::summary() const {
  std::vector<double> rot, tr, rot_icp, tr_icp, ms;
  int64_t icp = 0, rigid = 0, palm = 0;
  nlohmann::json starts = nlohmann::json::object();
  for (const auto& r : samples) {
    rot.push_back(r.rotation_error * kDeg);
    tr.push_back(r.translation_error * 1e3);
    rot_icp.push_back(r.rotation_error_icp * kDeg);
    tr_icp.push_back(r.translation_error_icp * 1e3);
    ms.push_back(r.seconds * 1e3);
    icp += r.icp_applied;
    rigid += r.rigid_applied;
    palm += r.palm_applied;
    if (r.rigid_applied) {
      const auto k = std::to_string(r.start);
      starts[k] = starts.value(k, 0) + 1;
    }
  }
  nlohmann::json beyond = nlohmann::json::object();
  for (const double t : kThresholds)
    beyond[fixed(t, 0)] =
        std::count_if(rot_icp.begin(), rot_icp.end(), [t](double x) { return x > t; });
  const double n = static_cast<double>(std::max<size_t>(1, samples.size()));
  return {{"samples", samples.size()},
          {"median_rotation_error_deg", median_of(rot)},
          {"median_translation_error_mm", median_of(tr)},
          {"median_rotation_error_icp_deg", median_of(rot_icp)},
          {"median_translation_error_icp_mm", median_of(tr_icp)},
          {"samples_beyond_deg", beyond},
          {"icp_applied", static_cast<double>(icp) / n},
          {"rigid_applied", static_cast<double>(rigid) / n},
          {"palm_applied", static_cast<double>(palm) / n},
          {"starts", starts},
          {"median_ms", median_of(ms)}};
}

WristStudy study_wrist(const data::Dataset& ds, const WristStudyOptions& o, bool quiet) {
  check(ds.size() > 0, ds.dir(), "the '" + o.split + "' split is empty");
  check(o.hand_model != "procedural" || ds.source() != "hograspnet", ds.dir(),
        "the samples' hands are MANO hands (source hograspnet): pass their MANO model "
        "(eval-wrist --hand MANO_RIGHT.npz --regions merged_vertex_assignment.txt)");
  const auto hand_ptr =
      hand::make_hand_model(o.hand_model, o.hand_regions, hand::FingertipConvention::HOGraspNet);
  const auto faces = hand::faces_matrix(*hand_ptr);
  const std::vector<bool> palm = o.icp_rigid && o.rigid_vertices != render::RigidVertices::Hand
                                     ? hand::palm_vertices(*hand_ptr)
                                     : std::vector<bool>();
  const auto idx = eval_indices(ds.size(), o.max_samples);
  WristStudy st;
  st.options = o.to_json();
  st.options["data"] = ds.dir();
  std::optional<Progress> bar;
  if (!quiet) bar.emplace("eval-wrist", static_cast<int64_t>(idx.size()), "samples");
  for (const int64_t i : idx) {
    auto s = ds.get(i);
    if (o.depth_noise.enabled()) {
      // The noise eval --depth-noise draws for this sample (EvalOptions::depth_noise).
      auto rng = Rng::of(o.seed, stream::kDepthNoise, static_cast<uint64_t>(i));
      render::add_depth_noise(s.depth, ds.crop_size(), ds.crop_size(), o.depth_noise, rng);
    }
    const auto hand = estimated_hand_vertices(*hand_ptr, s);
    const auto t0 = std::chrono::steady_clock::now();
    const auto p =
        estimated_wrist(s, ds.crop_size(), hand, faces, o.icp, o.icp_rigid ? &o.rigid : nullptr,
                        o.rigid_vertices, palm.empty() ? nullptr : &palm);
    WristRecord r;
    r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    r.index = i;
    r.object = s.object_instance;
    r.rotation_error = p.rotation_error;
    r.translation_error = p.translation_error;
    r.rotation_error_icp = p.rotation_error_icp;
    r.translation_error_icp = p.translation_error_icp;
    r.icp_applied = p.icp.applied;
    r.rigid_applied = p.rigid.applied;
    r.palm_applied = p.palm.applied;
    r.start = p.rigid.start;
    r.votes_before = p.rigid.votes_before;
    r.votes = p.rigid.votes;
    st.samples.push_back(r);
    if (bar) bar->advance();
  }
  if (bar) bar->finish();
  return st;
}

void write_wrist_study(const WristStudy& s, const std::string& out_dir) {
  std::filesystem::create_directories(out_dir);
  const auto sum = s.summary();
  std::ostringstream jsonl;
  for (const auto& r : s.samples) jsonl << record_json(r).dump() << "\n";
  // The fraction of samples within each rotation error (the empirical CDF).
  auto cdf = [&](bool after, const std::string& label) {
    std::vector<double> v;
    for (const auto& r : s.samples)
      v.push_back((after ? r.rotation_error_icp : r.rotation_error) * kDeg);
    std::sort(v.begin(), v.end());
    render::Series ser{label, {}, {}};
    for (size_t k = 0; k < v.size(); ++k) {
      ser.x.push_back(v[k]);
      ser.y.push_back(static_cast<double>(k + 1) / static_cast<double>(v.size()));
    }
    return ser;
  };
  const bool rigid = s.options.value("icp_rigid", false);
  const std::string after = rigid ? "after the Z-only ICP and the rigid refinement"
                                  : "after the Z-only ICP (rotation unchanged)";
  std::ostringstream md;
  md << "# The estimated wrist's registration (`eval-wrist`)\n\n"
     << "Every sample's reconstructed hand (its `estimate`) registered to its depth crop as "
        "`eval --wrist estimated` and `infer` register it (render::register_hand), without the "
        "networks or the simulator; the error of the wrist against the true one. Options: `"
     << s.options.dump() << "`.\n\n"
     << "| | samples | rotation error, median (°) | translation error, median (mm) |\n"
     << "| --- | --- | --- | --- |\n"
     << "| as reconstructed | " << sum["samples"].get<int64_t>() << " | "
     << fixed(sum["median_rotation_error_deg"].get<double>(), 2) << " | "
     << fixed(sum["median_translation_error_mm"].get<double>(), 2) << " |\n"
     << "| " << after << " | " << sum["samples"].get<int64_t>() << " | "
     << fixed(sum["median_rotation_error_icp_deg"].get<double>(), 2) << " | "
     << fixed(sum["median_translation_error_icp_mm"].get<double>(), 2) << " |\n\n"
     << "Samples whose rotation error " << after << " exceeds";
  for (const double t : kThresholds)
    md << " " << fixed(t, 0) << "°: " << sum["samples_beyond_deg"][fixed(t, 0)].get<int64_t>()
       << (t == kThresholds[4] ? "." : ";");
  md << " The Z-only ICP was applied on " << fixed(100 * sum["icp_applied"].get<double>(), 1)
     << " % of the samples";
  if (rigid) {
    const int axes = s.options.value("icp_rigid_restart_axes", 3);
    const bool restarts = s.options.value("icp_rigid_restart_angle", 0.0) > 0;
    md << ", the rigid refinement on " << fixed(100 * sum["rigid_applied"].get<double>(), 1)
       << " % (the run kept, by start: `" << sum["starts"].dump() << "`; 0 the estimate"
       << (restarts ? ", 1–" + std::to_string(2 * axes) + " the restarts about " +
                          std::to_string(axes) + " axes"
                    : "; no restarts")
       << ")";
  }
  md << ". Registration time per sample, median: " << fixed(sum["median_ms"].get<double>(), 1)
     << " ms (this machine; the registrations from the starts on "
     << (s.options.value("icp_rigid_threads", nlohmann::json()).is_number_integer() &&
                 s.options["icp_rigid_threads"].get<int>() > 0
             ? std::to_string(s.options["icp_rigid_threads"].get<int>()) + " threads"
             : std::string("the hardware's threads"))
     << "; `bench/bench_infer` times it inside infer).\n\n"
     << "![rotation error CDF](wrist_cdf.png)\n\n"
     << "Machine-readable: `summary.json`, `wrist.jsonl` (one line per sample: errors in degrees "
        "and millimetres).\n";
  nlohmann::json summary = {{"options", s.options}, {"summary", sum}};
  fs::write_files_together(
      out_dir,
      {{"wrist.jsonl", [&](const std::string& p) { fs::write_file_atomic(p, jsonl.str()); }},
       {"wrist_cdf.png",
        [&](const std::string& p) {
          render::PlotOptions po;
          po.title = "The wrist's rotation error";
          po.xlabel = "rotation error (deg)";
          po.ylabel = "fraction of samples within";
          render::line_plot(p, {cdf(false, "as reconstructed"), cdf(true, after)}, po);
        }},
       {"summary.json",
        [&](const std::string& p) { fs::write_file_atomic(p, summary.dump(2) + "\n"); }},
       {"report.md", [&](const std::string& p) { fs::write_file_atomic(p, md.str()); }}});
}

}  // namespace hgf::eval
