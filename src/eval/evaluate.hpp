// Evaluation of a trained model on a dataset split, the paper's protocol ("Metrics"): per sample,
// `grasps` generated poses (100) against all ground-truth poses by EMD (eval/emd.hpp), contact
// accuracy with P/R/F1 (eval/metrics.hpp), taxonomy top-1 / top-3, coverage and precision of the
// generated set; and the two baselines (untrained prior, thumb–index template) on the same
// samples. Reports: report.md (the paper's Table 1 and per-type table layouts), metrics.json,
// per_sample.jsonl, emd_hist.png (Fig. 3) and denoising.png (Fig. 5).
#pragma once

#include <torch/torch.h>
#include <nlohmann/json.hpp>

#include <array>
#include <cmath>
#include <functional>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "data/objects.hpp"
#include "data/shard.hpp"
#include "eval/emd.hpp"
#include "eval/metrics.hpp"
#include "eval/placement.hpp"
#include "eval/ranking.hpp"
#include "model/grasp_model.hpp"
#include "render/depth_noise.hpp"
#include "sampling/grasp_sampler.hpp"
#include "sim/options.hpp"
#include "sim/simulator.hpp"

namespace hgf::eval {

// One simulated sample as the rankings see it (EvalOptions::on_ranking_case): wrist frame.
struct RankingCase {
  int64_t index = 0, object = -1;              // split position, object instance
  std::vector<Eigen::Matrix4d> generated;      // T_wrist_grasp, the generated grasps
  std::vector<float> contact_prob;             // per vertex of the estimated hand
  std::vector<Eigen::Vector3d> hand_vertices;  // the estimated hand (what infer reconstructs)
  std::vector<Eigen::Vector3d> scene;          // the depth crop's points, hand's not removed
  std::vector<sim::Outcome> outcomes;          // per generated grasp
};

struct EvalOptions {
  std::string split = "test";
  int64_t max_samples = 0;      // 0: the whole split; else this many, evenly spaced
  int64_t hands_per_batch = 8;  // hands sampled together (rows = hands × grasps)
  sampling::SamplerOptions sampler;
  double coverage_radius = 0.1;  // geodesic cost (m + rad, 1:1) for coverage / precision
  // Robot-readable coverage / precision (finger-swap symmetric): a generated grasp is near a
  // label when within both thresholds, each on its own.
  double near_translation = 0.02;                                // m
  double near_rotation = 20.0 * 3.14159265358979323846 / 180.0;  // rad (20°)
  // The hand model of the dataset's hands (hand::make_hand_model: "procedural", or a MANO .npz
  // with `hand_regions`, the CPF region file): its fingertips place the thumb–index template,
  // its regions decide intent, and an estimated hand is posed with it. A HOGraspNet dataset
  // needs its MANO model; the procedural hand is refused for one.
  std::string hand_model = "procedural", hand_regions;
  bool baselines = true;  // also score the prior and the thumb–index template
  // Simulated execution (sim/, docs/simulation.md) of the generated grasps, ranked as `infer`
  // ranks them, twice: without depth (eval/ranking.hpp: density x contact agreement) and with
  // the sample's depth crop as infer's RGB-D frame (the same score; grasps whose open gripper
  // holds depth points, or whose object does not fit the opening, dropped), of up to
  // `sim_max_labels` ground-truth labels (evenly spaced) and, with baselines, of the prior and
  // the template, on samples whose object is an analytic solid (Sample::object_shape).
  // With simulation and baselines, the geometry-only peer (eval/geometric_peer.hpp) on the
  // sample's observed object points is simulated too, with its intent.
  bool simulate = false;
  sim::SimOptions sim;
  int64_t sim_max_labels = 32;
  // Simulate only the 10 best-ranked generated grasps (all success@1 and @10 need), not every
  // generated grasp: ~10x cheaper; "success_all" and the intent are then not reported (null).
  bool sim_ranked_only = false;
  // The rankings' options, for both (the eval CLI sets the model's ranking.json, as infer
  // ranks with it; RankOptions' defaults otherwise).
  RankOptions rank;
  // Where the simulated grasps sit on the object (eval/placement.hpp): True, the generated
  // grasps read in the true wrist frame (comparable with every earlier evaluation); Estimated,
  // where infer puts them: through the reconstructed wrist, Z-only ICP for the RGB-D ranking.
  Wrist wrist = Wrist::True;
  // With Wrist::Estimated: after the Z-only ICP, the rigid refinement of the hand to the depth
  // (render/icp.hpp, rigid_icp), for the RGB-D placement; infer's default
  // (deploy::InferOptions::icp_rigid), false for the paper's Z-only ICP alone.
  bool icp_rigid = true;
  // With icp_rigid: the vertices it registers (render::RigidVertices; infer's default,
  // deploy::InferOptions::icp_rigid_vertices).
  render::RigidVertices icp_rigid_vertices = render::RigidVertices::HandThenPalm;
  render::RigidIcpOptions icp_rigid_options;  // infer's (deploy::InferOptions::rigid_options)
  // A depth camera's errors (render/depth_noise.hpp), added to each sample's depth crop before
  // anything reads it: the ICP, the RGB-D ranking, the geometry-only peer. Level "none": the
  // renderer's exact depth. Drawn per sample from (sampler.seed, stream::kDepthNoise, index).
  render::DepthNoise depth_noise;
  // Called, in full mode (!sim_ranked_only), once per simulated sample with what both rankings
  // read and every generated grasp's outcome: the ranking sweep ranks them again under other
  // options without simulating again (eval/rank_sweep.hpp).
  std::function<void(RankingCase&&)> on_ranking_case;
  nlohmann::json to_json() const;
};

// Outcomes of simulated grasps of one sample (counts indexed by sim::Outcome).
struct SimCounts {
  int64_t trials = 0, success = 0;
  std::array<int64_t, sim::kNumOutcomes> outcomes{};  // indexed by sim::Outcome
  double rate() const {
    return trials ? static_cast<double>(success) / static_cast<double>(trials)
                  : std::numeric_limits<double>::quiet_NaN();
  }
};

struct SampleSim {
  bool simulated = false;  // false: the object is not an analytic solid, or simulation is off
  bool top1 = false;       // the top-ranked generated grasp held (ranked without depth)
  bool peer_top1 = false;  // the geometry-only peer's best grasp held (false if it had none)
  SimCounts top10, generated, labels, prior, thumb_index, peer;
  // The same two with the ranking that uses the depth crop (EvalOptions::simulate); false /
  // absent (has_depth_ranking) in evaluations stored before it was measured. No trials in
  // top10_depth: every generated grasp was ranked out.
  bool has_depth_ranking = false, top1_depth = false;
  SimCounts top10_depth;
  // With Wrist::Estimated (EvalOptions::wrist): the estimate's wrist error (eval/placement.hpp,
  // WristPlacement) and whether the ICP corrected it; has_placement false otherwise.
  bool has_placement = false, icp_applied = false;
  double wrist_rotation_error = 0;         // rad
  double wrist_translation_error = 0;      // m, as reconstructed
  double wrist_translation_error_icp = 0;  // m, after the Z-only ICP (and the rigid one)
  double wrist_rotation_error_icp = 0;     // rad, after them (= before without the rigid one)
  bool rigid_applied = false;              // the rigid refinement was kept
  bool palm_applied = false;               // and its palm stage (RigidVertices::HandThenPalm)
  // Intent: grasps that closed on the object with their two pads at two different regions of
  // the human's true contact (labels::match_contacts), of the generated / peer grasps.
  int64_t intent_generated = 0, intent_peer = 0;
};

// A sample's depth crop pixels (S x S, data::Sample::depth) back-projected into its (true) wrist
// frame: every pixel with depth when only_label < 0 (hand and object: synthetic frames have no
// background geometry), else those whose mask is only_label (1 hand, 2 object). `camera`: the
// camera centre in the wrist frame.
std::vector<Eigen::Vector3d> crop_points(const data::Sample& s, int S, int only_label,
                                         Eigen::Vector3d& camera);

// Which generated grasps one sample's simulation runs, and where in the batch (eval --simulate).
// The batch is: `before` (generated grasps), then `baselines` poses (labels, prior,
// thumb–index, peer), then `after` (generated grasps). Full mode simulates every generated
// grasp, in order, before the baselines; ranked-only mode only the RGB ranking's top
// `top_k` before them. The depth ranking's top `top_k` go after the baselines, so adding the
// depth ranking moved no other trial (a trial's shake seed is its batch position,
// sim/simulator.cpp). `shared`: both rankings place a grasp at the same pose (Wrist::True), so
// a depth-ranked grasp already in the batch is not run again; otherwise (Wrist::Estimated: the
// RGB-D placement is the ICP-corrected wrist) every one of the depth top `top_k` runs after
// the baselines.
struct TrialPlan {
  std::vector<size_t> before, after;  // generated grasp indices
  // Per generated grasp: the batch index of its trial for the RGB ranking (`trial_of`) and for
  // the depth ranking (`trial_of_depth`); n_generated where it has none.
  std::vector<size_t> trial_of, trial_of_depth;
};
TrialPlan plan_trials(size_t n_generated, const std::vector<int>& rgb_order,
                      const std::vector<int>& depth_order, size_t top_k, bool ranked_only,
                      size_t baselines, bool shared = true);

// The inverse of SampleMetrics::to_json's "sim" entry (null: not simulated).
SampleSim sample_sim_from_json(const nlohmann::json& j);

struct SampleMetrics {
  int64_t index = 0;  // dataset index within the split
  int class_id = 0;
  // The sample's object (Sample::object_instance): samples of one object are not independent,
  // so compare's object-clustered standard error groups by it. −1: not recorded (records
  // written before it; compare --data looks it up).
  int64_t object = -1;
  EmdResult emd;  // the paper's distance
  Coverage cov;   // at coverage_radius, the paper's distance
  // The same under the finger swap (eval/emd.hpp Symmetry::FingerSwap), and coverage / precision
  // within near_translation and near_rotation (symmetric).
  EmdResult emd_sym;
  Coverage cov_sym, cov_near;
  int64_t rank = 0;  // rank of the true grasp type (0 = top-1)
  // The top-1 grasp type (the dataset's 1-based ids), 0 when the top logit is shared: the
  // confusion matrix's column (its diagonal counts exactly the samples with rank 0).
  int predicted_class = 0;
  ContactCounts contact;
  double prior_emd = std::numeric_limits<double>::quiet_NaN();
  double template_emd = std::numeric_limits<double>::quiet_NaN();
  double floor_emd = std::numeric_limits<double>::quiet_NaN();  // eval/baselines.hpp split_half_emd
  double prior_emd_sym = std::numeric_limits<double>::quiet_NaN();  // the three, symmetric
  double template_emd_sym = std::numeric_limits<double>::quiet_NaN();
  double floor_emd_sym = std::numeric_limits<double>::quiet_NaN();
  SampleSim sim;
  nlohmann::json to_json() const;
  // The inverse of to_json; throws (naming the key) on a missing or mistyped entry.
  static SampleMetrics from_json(const nlohmann::json& j);
};

struct EvalResult {
  std::string name;             // row label in reports, e.g. "flow / image+codebook"
  std::string method, variant;  // model::method_name / variant_name
  std::vector<SampleMetrics> samples;
  double seconds = 0;  // wall time of the whole evaluation
  // How many of the evaluated samples' objects the model was trained on (training_overlap;
  // the caller sets it): reported beside the metrics, which measure unseen objects only at
  // none. Unset: unknown (a model folder without training_objects.json).
  std::optional<data::ObjectOverlap> seen_in_training;
  // Aggregates: ta_top1, ta_top3, ca, contact_precision/recall/f1 (all in %), emd / emd_rotation /
  // emd_translation / emd_symmetric / emd_symmetric_rotation {mean, std, median}, coverage,
  // precision, coverage_symmetric, precision_symmetric, coverage_near, precision_near (%),
  // per_type, confusion (the taxonomy confusion matrix: [{true, predicted, count}] for every
  // pair that occurs, ordered by true then predicted type; predicted 0 = a shared top logit),
  // baselines (each with a *_symmetric twin), and with
  // simulation `sim` {samples, success_at_1, success_at_10, success_at_1_depth,
  // success_at_10_depth (null when not measured), success_all, labels, prior,
  // thumb_index (all %), outcomes of the generated grasps} with success per type.
  nlohmann::json summary() const;
};

// f over the per-sample metrics, keeping the finite values (NaN marks "not measured").
template <class F>
std::vector<double> finite_values(const std::vector<SampleMetrics>& samples, F f) {
  std::vector<double> v;
  for (const auto& x : samples) {
    const double y = f(x);
    if (std::isfinite(y)) v.push_back(y);
  }
  return v;
}

EvalResult evaluate(model::GraspModel& m, const data::Dataset& ds, const EvalOptions& o,
                    const std::string& name, bool quiet = false);

// The split positions evaluate() measures: all `split_size`, or `max_samples` evenly spaced.
std::vector<int64_t> eval_indices(int64_t split_size, int64_t max_samples);

// Those samples of `ds` against the model folder's training_objects.json (written by train's
// export; `hograspflow objects` writes one for an older model); nullopt when it has none.
std::optional<data::ObjectOverlap> training_overlap(const std::string& model_dir,
                                                    const data::Dataset& ds, int64_t max_samples);

// The network inputs of dataset samples (image / cached tokens as the model's variant needs).
sampling::HandInputs hand_inputs(const model::GraspModel& m, const data::Dataset& ds,
                                 const std::vector<int64_t>& indices);

}  // namespace hgf::eval
