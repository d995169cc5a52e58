#include "eval/evaluate.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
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

nlohmann::json EvalOptions::to_json() const {
  return {{"split", split},
          {"max_samples", max_samples},
          {"hands_per_batch", hands_per_batch},
          {"sampler", sampler.to_json()},
          {"coverage_radius", coverage_radius},
          {"baselines", baselines},
          {"simulate", simulate},
          {"sim", simulate ? sim::to_json(sim) : nlohmann::json()},
          {"sim_max_labels", sim_max_labels}};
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
  for (int k = 0; k < sim::kNumOutcomes; ++k)
    c.outcomes[static_cast<size_t>(k)] =
        j.at("outcomes").at(sim::outcome_name(static_cast<sim::Outcome>(k)));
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

// Simulates one sample's generated grasps (ranked as `infer` ranks them), up to `max_labels` of
// its labels and the baselines' poses, all in one batch on every core.
// The sample's observed object points (depth crop pixels labelled object) in the wrist frame.
std::vector<Eigen::Vector3d> observed_object(const data::Sample& s, int S,
                                             Eigen::Vector3d& camera) {
  render::Intrinsics full;
  full.fx = s.K(0, 0), full.fy = s.K(1, 1), full.cx = s.K(0, 2), full.cy = s.K(1, 2);
  full.width = s.image_size[0], full.height = s.image_size[1];
  const auto cam = render::crop_intrinsics(full, {s.crop_box[0], s.crop_box[1], s.crop_box[2]}, S);
  const Eigen::Matrix4d T_wrist_cam = s.T_cam_wrist.inverse();
  camera = T_wrist_cam.block<3, 1>(0, 3);
  std::vector<Eigen::Vector3d> out;
  for (int v = 0; v < S; ++v)
    for (int u = 0; u < S; ++u) {
      const size_t i = static_cast<size_t>(v) * static_cast<size_t>(S) + static_cast<size_t>(u);
      if (s.mask[i] != 2 || !(s.depth[i] > 0)) continue;
      const Eigen::Vector3d x = s.depth[i] * cam.ray(u + 0.5, v + 0.5);
      out.push_back((T_wrist_cam * x.homogeneous()).head<3>());
    }
  return out;
}

// Pads of a grasp that closed on the object (stall width from the trial) at two different
// regions of the human's contact.
bool touches_intent(const Eigen::Matrix4d& T_wrist_grasp, const sim::TrialResult& r,
                    const Eigen::MatrixX3d& verts, const std::vector<bool>& in_contact,
                    const std::vector<int>& regions) {
  if (r.outcome == sim::Outcome::Collision || r.outcome == sim::Outcome::Missed) return false;
  const Eigen::Vector3d o = T_wrist_grasp.block<3, 1>(0, 3), x = T_wrist_grasp.block<3, 1>(0, 0);
  const std::array<Eigen::Vector3d, 2> jaws = {o - 0.5 * r.width * x, o + 0.5 * r.width * x};
  return labels::match_contacts(jaws, verts, in_contact, regions).accepted;
}

SampleSim simulate_sample(const sim::Simulator& simulator, const data::Sample& s, int crop_size,
                          const PoseSet& generated, const std::vector<float>& contact_prob,
                          const PoseSet& prior, const PoseSet& thumb_index, int64_t max_labels,
                          bool peer_baseline, const std::vector<int>& regions) {
  const Eigen::Matrix4d T_obj_wrist = s.T_wrist_obj.inverse();
  std::vector<Eigen::Isometry3d> poses;
  auto add = [&](const PoseSet& set) {
    for (const auto& T : set) poses.emplace_back(T_obj_wrist * T);
  };
  add(generated);
  const size_t n_gen = poses.size();
  PoseSet labels;
  const int64_t G = s.num_grasps(), L = std::min<int64_t>(G, max_labels);
  for (int64_t k = 0; k < L; ++k) labels.push_back(s.T_wrist_grasp[static_cast<size_t>(k * G / L)]);
  add(labels);
  const size_t n_lab = poses.size();
  add(prior);
  const size_t n_pri = poses.size();
  add(thumb_index);
  const size_t n_thu = poses.size();
  PoseSet peer;
  if (peer_baseline) {
    Eigen::Vector3d camera;
    for (const auto& g :
         geometric_grasps(observed_object(s, crop_size, camera), camera, labels::default_gripper()))
      peer.push_back(g.T_frame_grasp);
    add(peer);
  }
  const auto results = simulator.run_all(poses);

  std::vector<Eigen::Vector3d> contacts;
  for (size_t v = 0; v < contact_prob.size(); ++v)
    if (contact_prob[v] >= RankOptions{}.contact_threshold)
      contacts.emplace_back(s.hand_vertices[3 * v], s.hand_vertices[3 * v + 1],
                            s.hand_vertices[3 * v + 2]);
  const auto ranking = rank_grasps(generated, contacts, {}, false, labels::default_gripper());
  SampleSim out;
  out.simulated = true;
  for (size_t k = 0; k < std::min<size_t>(10, ranking.order.size()); ++k) {
    const auto o = results[static_cast<size_t>(ranking.order[k])].outcome;
    if (k == 0) out.top1 = o == sim::Outcome::Success;
    ++out.top10.trials;
    out.top10.success += o == sim::Outcome::Success;
    ++out.top10.outcomes[static_cast<size_t>(o)];
  }
  out.generated = count(results, 0, n_gen);
  out.labels = count(results, n_gen, n_lab);
  out.prior = count(results, n_lab, n_pri);
  out.thumb_index = count(results, n_pri, n_thu);
  out.peer = count(results, n_thu, results.size());
  out.peer_top1 = !peer.empty() && results[n_thu].outcome == sim::Outcome::Success;
  Eigen::MatrixX3d V(static_cast<Eigen::Index>(s.hand_vertices.size() / 3), 3);
  for (Eigen::Index v = 0; v < V.rows(); ++v)
    for (int a = 0; a < 3; ++a) V(v, a) = s.hand_vertices[static_cast<size_t>(v * 3 + a)];
  std::vector<bool> touched(s.contact.size());
  for (size_t v = 0; v < touched.size(); ++v) touched[v] = s.contact[v] >= 0.5f;
  for (size_t k = 0; k < n_gen; ++k)
    out.intent_generated += touches_intent(generated[k], results[k], V, touched, regions);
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
  return s;
}

nlohmann::json SampleMetrics::to_json() const {
  auto num = [](double x) { return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(); };
  return {
      {"index", index},
      {"class_id", class_id},
      {"emd", emd.emd},
      {"emd_rotation", emd.rotation},
      {"emd_translation", emd.translation},
      {"generated", emd.n},
      {"ground_truth", emd.m},
      {"coverage", cov.coverage},
      {"precision", cov.precision},
      {"class_rank", rank},
      {"contact", {{"tp", contact.tp}, {"fp", contact.fp}, {"fn", contact.fn}, {"tn", contact.tn}}},
      {"prior_emd", num(prior_emd)},
      {"template_emd", num(template_emd)},
      {"floor_emd", num(floor_emd)},
      {"sim", sim.simulated ? nlohmann::json({{"top1", sim.top1},
                                              {"peer_top1", sim.peer_top1},
                                              {"peer", sim_counts_json(sim.peer)},
                                              {"intent_generated", sim.intent_generated},
                                              {"intent_peer", sim.intent_peer},
                                              {"top10", sim_counts_json(sim.top10)},
                                              {"generated", sim_counts_json(sim.generated)},
                                              {"labels", sim_counts_json(sim.labels)},
                                              {"prior", sim_counts_json(sim.prior)},
                                              {"thumb_index", sim_counts_json(sim.thumb_index)}})
                            : nlohmann::json()}};
}

namespace {
nlohmann::json stats_json(const std::vector<double>& v) {
  const auto s = stats(v);
  return {{"mean", s.mean}, {"std", s.std}, {"median", s.median}, {"n", s.n}};
}
template <class F>
std::vector<double> collect(const std::vector<SampleMetrics>& s, F f) {
  std::vector<double> v;
  for (const auto& x : s) {
    const double y = f(x);
    if (std::isfinite(y)) v.push_back(y);
  }
  return v;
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
  j["emd"] = stats_json(collect(samples, [](const auto& s) { return s.emd.emd; }));
  j["emd_rotation"] = stats_json(collect(samples, [](const auto& s) { return s.emd.rotation; }));
  j["emd_translation"] =
      stats_json(collect(samples, [](const auto& s) { return s.emd.translation; }));
  j["coverage"] =
      100.0 * stats(collect(samples, [](const auto& s) { return s.cov.coverage; })).mean;
  j["precision"] =
      100.0 * stats(collect(samples, [](const auto& s) { return s.cov.precision; })).mean;
  j["baselines"] = {
      {"prior", stats_json(collect(samples, [](const auto& s) { return s.prior_emd; }))},
      {"thumb_index", stats_json(collect(samples, [](const auto& s) { return s.template_emd; }))},
      {"gt_split_half", stats_json(collect(samples, [](const auto& s) { return s.floor_emd; }))}};
  // Simulated execution: rates in % over the simulated samples (success@1: share of samples
  // whose top-ranked grasp held; the others pool the trials).
  auto sim_block = [](const std::vector<const SampleMetrics*>& v) {
    SimCounts top10, gen, lab, pri, thu, peer;
    int64_t ns = 0, held1 = 0, peer_top1 = 0, intent_gen = 0, intent_peer = 0;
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
    return nlohmann::json({{"samples", ns},
                           {"success_at_1", ns ? nlohmann::json(100.0 * static_cast<double>(held1) /
                                                                static_cast<double>(ns))
                                               : nlohmann::json()},
                           {"success_at_10", pct(top10)},
                           {"success_all", pct(gen)},
                           {"labels", pct(lab)},
                           {"prior", pct(pri)},
                           {"thumb_index", pct(thu)},
                           {"peer_at_1", peer.trials ? share(peer_top1, ns) : nlohmann::json()},
                           {"peer_all", pct(peer)},
                           {"intent_generated", share(intent_gen, gen.trials)},
                           {"intent_peer", share(intent_peer, peer.trials)},
                           {"outcomes", outcomes}});
  };
  std::vector<const SampleMetrics*> all;
  for (const auto& s : samples) all.push_back(&s);
  j["sim"] = sim_block(all);
  std::map<int, std::vector<const SampleMetrics*>> by_type;
  for (const auto& s : samples) by_type[s.class_id].push_back(&s);
  nlohmann::json pt = nlohmann::json::object();
  for (const auto& [id, v] : by_type) {
    ContactCounts cc;
    std::vector<double> e;
    int64_t hit = 0;
    for (const auto* s : v) {
      cc += s->contact;
      e.push_back(s->emd.emd);
      hit += s->rank < 1;
    }
    const auto es = stats(e);
    pt[std::to_string(id)] = {
        {"name", data::grasp_type_name(id)},
        {"samples", v.size()},
        {"ca", 100.0 * cc.accuracy()},
        {"ta_top1", 100.0 * static_cast<double>(hit) / static_cast<double>(v.size())},
        {"emd", es.mean},
        {"emd_std", es.std},
        {"sim", sim_block(v)}};
  }
  j["per_type"] = pt;
  return j;
}

sampling::HandInputs hand_inputs(const model::GraspModel& m, const data::Dataset& ds,
                                   const std::vector<int64_t>& idx) {
  const auto& pc = m->config().perception;
  const bool with_image = pc.variant != model::Variant::HandOnly;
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
  auto gen = at::detail::createCPUGenerator(Rng::mix(seed ^ 0x5eedULL));
  const auto& mc = m->config();
  const auto x = mc.method == model::Method::Flow
                     ? generative::sample_prior(M, mc.prior, torch::TensorOptions(), gen)
                     : generative::sde_prior(M, mc.score, torch::TensorOptions(), gen);
  return se3::to_pose_set(
      se3::from_rt(x.R.to(torch::kDouble), m->denormalize(x.p).to(torch::kDouble)));
}
}  // namespace

EvalResult evaluate(model::GraspModel& m, const data::Dataset& ds, const EvalOptions& o,
                    const std::string& name, bool quiet) {
  check(ds.size() > 0, ds.dir(), "the '" + o.split + "' split is empty");
  check(o.hands_per_batch >= 1, "eval", "hands_per_batch must be >= 1");
  check(o.coverage_radius > 0, "eval", "coverage_radius must be > 0");
  std::vector<int64_t> idx;
  const int64_t n = o.max_samples > 0 ? std::min(o.max_samples, ds.size()) : ds.size();
  for (int64_t k = 0; k < n; ++k) idx.push_back(k * ds.size() / n);
  EvalResult r;
  r.name = name;
  r.method = model::method_name(m->config().method);
  r.variant = model::variant_name(m->config().perception.variant);
  const hand::ProceduralHand hand_model;
  const auto& tips = hand_model.data().fingertips;
  const Eigen::Vector3d palm(o.sampler.guidance.palm_axis[0], o.sampler.guidance.palm_axis[1],
                             o.sampler.guidance.palm_axis[2]);
  std::map<int, std::unique_ptr<sim::Simulator>> simulators;  // per object instance
  std::vector<int> regions;  // the procedural hand's region per vertex (what synth labels use)
  {
    const auto rt = hand_model.data().regions.to(torch::kInt).contiguous();
    regions.assign(rt.data_ptr<int>(), rt.data_ptr<int>() + rt.numel());
  }
  std::optional<Progress> bar;
  if (!quiet) bar.emplace("eval " + name, n, "samples");
  const auto t0 = std::chrono::steady_clock::now();
  for (int64_t b0 = 0; b0 < n; b0 += o.hands_per_batch) {
    const int64_t b1 = std::min(n, b0 + o.hands_per_batch);
    const std::vector<int64_t> chunk(idx.begin() + b0, idx.begin() + b1);
    auto so = o.sampler;
    so.seed = o.sampler.seed * 1000003ULL + static_cast<uint64_t>(b0);
    const auto gs = sampling::sample_grasps(m, hand_inputs(m, ds, chunk), so);
    const auto probs = torch::sigmoid(gs.perception.contact_logits).contiguous();
    const auto logits = gs.perception.class_logits.contiguous();
    for (int64_t k = 0; k < b1 - b0; ++k) {
      const auto s = ds.get(chunk[static_cast<size_t>(k)]);
      SampleMetrics sm;
      sm.index = chunk[static_cast<size_t>(k)];
      sm.class_id = s.class_id;
      const auto gen = se3::to_pose_set(gs.T_wrist_grasp[k]);
      sm.emd = emd(gen, s.T_wrist_grasp);
      sm.cov = coverage(gen, s.T_wrist_grasp, o.coverage_radius);
      const float* lp = logits[k].data_ptr<float>();
      sm.rank = class_rank(std::vector<float>(lp, lp + logits.size(1)), s.class_id - 1);
      const float* pp = probs[k].data_ptr<float>();
      sm.contact = contact_counts(std::vector<float>(pp, pp + probs.size(1)), s.contact);
      PoseSet prior, thumb;
      if (o.baselines) {
        prior = prior_poses(m, o.sampler.grasps, static_cast<uint64_t>(sm.index));
        sm.prior_emd = emd(prior, s.T_wrist_grasp).emd;
        Eigen::MatrixX3d V(static_cast<Eigen::Index>(s.hand_vertices.size() / 3), 3);
        for (Eigen::Index v = 0; v < V.rows(); ++v)
          for (int a = 0; a < 3; ++a) V(v, a) = s.hand_vertices[static_cast<size_t>(v * 3 + a)];
        thumb = {thumb_index_grasp(V, tips, palm).T_wrist_grasp};
        sm.template_emd = emd(thumb, s.T_wrist_grasp).emd;
        sm.floor_emd = split_half_emd(s.T_wrist_grasp, static_cast<uint64_t>(sm.index));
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
        sm.sim = simulate_sample(*simulator, s, ds.crop_size(), gen,
                                 std::vector<float>(pp, pp + probs.size(1)), prior, thumb,
                                 o.sim_max_labels, o.baselines, regions);
      }
      r.samples.push_back(sm);
    }
    if (bar) bar->advance(b1 - b0);
  }
  r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (bar) bar->finish();
  return r;
}

void write_emd_histogram(const std::vector<EvalResult>& results, const std::string& path,
                         const std::string& title) {
  std::vector<std::pair<std::string, std::vector<double>>> sets;
  for (const auto& r : results)
    sets.emplace_back(r.name, collect(r.samples, [](const auto& s) { return s.emd.emd; }));
  if (!results.empty()) {
    auto pr = collect(results[0].samples, [](const auto& s) { return s.prior_emd; });
    auto tp = collect(results[0].samples, [](const auto& s) { return s.template_emd; });
    if (!pr.empty()) sets.emplace_back("untrained prior", pr);
    if (!tp.empty()) sets.emplace_back("thumb-index template", tp);
    auto fl = collect(results[0].samples, [](const auto& s) { return s.floor_emd; });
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
  md << "## Table 1 layout: TA, CA, EMD\n\n| Baseline | TA(%) ↑ | CA(%) ↑ | EMD ↓ |\n| --- | --- | "
        "--- | --- |\n";
  for (const std::string method : {"diffusion", "flow"}) {
    bool any = false;
    for (size_t k = 0; k < results.size(); ++k) {
      if (results[k].method != method) continue;
      if (!any) md << "| *" << method_label(method) << "* | | | |\n";
      any = true;
      const auto& s = sums[k];
      md << "| " << variant_label(results[k].variant) << " | " << fmt(s["ta_top1"].get<double>())
         << " | " << fmt(s["ca"].get<double>()) << " | " << fmt(s["emd"]["mean"].get<double>(), 3)
         << " ± " << fmt(s["emd"]["std"].get<double>(), 3) << " |\n";
    }
  }
  if (!results.empty() && o.baselines) {
    std::map<std::string, bool> seen;
    for (size_t k = 0; k < results.size(); ++k) {
      if (seen[results[k].method]) continue;
      seen[results[k].method] = true;
      const auto& b = sums[k]["baselines"]["prior"];
      md << "| untrained prior (" << method_label(results[k].method) << ") | – | – | "
         << fmt(b["mean"].get<double>(), 3) << " ± " << fmt(b["std"].get<double>(), 3) << " |\n";
    }
    const auto& t = sums[0]["baselines"]["thumb_index"];
    md << "| thumb–index template | – | – | " << fmt(t["mean"].get<double>(), 3) << " ± "
       << fmt(t["std"].get<double>(), 3) << " |\n";
    const auto& f = sums[0]["baselines"]["gt_split_half"];
    md << "| ground truth vs ground truth, split halves (scale reference) | – | – | "
       << fmt(f["mean"].get<double>(), 3) << " ± " << fmt(f["std"].get<double>(), 3) << " |\n";
  }
  md << "\n## All metrics\n\n| model | TA top-3 | contact P / R / F1 (%) | EMD median | EMD rot "
        "(rad) | EMD trans (m) | coverage / precision (%) @ "
     << fmt(o.coverage_radius)
     << " | s / sample |\n| --- | --- | --- | --- | --- | --- | --- | --- |\n";
  for (size_t k = 0; k < results.size(); ++k) {
    const auto& s = sums[k];
    md << "| " << results[k].name << " | " << fmt(s["ta_top3"].get<double>()) << " | "
       << fmt(s["contact_precision"].get<double>(), 1) << " / "
       << fmt(s["contact_recall"].get<double>(), 1) << " / "
       << fmt(s["contact_f1"].get<double>(), 1) << " | " << fmt(s["emd"]["median"].get<double>(), 3)
       << " | " << fmt(s["emd_rotation"]["mean"].get<double>(), 3) << " | "
       << fmt(s["emd_translation"]["mean"].get<double>(), 4) << " | "
       << fmt(s["coverage"].get<double>(), 1) << " / " << fmt(s["precision"].get<double>(), 1)
       << " | "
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
  per_type_table("\n## Per grasp type: CA(%) / EMD", [](const nlohmann::json& e) {
    return fmt(e["ca"].get<double>(), 1) + " / " + fmt(e["emd"].get<double>(), 3);
  });
  // Simulated execution (docs/simulation.md).
  const bool any_sim = std::any_of(sums.begin(), sums.end(), [](const auto& s) {
    return s["sim"]["samples"].template get<int64_t>() > 0;
  });
  auto pct = [](const nlohmann::json& v) {
    return v.is_number() ? fmt(v.get<double>(), 1) : std::string("–");
  };
  if (any_sim) {
    const auto& s0 = sums[0]["sim"];
    md << "\n## Simulated execution (MuJoCo): success (%)\n\nEach grasp executed on its object "
          "by a simulated parallel-jaw gripper (close under force control, gravity, lift, shake; "
          "docs/simulation.md), on "
       << s0["samples"].get<int64_t>()
       << " samples whose object is an analytic solid. success@1: the top-ranked generated grasp "
          "(ranked as `infer` ranks them: density × contact agreement) held; success@10: the "
          "top 10; all: every generated grasp. Outcomes of all generated grasps: success / "
          "collision / missed / slipped / ejected.\n\n"
       << "| model | success@1 ↑ | success@10 ↑ | all ↑ | intent (all) ↑ | outcomes (all) |\n"
       << "| --- | --- | --- | --- | --- | --- |\n";
    for (size_t k = 0; k < results.size(); ++k) {
      const auto& s = sums[k]["sim"];
      const auto& oc = s["outcomes"];
      md << "| " << results[k].name << " | " << pct(s["success_at_1"]) << " | "
         << pct(s["success_at_10"]) << " | " << pct(s["success_all"]) << " | "
         << pct(s["intent_generated"]) << " | " << oc["success"].get<int64_t>() << " / "
         << oc["collision"].get<int64_t>() << " / " << oc["missed"].get<int64_t>() << " / "
         << oc["slipped"].get<int64_t>() << " / " << oc["ejected"].get<int64_t>() << " |\n";
    }
    md << "| ground-truth labels (validates the simulator and the labels together) | – | – | "
       << pct(s0["labels"]) << " | | |\n";
    if (o.baselines) {
      md << "| untrained prior | – | – | " << pct(s0["prior"]) << " | | |\n";
      md << "| thumb–index template (its one grasp) | " << pct(s0["thumb_index"]) << " | – | – "
         << "| | |\n";
      md << "| geometry-only peer (GPD-style on the observed object points, no human) | "
         << pct(s0["peer_at_1"]) << " | – | " << pct(s0["peer_all"]) << " | "
         << pct(s0["intent_peer"]) << " | |\n";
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
                      const sampling::SamplerOptions& o, const std::string& path,
                      int64_t grasps) {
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
