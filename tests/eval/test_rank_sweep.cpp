// The ranking sweep (eval/rank_sweep.hpp): every grid point's rates equal a tally by hand over
// rank_grasps' own order with the point's options (the sweep combines the scores and the
// feasibility — the depth check's and the contact obstacles' — computed separately, which must
// change nothing), the oracle and held share by
// hand, and evaluate()'s ranking cases reproduce its own success rates.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>

#include "core/error.hpp"
#include "core/rng.hpp"
#include "data/hand_noise.hpp"
#include "data/synth.hpp"
#include "eval/evaluate.hpp"
#include "eval/rank_sweep.hpp"
#include "hand/procedural.hpp"
#include "labels/gripper.hpp"
#include "model/grasp_model.hpp"
#include "support/errors.hpp"
#include "support/scratch.hpp"

namespace hgf {
namespace {

Eigen::Matrix4d random_pose(Rng& rng, double spread) {
  const Eigen::Quaterniond q(rng.normal(), rng.normal(), rng.normal(), rng.normal());
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topLeftCorner<3, 3>() = q.normalized().toRotationMatrix();
  T.topRightCorner<3, 1>() = Eigen::Vector3d(rng.normal(), rng.normal(), rng.normal()) * spread;
  return T;
}

// A sample as the rankings see it: grasps around an object, a hand beside it whose contact
// probabilities vary, depth points on both (some inside the gripper boxes, some near the hand),
// and outcomes held with probability 0.75.
eval::RankingCase random_case(Rng& rng, int64_t index, int64_t object, size_t grasps) {
  eval::RankingCase c;
  c.index = index;
  c.object = object;
  for (size_t k = 0; k < grasps; ++k) c.generated.push_back(random_pose(rng, 0.03));
  for (int v = 0; v < 150; ++v) {
    c.hand_vertices.emplace_back(0.05 + 0.02 * rng.normal(), 0.02 * rng.normal(),
                                 0.02 * rng.normal());
    c.contact_prob.push_back(static_cast<float>(rng.uniform(0, 1)));
  }
  for (int p = 0; p < 600; ++p)
    c.scene.emplace_back(0.03 * rng.normal(), 0.03 * rng.normal(), 0.03 * rng.normal());
  for (int p = 0; p < 200; ++p) {
    const auto& h = c.hand_vertices[static_cast<size_t>(rng.integer(150))];
    c.scene.push_back(h + Eigen::Vector3d(rng.normal(), rng.normal(), rng.normal()) * 0.008);
  }
  for (size_t k = 0; k < grasps; ++k)
    c.outcomes.push_back(rng.uniform(0, 1) < 0.75 ? sim::Outcome::Success
                                                  : sim::Outcome::Collision);
  return c;
}

// success@1, success@10 (over the kept trials), filled@10 and mean kept, by hand.
eval::RankRates tally(const std::vector<std::vector<int>>& orders,
                      const std::vector<eval::RankingCase>& cases) {
  double top1 = 0, trials = 0, held = 0;
  for (size_t c = 0; c < cases.size(); ++c) {
    const auto& o = orders[c];
    for (size_t k = 0; k < o.size() && k < 10; ++k) {
      const bool ok = cases[c].outcomes[static_cast<size_t>(o[k])] == sim::Outcome::Success;
      if (k == 0) top1 += ok;
      trials += 1;
      held += ok;
    }
  }
  const double n = static_cast<double>(cases.size());
  return {100 * top1 / n, 100 * held / trials, 100 * held / (10 * n), trials / n};
}

// Both rankings of every case by rank_grasps with options r (the hand's points removed by brute
// force), tallied by hand.
std::pair<eval::RankRates, eval::RankRates> by_hand(const std::vector<eval::RankingCase>& cases,
                                                    const eval::RankOptions& r) {
  const auto& g = labels::default_gripper();
  std::vector<std::vector<int>> rgb, depth;
  for (const auto& c : cases) {
    std::vector<Eigen::Vector3d> contacts;
    for (size_t v = 0; v < c.hand_vertices.size(); ++v)
      if (c.contact_prob[v] >= r.contact_threshold) contacts.push_back(c.hand_vertices[v]);
    rgb.push_back(eval::rank_grasps(c.generated, contacts, {}, false, g, r).order);
    std::vector<Eigen::Vector3d> rest;
    for (const auto& p : c.scene) {
      bool near = false;
      for (const auto& v : c.hand_vertices) near = near || (p - v).norm() <= r.hand_clearance;
      if (!near) rest.push_back(p);
    }
    depth.push_back(eval::rank_grasps(c.generated, contacts, rest, true, g, r).order);
  }
  return {tally(rgb, cases), tally(depth, cases)};
}

void expect_rates(const eval::RankPoint& p, const eval::RankRates& a, const eval::RankRates& b) {
  EXPECT_NEAR(p.rgb.success_at_1, a.success_at_1, 1e-9);
  EXPECT_NEAR(p.rgb.success_at_10, a.success_at_10, 1e-9);
  EXPECT_NEAR(p.rgb.filled_at_10, a.filled_at_10, 1e-9);
  EXPECT_NEAR(p.rgb.mean_kept, a.mean_kept, 1e-9);
  EXPECT_NEAR(p.depth.success_at_1, b.success_at_1, 1e-9);
  EXPECT_NEAR(p.depth.success_at_10, b.success_at_10, 1e-9);
  EXPECT_NEAR(p.depth.filled_at_10, b.filled_at_10, 1e-9);
  EXPECT_NEAR(p.depth.mean_kept, b.mean_kept, 1e-9);
  EXPECT_NEAR(p.criterion(), 0.5 * (a.filled_at_10 + b.filled_at_10), 1e-9);
}

TEST(RankSweep, EveryPointsRatesAreATallyOfRankGraspsOrderWithItsOptions) {
  Rng rng(41, 0);
  std::vector<eval::RankingCase> cases;
  for (int64_t i = 0; i < 12; ++i) cases.push_back(random_case(rng, i, i / 3, 40));
  eval::RankSweepOptions o;
  o.contact_sigmas = {0.01, 0.03};
  o.contact_thresholds = {0.4, 0.8};
  o.density_powers = {0.5, 2.0};
  o.max_collision_points = {0, 4};
  o.box_inflations = {0.0, 0.004};
  o.hand_clearances = {0.005, 0.012};
  o.collision_at_max_opening = {false, true};
  o.contact_obstacles = {false, true};
  const auto s = eval::sweep_ranking_cases(cases, o, true);
  ASSERT_EQ(s.points.size(), 256u);
  size_t best = 0;
  std::map<double, int> kept_below_10;  // the filter must bite somewhere, or filled = @10
  // The contact obstacles must move the RGB ranking somewhere (it has no other check).
  std::map<bool, std::vector<double>> rgb_at_10;
  for (size_t k = 0; k < s.points.size(); ++k) {
    SCOPED_TRACE(k);
    const auto [a, b] = by_hand(cases, s.points[k].rank);
    expect_rates(s.points[k], a, b);
    kept_below_10[s.points[k].rank.box_inflation] += b.mean_kept < 10;
    rgb_at_10[s.points[k].rank.contact_obstacles].push_back(a.success_at_10);
    EXPECT_EQ(a.mean_kept, 10);  // demoted, never dropped
    if (s.points[k].criterion() > s.points[best].criterion()) best = k;
  }
  EXPECT_EQ(s.best, best);
  EXPECT_GT(kept_below_10[0.004], 0);
  EXPECT_NE(rgb_at_10[false], rgb_at_10[true]);
  // The points differ: the grid is not one ranking 256 times.
  double lo = 1e9, hi = -1e9;
  for (const auto& p : s.points) lo = std::min(lo, p.criterion()), hi = std::max(hi, p.criterion());
  EXPECT_GT(hi - lo, 1.0);
  // The current options are scored on the same cases; the gain is paired by case.
  const auto [ca, cb] = by_hand(cases, eval::RankOptions{});
  expect_rates(s.current, ca, cb);
  EXPECT_NEAR(s.gain.diff, s.points[s.best].criterion() - s.current.criterion(), 1e-9);
  EXPECT_EQ(s.gain.clusters, 4);
  // Held share and the oracle (min(10, held) of 10 slots) by hand.
  double held = 0, oracle = 0;
  for (const auto& c : cases) {
    const auto n = std::count(c.outcomes.begin(), c.outcomes.end(), sim::Outcome::Success);
    held += static_cast<double>(n);
    oracle += std::min<double>(static_cast<double>(n), 10) / 10;
  }
  EXPECT_NEAR(s.success_all, 100 * held / (12 * 40), 1e-9);
  EXPECT_NEAR(s.oracle_at_10, 100 * oracle / 12, 1e-9);
  // The report: one JSONL line per point (the best flagged once, its options and rates), the
  // table, and the two plots.
  const auto dir = test::scratch_dir("rank_sweep", "report");
  eval::write_rank_sweep(s, o, dir, "random cases");
  std::ifstream jl(dir + "/rank_sweep.jsonl");
  std::string line;
  int lines = 0, flagged = 0;
  while (std::getline(jl, line)) {
    const auto j = nlohmann::json::parse(line);
    const auto& p = s.points[static_cast<size_t>(lines)];
    EXPECT_EQ(j.at("ranking"), p.rank.to_json());
    EXPECT_NEAR(j.at("depth").at("filled_at_10").get<double>(), p.depth.filled_at_10, 1e-12);
    EXPECT_NEAR(j.at("rgb").at("success_at_10").get<double>(), p.rgb.success_at_10, 1e-12);
    flagged += j.at("best").get<bool>() ? 1 : 0;
    if (j.at("best").get<bool>()) {
      EXPECT_EQ(static_cast<size_t>(lines), s.best);
    }
    ++lines;
  }
  EXPECT_EQ(lines, 256);
  EXPECT_EQ(flagged, 1);
  std::ifstream md(dir + "/rank_sweep.md");
  const std::string text((std::istreambuf_iterator<char>(md)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("| **chosen** |"), std::string::npos);
  EXPECT_NE(text.find("| box inflation (m) | 0.004 |"), std::string::npos);
  EXPECT_NE(text.find("| contact obstacles (1 yes, 0 no) | 1 |"), std::string::npos);
  EXPECT_NE(text.find("12 simulated samples"), std::string::npos);
  for (const char* f : {"rank_sweep.png", "rank_sweep_contact.png"})
    EXPECT_GT(std::filesystem::file_size(dir + "/" + f), 1000u) << f;
}

// The grid's other fields are the current options': kept infeasible grasps (ranked last), a
// top k, no collision check — each combined path equals rank_grasps' order with them.
TEST(RankSweep, TheCurrentOptionsOtherFieldsHoldAtEveryPoint) {
  Rng rng(47, 0);
  std::vector<eval::RankingCase> cases;
  for (int64_t i = 0; i < 6; ++i) cases.push_back(random_case(rng, i, i, 30));
  for (int variant = 0; variant < 3; ++variant) {
    eval::RankSweepOptions o;
    o.contact_sigmas = {0.02};
    o.contact_thresholds = {0.5, 0.3, 0.5};  // a repeated value ranks as its first
    o.density_powers = {1.0, 3.0};
    o.max_collision_points = {0, 2};
    o.box_inflations = {0.0, 0.005};
    o.hand_clearances = {0.01};
    o.collision_at_max_opening = {false, true};
    o.contact_obstacles = {false, true};
    if (variant == 0) o.current.keep_infeasible = true;
    if (variant == 1) o.current.top_k = 5;
    if (variant == 2) o.current.collision_check = false;
    const auto s = eval::sweep_ranking_cases(cases, o, true);
    ASSERT_EQ(s.points.size(), 96u);
    for (size_t k = 0; k < s.points.size(); ++k) {
      SCOPED_TRACE(std::to_string(variant) + " " + std::to_string(k));
      EXPECT_EQ(s.points[k].rank.keep_infeasible, o.current.keep_infeasible);
      EXPECT_EQ(s.points[k].rank.top_k, o.current.top_k);
      const auto [a, b] = by_hand(cases, s.points[k].rank);
      expect_rates(s.points[k], a, b);
      if (variant == 0) {  // nothing dropped
        EXPECT_EQ(b.mean_kept, 10);
      }
      if (variant == 1) {
        EXPECT_LE(b.mean_kept, 5);
      }
    }
  }
}

TEST(RankSweep, RefusesEmptyGridsBadValuesAndMismatchedCases) {
  Rng rng(43, 0);
  std::vector<eval::RankingCase> cases = {random_case(rng, 0, 0, 12)};
  eval::RankSweepOptions o;
  o.density_powers.clear();
  EXPECT_NE(test::error_of([&] {
              eval::sweep_ranking_cases(cases, o, true);
            }).find("every option needs at least one value"),
            std::string::npos);
  o = {};
  o.contact_obstacles.clear();
  EXPECT_NE(
      test::error_of([&] { eval::sweep_ranking_cases(cases, o, true); }).find("contact_obstacles"),
      std::string::npos);
  o = {};
  o.hand_clearances = {-0.01};
  EXPECT_NE(
      test::error_of([&] { eval::sweep_ranking_cases(cases, o, true); }).find("hand_clearance"),
      std::string::npos);
  o = {};
  EXPECT_NE(
      test::error_of([&] { eval::sweep_ranking_cases({}, o, true); }).find("no simulated samples"),
      std::string::npos);
  cases[0].outcomes.pop_back();
  EXPECT_NE(test::error_of([&] {
              eval::sweep_ranking_cases(cases, o, true);
            }).find("11 outcomes for 12 grasps"),
            std::string::npos);
}

// evaluate()'s cases carry what its rankings read: ranked again with the evaluation's options
// they give its own success@1 / @10, with and without depth, at the defaults and at others (the
// evaluation ranks with EvalOptions::rank, not RankOptions' defaults).
TEST(RankSweep, EvaluationCasesReproduceTheEvaluationsSuccessRates) {
  const std::string dir = test::scratch_dir("rank_sweep", "cases");
  data::SynthRunOptions so;
  so.samples = 6;
  so.seed = 17;
  so.quiet = true;
  data::SynthOptions opts;
  opts.hand_noise = data::hand_noise("wilor");  // the estimate differs from the true hand
  data::run_synth(dir, opts, so);
  const data::Dataset ds(dir, "all");
  // The bundled model: its grasps hold often but not always, so the rates are not all 0 or 100.
  auto m = model::load_model(std::string(HGF_SOURCE_DIR) + "/models/hograspflow-small");
  std::vector<eval::RankPoint> rates;
  for (int variant = 0; variant < 2; ++variant) {
    eval::EvalOptions e;
    e.split = "all";
    e.simulate = true;
    e.baselines = false;
    e.sim_max_labels = 1;
    e.sampler.grasps = 24;
    e.sampler.ode.steps = 3;
    if (variant == 1) {
      e.rank.density_power = 0.5;
      e.rank.contact_sigma = 0.04;
      e.rank.collision_at_max_opening = true;
      e.rank.box_inflation = 0.004;
      e.rank.hand_clearance = 0.02;
      e.rank.max_collision_points = 0;
    }
    std::vector<eval::RankingCase> cases;
    e.on_ranking_case = [&](eval::RankingCase&& c) { cases.push_back(std::move(c)); };
    const auto sum = eval::evaluate(m, ds, e, "cases", true).summary();
    const auto& sim = sum.at("sim");
    ASSERT_EQ(static_cast<int64_t>(cases.size()), sim.at("samples").get<int64_t>());
    ASSERT_FALSE(cases.empty());
    for (const auto& c : cases) {
      EXPECT_EQ(c.generated.size(), 24u);
      EXPECT_EQ(c.outcomes.size(), 24u);
      EXPECT_EQ(c.contact_prob.size(), c.hand_vertices.size());
      EXPECT_FALSE(c.scene.empty());
      // The rankings read the *estimated* hand (what infer reconstructs), posed by the hand model
      // from the estimate's pose and shape in its wrist frame — not the true hand.
      const auto smp = ds.get(c.index);
      const auto f64 = torch::TensorOptions().dtype(torch::kDouble);
      auto pose = smp.estimate.hand_pose;
      auto shape = smp.estimate.hand_shape;
      const auto out =
          hand::ProceduralHand().forward({torch::from_blob(pose.data(), {1, 45}, f64).clone(),
                                          torch::from_blob(shape.data(), {1, 10}, f64).clone(),
                                          {},
                                          {}});
      const auto T = out.T_out_wrist[0];
      const auto X = ((out.vertices[0] - T.slice(0, 0, 3).select(1, 3))
                          .matmul(T.slice(0, 0, 3).slice(1, 0, 3)))
                         .contiguous();
      ASSERT_EQ(static_cast<size_t>(X.size(0)), c.hand_vertices.size());
      double to_estimate = 0, to_true = 0;
      for (size_t v = 0; v < c.hand_vertices.size(); ++v) {
        const auto* x = X[static_cast<int64_t>(v)].data_ptr<double>();
        const Eigen::Vector3d t(smp.hand_vertices[3 * v], smp.hand_vertices[3 * v + 1],
                                smp.hand_vertices[3 * v + 2]);
        to_estimate =
            std::max(to_estimate, (c.hand_vertices[v] - Eigen::Vector3d(x[0], x[1], x[2])).norm());
        to_true += (c.hand_vertices[v] - t).norm() / static_cast<double>(c.hand_vertices.size());
      }
      EXPECT_LT(to_estimate, 1e-6) << c.index;
      EXPECT_GT(to_true, 0.002) << c.index;  // the noise moves the fingers by millimetres
    }
    const auto p = eval::score_ranking(cases, e.rank);
    rates.push_back(p);
    SCOPED_TRACE(variant);
    EXPECT_NEAR(p.rgb.success_at_1, sim.at("success_at_1").get<double>(), 1e-9);
    EXPECT_NEAR(p.rgb.success_at_10, sim.at("success_at_10").get<double>(), 1e-9);
    EXPECT_NEAR(p.depth.success_at_1, sim.at("success_at_1_depth").get<double>(), 1e-9);
    EXPECT_NEAR(p.depth.success_at_10, sim.at("success_at_10_depth").get<double>(), 1e-9);
    // The outcomes are the evaluation's: their held share is its success_all.
    double held = 0, all = 0;
    for (const auto& c : cases)
      for (auto x : c.outcomes) held += x == sim::Outcome::Success, all += 1;
    EXPECT_NEAR(100 * held / all, sim.at("success_all").get<double>(), 1e-9);
    EXPECT_GT(held, 0);
    EXPECT_LT(held, all);
  }
  // The evaluation ranked with its options: the two option sets rank differently.
  EXPECT_NE(rates[0].criterion(), rates[1].criterion());
  // In ranked-only mode no case is reported (not every grasp was simulated).
  eval::EvalOptions e;
  e.split = "all";
  e.simulate = true;
  e.sim_ranked_only = true;
  e.baselines = false;
  e.sim_max_labels = 1;
  e.sampler.grasps = 12;
  e.sampler.ode.steps = 2;
  int calls = 0;
  e.on_ranking_case = [&](eval::RankingCase&&) { ++calls; };
  eval::evaluate(m, ds, e, "ranked only", true);
  EXPECT_EQ(calls, 0);
}

}  // namespace
}  // namespace hgf
