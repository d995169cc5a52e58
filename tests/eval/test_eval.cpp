// Metrics against brute force and hand-computed cases: EMD = the best permutation for equal sizes
// (and for unequal sizes after replicating each pose to the LCM), transport marginals, contact
// P/R/F1, class ranks, coverage, the thumb–index template, grasp-file parsing, and the smoke
// ablation end to end.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <filesystem>
#include <fstream>
#include <limits>
#include <numeric>
#include <random>

#include "core/error.hpp"
#include "core/json_io.hpp"
#include "core/limits.hpp"
#include "data/shard.hpp"
#include "data/synth.hpp"
#include "eval/ablate.hpp"
#include "eval/baselines.hpp"
#include "eval/emd.hpp"
#include "eval/evaluate.hpp"
#include "eval/grasp_io.hpp"
#include "eval/metrics.hpp"
#include "eval/sweep.hpp"
#include "hand/procedural.hpp"
#include "labels/primitive.hpp"
#include "support/errors.hpp"
#include "support/scratch.hpp"
#include "support/tiny_model.hpp"

namespace hgf {
namespace {

PoseSet random_set(int n, unsigned seed, double spread = 0.1) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> N(0, 1);
  PoseSet s;
  for (int k = 0; k < n; ++k) {
    Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
    const Eigen::Quaterniond q(N(rng), N(rng), N(rng), N(rng));
    T.topLeftCorner<3, 3>() = q.normalized().toRotationMatrix();
    T.topRightCorner<3, 1>() = spread * Eigen::Vector3d(N(rng), N(rng), N(rng));
    s.push_back(T);
  }
  return s;
}

// Independent cost: angle from the quaternion of R_aᵀ R_b.
double cost(const Eigen::Matrix4d& a, const Eigen::Matrix4d& b) {
  const Eigen::Matrix3d R = a.topLeftCorner<3, 3>().transpose() * b.topLeftCorner<3, 3>();
  const double ang = Eigen::AngleAxisd(R).angle();
  const double t = (a.topRightCorner<3, 1>() - b.topRightCorner<3, 1>()).norm();
  return std::sqrt(ang * ang + t * t);
}

using PairCost = double (*)(const Eigen::Matrix4d&, const Eigen::Matrix4d&);
double brute_force_assignment(const PoseSet& a, const PoseSet& b, PairCost pair_cost = cost) {
  std::vector<size_t> perm(a.size());
  std::iota(perm.begin(), perm.end(), 0);
  double best = 1e300;
  do {
    double c = 0;
    for (size_t i = 0; i < a.size(); ++i) c += pair_cost(a[i], b[perm[i]]);
    best = std::min(best, c / static_cast<double>(a.size()));
  } while (std::next_permutation(perm.begin(), perm.end()));
  return best;
}

PoseSet replicate(const PoseSet& s, size_t times) {
  PoseSet out;
  for (const auto& T : s)
    for (size_t k = 0; k < times; ++k) out.push_back(T);
  return out;
}

// A random ranking of a random subset of n grasps (a ranking drops grasps).
std::vector<int> random_ranking(size_t n, std::mt19937& rng) {
  std::vector<int> o(n);
  std::iota(o.begin(), o.end(), 0);
  std::shuffle(o.begin(), o.end(), rng);
  o.resize(rng() % (n + 1));
  return o;
}

// eval --simulate's batch layout, against the rules stated for it: full mode runs every
// generated grasp at its own index; ranked-only mode runs the RGB top k first, in rank order;
// the depth top k not yet in the batch follow the baselines, in rank order; every ranked grasp
// maps to a trial that runs it; and the depth ranking moves no other trial.
TEST(TrialPlan, MatchesTheStatedBatchLayout) {
  std::mt19937 rng(11);
  for (int rep = 0; rep < 200; ++rep) {
    const size_t n = 1 + rng() % 40, base = rng() % 7, k = 1 + rng() % 12;
    const auto rgb = random_ranking(n, rng), depth = random_ranking(n, rng);
    for (const bool ranked_only : {false, true}) {
      const auto p = eval::plan_trials(n, rgb, depth, k, ranked_only, base);
      ASSERT_EQ(p.trial_of.size(), n);
      std::vector<size_t> before;
      if (ranked_only) {
        for (size_t j = 0; j < std::min(k, rgb.size()); ++j) before.push_back(rgb[j]);
      } else {
        for (size_t g = 0; g < n; ++g) before.push_back(g);
      }
      EXPECT_EQ(p.before, before);
      std::vector<size_t> after;
      for (size_t j = 0; j < std::min(k, depth.size()); ++j)
        if (std::find(before.begin(), before.end(), size_t(depth[j])) == before.end())
          after.push_back(depth[j]);
      EXPECT_EQ(p.after, after);
      // The batch as the simulator sees it: generated grasp g, or -1 for a baseline.
      std::vector<long> batch(before.begin(), before.end());
      batch.insert(batch.end(), base, -1);
      batch.insert(batch.end(), after.begin(), after.end());
      for (size_t g = 0; g < n; ++g) {
        const bool run = std::find(batch.begin(), batch.end(), long(g)) != batch.end();
        if (!run) {
          EXPECT_EQ(p.trial_of[g], n);
          continue;
        }
        ASSERT_LT(p.trial_of[g], batch.size());
        EXPECT_EQ(batch[p.trial_of[g]], long(g));
      }
      for (const auto* order : {&rgb, &depth})
        for (size_t j = 0; j < std::min(k, order->size()); ++j)
          EXPECT_LT(p.trial_of[static_cast<size_t>((*order)[j])], batch.size());
      // Shared: one trial per grasp, whichever ranking reads it.
      for (size_t j = 0; j < std::min(k, depth.size()); ++j)
        EXPECT_EQ(p.trial_of_depth[static_cast<size_t>(depth[j])],
                  p.trial_of[static_cast<size_t>(depth[j])]);
      const auto no_depth = eval::plan_trials(n, rgb, {}, k, ranked_only, base);
      EXPECT_EQ(no_depth.before, p.before);
      EXPECT_TRUE(no_depth.after.empty());
      // Adding the depth ranking moved no trial of the batch without it.
      for (size_t g = 0; g < n; ++g) {
        if (no_depth.trial_of[g] != n) {
          EXPECT_EQ(p.trial_of[g], no_depth.trial_of[g]);
        }
      }
    }
  }
  EXPECT_THROW(eval::plan_trials(3, {0, 3}, {}, 10, true, 0), Error);
}

// Not shared (the estimated wrist: the RGB-D ranking's grasps sit at the ICP-corrected wrist):
// `before` as when shared, every one of the depth top k after the baselines in rank order (a
// grasp in both runs twice), each ranking's grasps mapped to trials of its own part.
TEST(TrialPlan, UnsharedPlacementsRunTheDepthTopKSeparately) {
  std::mt19937 rng(12);
  for (int rep = 0; rep < 200; ++rep) {
    const size_t n = 1 + rng() % 40, base = rng() % 7, k = 1 + rng() % 12;
    const auto rgb = random_ranking(n, rng), depth = random_ranking(n, rng);
    for (const bool ranked_only : {false, true}) {
      const auto shared = eval::plan_trials(n, rgb, depth, k, ranked_only, base);
      const auto p = eval::plan_trials(n, rgb, depth, k, ranked_only, base, false);
      EXPECT_EQ(p.before, shared.before);
      const std::vector<size_t> after(depth.begin(),
                                      depth.begin() + static_cast<long>(std::min(k, depth.size())));
      EXPECT_EQ(p.after, after);
      for (size_t g = 0; g < n; ++g) {
        const auto b = std::find(p.before.begin(), p.before.end(), g);
        EXPECT_EQ(p.trial_of[g],
                  b == p.before.end() ? n : static_cast<size_t>(b - p.before.begin()));
        const auto d = std::find(after.begin(), after.end(), g);
        EXPECT_EQ(
            p.trial_of_depth[g],
            d == after.end() ? n : p.before.size() + base + static_cast<size_t>(d - after.begin()));
      }
    }
  }
}

TEST(Emd, EqualSizesMatchBruteForce) {
  for (unsigned seed = 0; seed < 5; ++seed) {
    const auto a = random_set(6, seed), b = random_set(6, 100 + seed);
    EXPECT_NEAR(eval::emd(a, b).emd, brute_force_assignment(a, b), 1e-7) << seed;
  }
}

TEST(Emd, UnequalSizesMatchReplicatedAssignment) {
  // Uniform weights 1/n, 1/m equal an assignment between the sets replicated to lcm(n, m).
  for (auto [n, m] : std::vector<std::pair<int, int>>{{2, 3}, {3, 2}, {1, 4}, {2, 4}}) {
    const auto a = random_set(n, 7u + static_cast<unsigned>(n)),
               b = random_set(m, 50u + static_cast<unsigned>(m));
    const size_t L = static_cast<size_t>(std::lcm(n, m));
    const double bf = brute_force_assignment(replicate(a, L / static_cast<size_t>(n)),
                                             replicate(b, L / static_cast<size_t>(m)));
    const auto r = eval::emd(a, b);
    EXPECT_NEAR(r.emd, bf, 1e-7) << n << "x" << m;
    EXPECT_EQ(r.n, n);
    EXPECT_EQ(r.m, m);
  }
}

TEST(Emd, IdentitySymmetryAndParts) {
  const auto a = random_set(20, 1), b = random_set(13, 2);
  EXPECT_NEAR(eval::emd(a, a).emd, 0.0, 1e-12);
  EXPECT_NEAR(eval::emd(a, b).emd, eval::emd(b, a).emd, 1e-9);
  // Same rotations, shifted translations: the rotation part vanishes, the translation part is the
  // shift (the identity matching is optimal when the shift is small against the spread).
  auto c = a;
  for (auto& T : c) T(0, 3) += 0.001;
  const auto r = eval::emd(a, c);
  EXPECT_NEAR(r.rotation, 0.0, 1e-9);
  EXPECT_NEAR(r.translation, 0.001, 1e-9);
  EXPECT_NEAR(r.emd, 0.001, 1e-9);
  // The parts are those of the optimal plan: each ≤ the total cost (sqrt of sum of squares).
  const auto q = eval::emd(a, b);
  EXPECT_LE(q.rotation, q.emd + 1e-12);
  EXPECT_LE(q.translation, q.emd + 1e-12);
  EXPECT_GE(q.rotation + q.translation, q.emd - 1e-12);
}

TEST(Emd, TransportPlanHasUniformMarginals) {
  const int n = 7, m = 4;
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> U(0, 2);
  std::vector<double> C(n * m);
  for (auto& c : C) c = U(rng);
  const auto t = eval::optimal_transport(C, n, m);
  std::vector<double> rows(n, 0), cols(m, 0);
  double c = 0;
  for (const auto& e : t.plan) {
    rows[static_cast<size_t>(e.i)] += e.mass;
    cols[static_cast<size_t>(e.j)] += e.mass;
    c += e.mass * C[static_cast<size_t>(e.i * m + e.j)];
  }
  for (double r : rows) EXPECT_NEAR(r, 1.0 / n, 1e-12);
  for (double x : cols) EXPECT_NEAR(x, 1.0 / m, 1e-12);
  EXPECT_NEAR(c, t.cost, 1e-12);
}

TEST(Emd, RejectsEmptyAndNonFinite) {
  const auto a = random_set(3, 1);
  EXPECT_THROW(eval::emd({}, a), Error);
  auto b = a;
  b[1](0, 3) = std::nan("");
  try {
    eval::emd(a, b);
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("grasp set B pose 1 is not finite"), std::string::npos);
  }
}

TEST(Emd, CoverageAndPrecision) {
  Eigen::Matrix4d I = Eigen::Matrix4d::Identity();
  auto at = [&](double x) {
    Eigen::Matrix4d T = I;
    T(0, 3) = x;
    return T;
  };
  // Reference at x = 0, 1, 2; generated at 0.01, 0.02 (both near 0) and 5 (far from all).
  const auto c = eval::coverage({at(0.01), at(0.02), at(5)}, {at(0), at(1), at(2)}, 0.05);
  EXPECT_NEAR(c.coverage, 1.0 / 3, 1e-12);  // only x = 0 is covered: mode collapse shows
  EXPECT_NEAR(c.precision, 2.0 / 3, 1e-12);
}

// The finger swap written out: G·Rz(π) from Eigen's angle-axis, not the code's column flip.
Eigen::Matrix4d swapped(const Eigen::Matrix4d& T) {
  Eigen::Matrix4d S = Eigen::Matrix4d::Identity();
  S.topLeftCorner<3, 3>() = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  return T * S;
}
double symmetric_cost(const Eigen::Matrix4d& a, const Eigen::Matrix4d& b) {
  return std::min(cost(a, b), cost(a, swapped(b)));
}

TEST(Emd, FingerSwapSymmetricMatchesBruteForce) {
  for (unsigned seed = 0; seed < 5; ++seed) {
    const auto a = random_set(6, 10 + seed), b = random_set(6, 200 + seed);
    const double best = brute_force_assignment(a, b, symmetric_cost);
    const auto r = eval::emd(a, b, 1.0, eval::Symmetry::FingerSwap);
    EXPECT_NEAR(r.emd, best, 1e-7) << seed;
    EXPECT_LE(r.emd, eval::emd(a, b).emd + 1e-12);  // never above the paper's distance
  }
}

TEST(Emd, FingerSwappedSetIsTheSameGraspSet) {
  // Every label swapped: physically the same grasps. The paper's EMD charges ~π, ours 0.
  const auto a = random_set(12, 3, 0.001);  // tight translations, so the plan is the identity
  PoseSet b;
  for (const auto& T : a) b.push_back(swapped(T));
  EXPECT_NEAR(eval::emd(a, b, 1.0, eval::Symmetry::FingerSwap).emd, 0.0, 1e-9);
  EXPECT_GT(eval::emd(a, b).emd, 1.0);
  // The half turn about any other axis is a different grasp for both distances.
  Eigen::Matrix4d Rx = Eigen::Matrix4d::Identity();
  Rx.topLeftCorner<3, 3>() = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()).toRotationMatrix();
  EXPECT_NEAR(eval::rotation_distance(Eigen::Matrix3d::Identity(), Rx.topLeftCorner<3, 3>(),
                                      eval::Symmetry::FingerSwap),
              M_PI, 1e-9);
}

TEST(Emd, CoverageWithinSeparateThresholdsMatchesBruteForce) {
  const auto g = random_set(40, 5, 0.02), r = random_set(30, 6, 0.02);
  for (auto sym : {eval::Symmetry::None, eval::Symmetry::FingerSwap})
    for (auto [dt, dr] :
         std::vector<std::pair<double, double>>{{0.02, 0.35}, {0.04, 1.0}, {0.01, 2.0}}) {
      auto near = [&](const Eigen::Matrix4d& a, const Eigen::Matrix4d& b) {
        const double t = (a.topRightCorner<3, 1>() - b.topRightCorner<3, 1>()).norm();
        auto ang = [&](const Eigen::Matrix4d& x) {
          return Eigen::AngleAxisd(
                     Eigen::Matrix3d(a.topLeftCorner<3, 3>().transpose() * x.topLeftCorner<3, 3>()))
              .angle();
        };
        const double rot = sym == eval::Symmetry::None ? ang(b) : std::min(ang(b), ang(swapped(b)));
        return t <= dt && rot <= dr;
      };
      int prec = 0, cov = 0;
      for (const auto& a : g)
        prec += std::any_of(r.begin(), r.end(), [&](auto& b) { return near(a, b); });
      for (const auto& b : r)
        cov += std::any_of(g.begin(), g.end(), [&](auto& a) { return near(a, b); });
      const auto c = eval::coverage_within(g, r, dt, dr, sym);
      EXPECT_NEAR(c.precision, prec / 40.0, 1e-12) << dt << " " << dr;
      EXPECT_NEAR(c.coverage, cov / 30.0, 1e-12) << dt << " " << dr;
    }
  EXPECT_THROW(eval::coverage_within(g, r, 0.0, 0.3), Error);
}

TEST(Metrics, ContactCountsAndRanks) {
  const std::vector<float> p = {0.9f, 0.6f, 0.2f, 0.1f, 0.7f, 0.0f};
  const std::vector<float> y = {1, 0, 1, 0, 1, 0};
  const auto c = eval::contact_counts(p, y);
  EXPECT_EQ(c.tp, 2);
  EXPECT_EQ(c.fp, 1);
  EXPECT_EQ(c.fn, 1);
  EXPECT_EQ(c.tn, 2);
  EXPECT_DOUBLE_EQ(c.accuracy(), 4.0 / 6);
  EXPECT_DOUBLE_EQ(c.precision(), 2.0 / 3);
  EXPECT_DOUBLE_EQ(c.recall(), 2.0 / 3);
  EXPECT_DOUBLE_EQ(c.f1(), 2.0 / 3);
  EXPECT_THROW(eval::contact_counts(p, {1, 0}), Error);
  EXPECT_EQ(eval::class_rank({0.1f, 3.0f, 2.0f}, 1), 0);
  EXPECT_EQ(eval::class_rank({0.1f, 3.0f, 2.0f}, 2), 1);
  EXPECT_EQ(eval::class_rank({1.0f, 1.0f, 0.0f}, 0), 1);  // a tie is not a hit
  EXPECT_THROW(eval::class_rank({1.0f}, 3), Error);
  const auto s = eval::stats({1, 2, 3, 10});
  EXPECT_DOUBLE_EQ(s.mean, 4.0);
  EXPECT_DOUBLE_EQ(s.median, 2.5);
  EXPECT_NEAR(s.std, std::sqrt(((9.0 + 4 + 1 + 36) / 3)), 1e-12);
}

TEST(Baselines, ThumbIndexTemplate) {
  Eigen::MatrixX3d V = Eigen::MatrixX3d::Zero(10, 3);
  V.row(2) << 0.00, 0.02, 0.08;  // thumb tip
  V.row(5) << 0.04, 0.02, 0.08;  // index tip
  const auto g = eval::thumb_index_grasp(V, {2, 5, 0, 0, 0}, Eigen::Vector3d(0, 1, 0));
  const Eigen::Matrix4d& T = g.T_wrist_grasp;
  EXPECT_NEAR(g.width, 0.04, 1e-12);
  const Eigen::Vector3d centre = T.col(3).head(3), x = T.col(0).head(3), z = T.col(2).head(3);
  const Eigen::Matrix3d R = T.topLeftCorner(3, 3);
  EXPECT_TRUE(centre.isApprox(Eigen::Vector3d(0.02, 0.02, 0.08)));
  EXPECT_TRUE(x.isApprox(Eigen::Vector3d(1, 0, 0)));  // closing: thumb -> index
  EXPECT_TRUE(z.isApprox(Eigen::Vector3d(0, 1, 0)));  // approach: palm axis
  EXPECT_NEAR(R.determinant(), 1.0, 1e-12);
  V.row(5) << 0.00, 0.06, 0.08;  // closing line parallel to the palm axis
  EXPECT_THROW(eval::thumb_index_grasp(V, {2, 5, 0, 0, 0}, Eigen::Vector3d(0, 1, 0)), Error);
}

TEST(GraspIo, BothLayoutsAndErrors) {
  const auto dir = test::scratch_dir("eval", "grasp_io");
  const auto set = random_set(3, 4);
  nlohmann::json bare = nlohmann::json::array(), obj = {{"grasps", nlohmann::json::array()}};
  for (const auto& T : set) {
    bare.push_back(pose_to_json(T));
    obj["grasps"].push_back({{"T_cam_grasp", pose_to_json(T)}});
  }
  auto write = [&](const std::string& name, const std::string& text) {
    std::ofstream(dir + "/" + name) << text;
    return dir + "/" + name;
  };
  const auto a = eval::read_pose_set(write("bare.json", bare.dump()));
  const auto b = eval::read_pose_set(write("obj.json", obj.dump()), "T_cam_grasp");
  ASSERT_EQ(a.size(), 3u);
  for (size_t k = 0; k < 3; ++k) {
    EXPECT_TRUE(a[k].isApprox(set[k], 1e-15));
    EXPECT_TRUE(b[k].isApprox(set[k], 1e-15));
  }
  auto expect_error = [&](const std::string& path, const std::string& key,
                          const std::string& what) {
    try {
      eval::read_pose_set(path, key);
      ADD_FAILURE() << path;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  expect_error(dir + "/obj.json", "T_wrist_grasp", "grasps[0]: has no 'T_wrist_grasp'");
  expect_error(dir + "/missing.json", "T_wrist_grasp", "the grasp file does not exist");
  expect_error(write("bad.json", "[[1, 2"), "T_wrist_grasp", "not valid JSON");
  expect_error(write("empty.json", "[]"), "T_wrist_grasp", "empty");
  auto scaled = bare;
  scaled[1][0][0] = 2.0;
  expect_error(write("scaled.json", scaled.dump()), "",
               "pose 1: the rotation block is not a rotation");
  auto nan = bare;
  nan[0][1][3] = "x";
  expect_error(write("nan.json", nan.dump()), "", "4x4 array of numbers");
  auto row = bare;
  row[2][3][3] = 2.0;
  expect_error(write("row.json", row.dump()), "", "last row");
  // infer's grasps.json: the grasps of one hand, chosen by --hand when there are several.
  nlohmann::json doc = {{"schema", "hograspflow.infer/1"}, {"hands", nlohmann::json::array()}};
  doc["hands"].push_back(obj);
  const auto one = write("infer1.json", doc.dump());
  const auto c = eval::read_pose_set(one, "T_cam_grasp");
  ASSERT_EQ(c.size(), 3u);
  EXPECT_TRUE(c[2].isApprox(set[2], 1e-15));
  nlohmann::json second = {{"grasps", nlohmann::json::array()}};
  second["grasps"].push_back({{"T_cam_grasp", pose_to_json(set[0])}});
  doc["hands"].push_back(second);
  const auto two = write("infer2.json", doc.dump());
  expect_error(two, "T_cam_grasp",
               "infer2.json: the infer document lists 2 hands: choose one with --hand");
  const auto d = eval::read_pose_set(two, "T_cam_grasp", 1);
  ASSERT_EQ(d.size(), 1u);
  EXPECT_TRUE(d[0].isApprox(set[0], 1e-15));
  EXPECT_NE(test::error_of([&] {
              eval::read_pose_set(two, "T_cam_grasp", 2);
            }).find("--hand 2 is out of range (2 hands)"),
            std::string::npos);
  // The plain layouts have no hands: --hand does not concern them.
  EXPECT_EQ(eval::read_pose_set(dir + "/obj.json", "T_cam_grasp", 1).size(), 3u);
  // More grasps than a hand may have: refused before any pose is read.
  nlohmann::json many = nlohmann::json::array();
  for (int64_t k = 0; k <= limits::kMaxGrasps; ++k) many.push_back(nullptr);
  expect_error(write("many.json", many.dump()), "",
               "many.json: lists 100001 grasps, above the limit of 100000");
}

// Evaluations cached before `unstable` was an outcome have no such key: then an unstable trial
// stopped the whole evaluation, so each stored count was 0. Written here as such a file has it.
TEST(SimCounts, CachedEvaluationsWithoutUnstableReadAsZero) {
  auto counts = [](bool with_unstable, int64_t unstable) {
    nlohmann::json o = {
        {"success", 3}, {"collision", 1}, {"missed", 0}, {"slipped", 2}, {"ejected", 0}};
    if (with_unstable) o["unstable"] = unstable;
    return nlohmann::json{{"trials", 6 + unstable}, {"success", 3}, {"outcomes", o}};
  };
  auto sim = [&](bool with_unstable, int64_t unstable) {
    const auto c = counts(with_unstable, unstable);
    return nlohmann::json{{"top1", true},       {"top10", c}, {"generated", c},
                          {"labels", c},        {"prior", c}, {"thumb_index", c},
                          {"peer_top1", false}, {"peer", c},  {"intent_generated", 4},
                          {"intent_peer", 0}};
  };
  const auto unstable = static_cast<size_t>(sim::Outcome::Unstable);
  const auto old = eval::sample_sim_from_json(sim(false, 0));
  EXPECT_EQ(old.generated.outcomes[unstable], 0);
  EXPECT_EQ(old.generated.outcomes[static_cast<size_t>(sim::Outcome::Slipped)], 2);
  EXPECT_DOUBLE_EQ(old.generated.rate(), 0.5);
  EXPECT_FALSE(old.has_depth_ranking);  // stored before the RGB-D ranking was measured
  const auto now = eval::sample_sim_from_json(sim(true, 2));
  EXPECT_EQ(now.generated.outcomes[unstable], 2);
  // Unstable trials count as trials that did not succeed: 3 of 8.
  EXPECT_DOUBLE_EQ(now.generated.rate(), 3.0 / 8.0);
  EXPECT_STREQ(sim::outcome_name(sim::Outcome::Unstable), "unstable");
  EXPECT_EQ(unstable + 1, static_cast<size_t>(sim::kNumOutcomes));
}

// A synthetic dataset with the default options, no progress bar.
void synth_quietly(const std::string& dir, int64_t samples, uint64_t seed) {
  data::SynthRunOptions so;
  so.samples = samples;
  so.seed = seed;
  so.quiet = true;
  data::run_synth(dir, data::SynthOptions{}, so);
}

// Distance from p to the triangle abc: to its plane when the projection falls inside, else to
// the nearest edge segment.
double triangle_distance(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                         const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  auto segment = [&](const Eigen::Vector3d& u, const Eigen::Vector3d& v) {
    const double t =
        std::clamp((p - u).dot(v - u) / std::max((v - u).squaredNorm(), 1e-30), 0.0, 1.0);
    return (p - (u + t * (v - u))).norm();
  };
  const Eigen::Vector3d n = (b - a).cross(c - a);
  if (n.squaredNorm() > 1e-30) {
    const Eigen::Vector3d q = p - (p - a).dot(n) / n.squaredNorm() * n;
    const bool inside = (b - a).cross(q - a).dot(n) >= 0 && (c - b).cross(q - b).dot(n) >= 0 &&
                        (a - c).cross(q - c).dot(n) >= 0;
    if (inside) return (p - q).norm();
  }
  return std::min({segment(a, b), segment(b, c), segment(c, a)});
}

// The depth crop the RGB-D ranking sees, back-projected into the wrist frame, checked against
// the scene it was rendered from: object pixels on the analytic solid's surface (its signed
// distance, in the object frame), hand pixels on the hand mesh (nearest triangle), and the camera
// centre where T_cam_wrist puts it.
TEST(Evaluate, CropPointsLieOnTheObjectAndTheHand) {
  const std::string dir = test::scratch_dir("eval", "crop_points");
  synth_quietly(dir, 6, 11);
  const data::Dataset ds(dir, "all");
  std::vector<std::array<int64_t, 3>> faces;
  {
    const auto f = hand::ProceduralHand().data().faces.to(torch::kLong).contiguous();
    const auto* p = f.data_ptr<int64_t>();
    for (int64_t k = 0; k < f.size(0); ++k) faces.push_back({p[3 * k], p[3 * k + 1], p[3 * k + 2]});
  }
  int solids = 0;
  for (int64_t i = 0; i < ds.size(); ++i) {
    const auto s = ds.get(i);
    Eigen::Vector3d camera;
    const auto all = eval::crop_points(s, ds.crop_size(), -1, camera);
    const auto object = eval::crop_points(s, ds.crop_size(), 2, camera);
    const auto hand = eval::crop_points(s, ds.crop_size(), 1, camera);
    EXPECT_LT((camera - s.T_cam_wrist.inverse().block<3, 1>(0, 3)).norm(), 1e-12);
    ASSERT_FALSE(object.empty()) << i;
    ASSERT_FALSE(hand.empty()) << i;
    EXPECT_EQ(all.size(), object.size() + hand.size()) << "no background depth in synth";
    // Hand pixels: distance to the hand mesh (brute force over its triangles).
    auto vertex = [&](int64_t v) {
      const auto k = static_cast<size_t>(3 * v);
      return Eigen::Vector3d(s.hand_vertices[k], s.hand_vertices[k + 1], s.hand_vertices[k + 2]);
    };
    std::vector<std::array<Eigen::Vector3d, 3>> tris;
    for (const auto& f : faces) tris.push_back({vertex(f[0]), vertex(f[1]), vertex(f[2])});
    std::vector<double> d_hand;
    for (const auto& p : hand) {
      double best = 1e9;
      for (const auto& t : tris) best = std::min(best, triangle_distance(p, t[0], t[1], t[2]));
      d_hand.push_back(best);
    }
    std::sort(d_hand.begin(), d_hand.end());
    EXPECT_LT(d_hand[d_hand.size() / 2], 0.001) << i;
    EXPECT_LT(d_hand[d_hand.size() * 9 / 10], 0.004) << i;
    if (s.object_shape[0] < 0) continue;
    ++solids;
    labels::Primitive shape;
    shape.kind = static_cast<labels::Primitive::Kind>(static_cast<int>(s.object_shape[0]));
    shape.dims = {s.object_shape[1], s.object_shape[2], s.object_shape[3]};
    const Eigen::Matrix4d T_obj_wrist = s.T_wrist_obj.inverse();
    std::vector<double> d_obj;
    for (const auto& p : object)
      d_obj.push_back(std::abs(shape.sdf((T_obj_wrist * p.homogeneous()).head<3>())));
    std::sort(d_obj.begin(), d_obj.end());
    EXPECT_LT(d_obj[d_obj.size() / 2], 0.001) << i;
    EXPECT_LT(d_obj[d_obj.size() * 9 / 10], 0.004) << i;
  }
  EXPECT_GT(solids, 0);
}

// success@1 / @10 of the RGB-D ranking: pooled by hand over the samples that measured it, and
// null when only some did (cached evaluations from before it would compare other samples).
TEST(EvalResult, DepthRankedSuccessIsPooledOnlyWhenEverySampleHasIt) {
  auto sample = [](bool depth, bool top1, int64_t trials, int64_t success) {
    eval::SampleMetrics m;
    m.class_id = 2;
    m.sim.simulated = true;
    m.sim.top1 = !top1;
    m.sim.top10.trials = 10;
    m.sim.has_depth_ranking = depth;
    m.sim.top1_depth = top1;
    m.sim.top10_depth.trials = trials;
    m.sim.top10_depth.success = success;
    return m;
  };
  eval::EvalResult r;
  r.samples = {sample(true, true, 10, 9), sample(true, false, 4, 1), sample(true, true, 10, 10)};
  auto s = r.summary()["sim"];
  EXPECT_DOUBLE_EQ(s["success_at_1_depth"].get<double>(), 100.0 * 2 / 3);
  EXPECT_DOUBLE_EQ(s["success_at_10_depth"].get<double>(), 100.0 * 20 / 24);
  EXPECT_DOUBLE_EQ(s["success_at_1"].get<double>(), 100.0 * 1 / 3);
  // The JSON round trip keeps the depth ranking's fields.
  const auto back = eval::SampleMetrics::from_json(r.samples[1].to_json());
  EXPECT_TRUE(back.sim.has_depth_ranking);
  EXPECT_FALSE(back.sim.top1_depth);
  EXPECT_EQ(back.sim.top10_depth.trials, 4);
  EXPECT_EQ(back.sim.top10_depth.success, 1);
  r.samples.push_back(sample(false, true, 0, 0));
  s = r.summary()["sim"];
  EXPECT_TRUE(s["success_at_1_depth"].is_null());
  EXPECT_TRUE(s["success_at_10_depth"].is_null());
  EXPECT_FALSE(eval::SampleMetrics::from_json(r.samples[3].to_json()).sim.has_depth_ranking);
}

// The top class is the unique largest logit, so "predicted == true" is exactly class_rank's
// top-1 hit (ties are misses for both), over random logits on a coarse grid that makes ties common.
TEST(Metrics, TopClassIsTheUniqueLargestLogit) {
  EXPECT_EQ(eval::top_class({0.1f, 3.0f, 2.0f}), 1);
  EXPECT_EQ(eval::top_class({1.0f, 1.0f, 0.0f}), -1);
  EXPECT_EQ(eval::top_class({0.0f, 2.0f, 2.0f}), -1);
  EXPECT_EQ(eval::top_class({2.0f, 2.0f, 3.0f}), 2);  // a tie below the top is not shared
  EXPECT_EQ(eval::top_class({-4.0f}), 0);
  EXPECT_THROW(eval::top_class({}), Error);
  // A NaN anywhere: no prediction, and a miss for class_rank whichever class is true.
  const float nan = std::numeric_limits<float>::quiet_NaN();
  EXPECT_EQ(eval::top_class({2.0f, nan}), -1);
  EXPECT_EQ(eval::class_rank({2.0f, nan}, 0), 2);
  EXPECT_EQ(eval::class_rank({2.0f, nan}, 1), 2);
  std::mt19937 gen(5);
  std::uniform_int_distribution<int> level(0, 3), label_of(0, 4);
  for (int trial = 0; trial < 2000; ++trial) {
    std::vector<float> logits(5);
    for (auto& x : logits) x = static_cast<float>(level(gen));
    const int64_t label = label_of(gen);
    EXPECT_EQ(eval::top_class(logits) == label, eval::class_rank(logits, label) == 0) << trial;
  }
}

// The guidance sweep's choice against its stated rule: the margin against its closed form, hand
// cases, and random grids checked by scanning the points in EMD order for the first within the
// margin of the best success@10.
TEST(GuidanceSweep, ChoiceIsTheBestSpreadWithinNoiseOfTheBestSuccess) {
  auto point = [](double emd, double success, int64_t samples) {
    eval::SweepPoint p;
    p.summary = {{"emd_symmetric", {{"mean", emd}}},
                 {"sim", {{"samples", samples}, {"success_at_10", success}}}};
    if (std::isnan(success)) p.summary["sim"]["success_at_10"] = nullptr;
    return p;
  };
  // 90 % of 400 trials: p = 361 / 402, 2 sqrt(2 p (1 - p) / 400) in points.
  const double p90 = 361.0 / 402.0;
  EXPECT_NEAR(eval::success_noise(90.0, 400.0), 200.0 * std::sqrt(2 * p90 * (1 - p90) / 400.0),
              1e-12);
  double noise = -1;
  // A success 1 point higher (within the ~4.3-point margin) does not outrank a better spread;
  // one 10 points higher does.
  std::vector<eval::SweepPoint> pts = {point(0.60, 90, 40), point(0.58, 89, 40)};
  EXPECT_EQ(eval::choose_guidance(pts, true, noise), 1u);
  EXPECT_NEAR(noise, eval::success_noise(90.0, 400.0), 1e-12);
  pts.push_back(point(0.65, 99, 40));
  EXPECT_EQ(eval::choose_guidance(pts, true, noise), 2u);
  // Without simulation only the EMD counts, and the margin is 0.
  EXPECT_EQ(eval::choose_guidance(pts, false, noise), 1u);
  EXPECT_EQ(noise, 0.0);
  // A point whose EMD was measured on no sample (its mean reads 0) is not the best spread.
  auto empty = point(0.0, 99, 40);
  empty.summary["emd_symmetric"]["n"] = 0;
  pts.push_back(empty);
  EXPECT_EQ(eval::choose_guidance(pts, true, noise), 2u);
  EXPECT_EQ(eval::choose_guidance(pts, false, noise), 1u);
  // A grid point that was not simulated cannot be chosen against the others' success.
  pts.push_back(point(0.50, NAN, 0));
  EXPECT_THROW(eval::choose_guidance(pts, true, noise), Error);
  EXPECT_THROW(eval::choose_guidance({}, false, noise), Error);
  std::mt19937 gen(3);
  std::uniform_real_distribution<double> emd(0.5, 0.7);
  std::uniform_int_distribution<int> held(340, 400);
  for (int trial = 0; trial < 300; ++trial) {
    std::vector<eval::SweepPoint> grid;
    for (int k = 0; k < 8; ++k) grid.push_back(point(emd(gen), held(gen) / 4.0, 40));
    double best_success = 0;
    for (const auto& q : grid) best_success = std::max(best_success, q.success_at_10());
    const double margin = eval::success_noise(best_success, 400.0);
    std::vector<size_t> order(grid.size());
    std::iota(order.begin(), order.end(), size_t{0});
    std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) {
      return grid[a].emd_symmetric() < grid[b].emd_symmetric();
    });
    size_t expected = order[0];
    for (size_t k : order)
      if (grid[k].success_at_10() >= best_success - margin) {
        expected = k;
        break;
      }
    EXPECT_EQ(eval::choose_guidance(grid, true, noise), expected) << trial;
    EXPECT_NEAR(noise, margin, 1e-12);
  }
}

// The summary's confusion matrix against a count by hand over a 34 x 34 table; its diagonal is
// the top-1 hits, and a cached line without the predicted type (an older cache) is refused.
TEST(EvalResult, ConfusionCountsEveryTrueAndPredictedPair) {
  std::mt19937 gen(11);
  std::uniform_int_distribution<int> type(1, 6), noise(0, 9);
  eval::EvalResult r;
  std::array<std::array<int64_t, 34>, 34> table{};
  int64_t hits = 0;
  for (int i = 0; i < 300; ++i) {
    eval::SampleMetrics m;
    m.index = i;
    m.class_id = type(gen);
    // Mostly right; otherwise another type, or a tie (0).
    const int roll = noise(gen);
    m.predicted_class = roll < 7 ? m.class_id : (roll < 9 ? type(gen) : 0);
    m.rank = m.predicted_class == m.class_id ? 0 : 1;
    hits += m.rank == 0;
    ++table[static_cast<size_t>(m.class_id)][static_cast<size_t>(m.predicted_class)];
    r.samples.push_back(m);
  }
  const auto s = r.summary();
  int64_t listed = 0, diagonal = 0, previous = -1;
  for (const auto& e : s["confusion"]) {
    const int t = e["true"], p = e["predicted"];
    const int64_t count = e["count"];
    EXPECT_EQ(count, table[static_cast<size_t>(t)][static_cast<size_t>(p)]) << t << " " << p;
    EXPECT_GT(count, 0);
    EXPECT_GT(t * 34 + p, previous);  // ordered by true, then predicted type
    previous = t * 34 + p;
    listed += count;
    if (t == p) diagonal += count;
  }
  int64_t pairs = 0;
  for (const auto& row : table)
    for (int64_t c : row) pairs += c > 0;
  EXPECT_EQ(static_cast<int64_t>(s["confusion"].size()), pairs);
  EXPECT_EQ(listed, 300);
  EXPECT_EQ(diagonal, hits);
  EXPECT_DOUBLE_EQ(s["ta_top1"].get<double>(), 100.0 * static_cast<double>(hits) / 300);
  auto line = r.samples[3].to_json();
  EXPECT_EQ(eval::SampleMetrics::from_json(line).predicted_class, r.samples[3].predicted_class);
  line.erase("predicted_class");
  EXPECT_THROW(eval::SampleMetrics::from_json(line), std::exception);
}

// A dataset labelled from HOGraspNet holds MANO hands: evaluating it with the procedural hand's
// fingertips and regions would score the template and intent on the wrong vertices, so it is
// refused with the option to pass; a named hand model file that is not there names itself.
TEST(Evaluate, MANOHandDataNeedsItsHandModel) {
  const std::string dir = test::scratch_dir("eval", "mano_source");
  synth_quietly(dir + "/synth", 2, 3);
  const data::Dataset synth(dir + "/synth", "all");
  EXPECT_EQ(synth.source(), "synth");
  std::filesystem::create_directories(dir + "/hgn");
  data::write_shard(dir + "/hgn/shard-00000.h5", {synth.get(0), synth.get(1)},
                    data::ShardInfo{"hograspnet", synth.crop_size(), "{}", /*resume=*/""});
  const data::Dataset ds(dir + "/hgn", "all");
  EXPECT_EQ(ds.source(), "hograspnet");
  model::GraspModel m(test::tiny_config(model::Variant::HandOnly));
  eval::EvalOptions o;
  o.split = "all";
  const auto err = test::error_of([&] { eval::evaluate(m, ds, o, "mano", true); });
  EXPECT_NE(err.find("MANO hands"), std::string::npos) << err;
  EXPECT_NE(err.find("--hand"), std::string::npos) << err;
  o.hand_model = dir + "/MANO_RIGHT.npz";
  const auto missing = test::error_of([&] { eval::evaluate(m, ds, o, "mano", true); });
  EXPECT_NE(missing.find("MANO_RIGHT.npz"), std::string::npos) << missing;
}

// The hand-noise level travels into the budget's stated configuration (its dataset follows from
// it); an unknown level is refused before any work.
TEST(Ablate, HandNoiseIsPartOfTheBudget) {
  EXPECT_EQ(eval::ablate_budget("full").to_json()["hand_noise"]["level"], "none");
  const auto b = eval::ablate_budget("full", "wilor");
  EXPECT_EQ(b.hand_noise, "wilor");
  const auto j = b.to_json()["hand_noise"];
  EXPECT_EQ(j["level"], "wilor");
  EXPECT_GT(j["joint_sigma"].get<double>(), 0.0);
  EXPECT_THROW(eval::ablate_budget("full", "3x"), Error);
}

// The overrides replace exactly the fields they name, nested ones included: the result equals
// the budget with those fields set by hand, and the report's configuration records them.
TEST(Ablate, TrainOverridesReplaceOnlyTheirFields) {
  auto b = eval::ablate_budget("full", "wilor");
  auto expected = b.train;
  expected.lr = 1e-3;
  expected.cond_drop = 0.1;
  expected.model.t_schedule = "logit-normal";
  const auto patch = nlohmann::json::parse(
      R"({"lr": 1e-3, "cond_drop": 0.1, "model": {"t_schedule": "logit-normal"}})");
  eval::override_training(b, patch, "recipe.json");
  EXPECT_EQ(b.train.to_json(), expected.to_json());
  EXPECT_EQ(b.to_json()["train_overrides"], patch);
  EXPECT_FALSE(eval::ablate_budget("full").to_json().contains("train_overrides"));
  // A second call adds its fields to the first's.
  eval::override_training(b, nlohmann::json{{"seed", 1}}, "seed.json");
  EXPECT_EQ(b.train.seed, 1u);
  EXPECT_EQ(b.train.lr, 1e-3);
  EXPECT_EQ(b.to_json()["train_overrides"]["seed"], 1);
  EXPECT_EQ(b.to_json()["train_overrides"]["lr"], 1e-3);

  // Refused, naming the file and the field: unknown, null, out of range, each run's own.
  const auto error = [](const char* text) {
    auto c = eval::ablate_budget("full");
    return test::error_of(
        [&] { eval::override_training(c, nlohmann::json::parse(text), "r.json"); });
  };
  for (const auto& [text, says] :
       {std::pair{R"({"lrr": 1})", "unknown field 'lrr'"},
        std::pair{R"({"model": {"dit": {"depth": null}}})", "'model.dit.depth' is null"},
        std::pair{R"({"cond_drop": 1.5})", "cond_drop"},
        std::pair{R"({"model": {"variant": "image"}})", "'model.variant' is each"},
        std::pair{R"({"model": {"method": "diffusion"}})", "'model.method' is each"},
        std::pair{R"([1, 2])", "must be a JSON object"}}) {
    const auto e = error(text);
    EXPECT_NE(e.find("r.json"), std::string::npos) << text << ": " << e;
    EXPECT_NE(e.find(says), std::string::npos) << text << ": " << e;
  }
}

// A DiT preset replaces the budget's size (its explicit dim/depth/heads do not win over it);
// the override's own fields still apply on top.
TEST(Ablate, TrainOverridesPresetSetsTheWholeSize) {
  const auto base = model::DiTOptions::base();
  auto b = eval::ablate_budget("full");
  ASSERT_NE(b.train.model.dit.dim, base.dim);  // else the test shows nothing
  eval::override_training(b, nlohmann::json::parse(R"({"model": {"dit": {"preset": "base"}}})"),
                          "r.json");
  EXPECT_EQ(b.train.model.dit.dim, base.dim);
  EXPECT_EQ(b.train.model.dit.depth, base.depth);
  EXPECT_EQ(b.train.model.dit.heads, base.heads);
  auto c = eval::ablate_budget("full");
  eval::override_training(
      c, nlohmann::json::parse(R"({"model": {"dit": {"preset": "base", "depth": 3}}})"), "r.json");
  EXPECT_EQ(c.train.model.dit.dim, base.dim);
  EXPECT_EQ(c.train.model.dit.depth, 3);
}

// A folder's runs are reused only for the budget that made them: another recipe is refused
// naming the folder's configuration and the first differing field, before any work.
TEST(Ablate, FolderOfAnotherRecipeIsRefused) {
  const auto a = eval::ablate_budget("smoke").to_json();
  EXPECT_NO_THROW(eval::check_same_runs(a, a, "cfg"));
  // Read back from a file: 1e-3 as 0.001 and integers as doubles are the same values.
  EXPECT_NO_THROW(eval::check_same_runs(nlohmann::json::parse(a.dump()), a, "cfg"));
  // Keys an older version did not write are not compared; the evaluation options may differ.
  auto older = a;
  older["train"].erase("hand_drop");
  older["eval"]["simulate"] = !a["eval"]["simulate"].get<bool>();
  EXPECT_NO_THROW(eval::check_same_runs(older, a, "cfg"));

  auto tuned = eval::ablate_budget("smoke");
  eval::override_training(tuned, nlohmann::json{{"lr", 1e-3}}, "r.json");
  auto e =
      test::error_of([&] { eval::check_same_runs(a, tuned.to_json(), "f/ablate_config.json"); });
  EXPECT_NE(e.find("f/ablate_config.json"), std::string::npos) << e;
  EXPECT_NE(e.find("'train_overrides'"), std::string::npos) << e;
  auto deeper = a;
  deeper["train"]["model"]["dit"]["depth"] = 7;
  e = test::error_of([&] { eval::check_same_runs(deeper, a, "cfg"); });
  EXPECT_NE(e.find("'train.model.dit.depth' = 7"), std::string::npos) << e;
  auto noise = a;
  noise["hand_noise"] = eval::ablate_budget("smoke", "wilor").to_json()["hand_noise"];
  e = test::error_of([&] { eval::check_same_runs(noise, a, "cfg"); });
  EXPECT_NE(e.find("'hand_noise."), std::string::npos) << e;
  auto more = eval::ablate_budget("smoke");
  more.samples = 96;  // `ablate --samples 96`
  e = test::error_of([&] { eval::check_same_runs(a, more.to_json(), "cfg"); });
  EXPECT_NE(e.find("'samples' = 48, this run has 96"), std::string::npos) << e;
  // The catalogue: written only when not the default, and a folder without it made its data
  // with the default 12 (data::SynthOptions), so `--instances 48` is refused there, and an
  // explicit 12 (or 12.0, as a file may hold it) is the same as none.
  const data::SynthOptions synth_defaults;
  EXPECT_EQ(eval::AblateBudget::kDefaultInstancesPerFamily, synth_defaults.instances_per_family);
  EXPECT_FALSE(a.contains("instances_per_family"));
  auto instances48 = eval::ablate_budget("smoke");
  instances48.instances_per_family = 48;  // `ablate --instances 48`
  EXPECT_EQ(instances48.to_json().at("instances_per_family"), 48);
  e = test::error_of([&] { eval::check_same_runs(a, instances48.to_json(), "cfg"); });
  EXPECT_NE(e.find("'instances_per_family' = 12, this run has 48"), std::string::npos) << e;
  e = test::error_of([&] { eval::check_same_runs(instances48.to_json(), a, "cfg"); });
  EXPECT_NE(e.find("'instances_per_family' = 48, this run has 12"), std::string::npos) << e;
  for (const auto& same : {nlohmann::json(12), nlohmann::json(12.0)}) {
    auto explicit12 = a;
    explicit12["instances_per_family"] = same;
    EXPECT_NO_THROW(eval::check_same_runs(explicit12, a, "cfg")) << same;
  }
  // A value no catalogue can have is the file's error, not another recipe.
  for (const auto& bad : {nlohmann::json("48"), nlohmann::json(48.5), nlohmann::json(3),
                          nlohmann::json(1001), nlohmann::json(-48)}) {
    auto odd = a;
    odd["instances_per_family"] = bad;
    e = test::error_of([&] { eval::check_same_runs(odd, instances48.to_json(), "f/cfg.json"); });
    EXPECT_NE(e.find("f/cfg.json: field 'instances_per_family' must be a whole number from 4 to "
                     "1000, got " +
                     bad.dump()),
              std::string::npos)
        << e;
  }

  // Through ablate(): refused before the data are made.
  const auto dir = test::scratch_dir("eval", "ablate_other_recipe");
  std::ofstream(std::filesystem::path(dir) / "ablate_config.json") << a.dump(2);
  e = test::error_of([&] { eval::ablate(tuned, dir, true); });
  EXPECT_NE(e.find("ablate_config.json"), std::string::npos) << e;
  EXPECT_NE(e.find("give another --out"), std::string::npos) << e;
  EXPECT_FALSE(std::filesystem::exists(std::filesystem::path(dir) / "data"));
}

// `ablate --instances N` makes its data from a catalogue of N instances per family (the
// dataset's manifest, written by synth, records it), and its report and configuration say so.
TEST(Ablate, InstancesMakeTheCatalogue) {
  const auto dir = test::scratch_dir("eval", "ablate_instances");
  auto budget = eval::ablate_budget("smoke");
  budget.eval.simulate = false;
  budget.instances_per_family = 5;
  eval::ablate(budget, dir, true, {"flow/hand-only"});
  const auto manifest = read_json_file(dir + "/data/manifest.json", "manifest");
  EXPECT_EQ(manifest.at("options").at("instances_per_family"), 5);
  EXPECT_EQ(read_json_file(dir + "/ablate_config.json", "config").at("instances_per_family"), 5);
  std::ifstream in(dir + "/report.md");
  const std::string md((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_NE(md.find("5 instances per family (`--instances`)"), std::string::npos) << md;
  // The test split holds only the last two instances of each family (instance k of family f
  // has id f·5 + k): the catalogue's size reached the split.
  const data::Dataset test_split(dir + "/data", "test");
  ASSERT_GT(test_split.size(), 0);
  for (int64_t i = 0; i < test_split.size(); ++i)
    EXPECT_GE(test_split.object_instance(i) % 5, 3) << i;
}

TEST(Ablate, SmokeBudgetEndToEnd) {
  const auto dir = test::scratch_dir("eval", "ablate");
  auto budget = eval::ablate_budget("smoke");
  budget.eval.simulate = true;  // as `ablate` runs by default; few labels keep it quick
  budget.eval.sim_max_labels = 4;
  const auto checks = eval::ablate(budget, dir, true);
  EXPECT_NE(checks.find("ground-truth labels hold in simulation"), std::string::npos);
  EXPECT_NE(checks.find("## Checks"), std::string::npos);
  std::ifstream in(dir + "/report.md");
  const std::string md((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_NE(md.find("| Baseline | TA(%) ↑ | CA(%) ↑ | contact F1(%) ↑ | EMD ↓ | EMD symmetric ↓ |"),
            std::string::npos);
  for (const char* row :
       {"*HOGraspDiff*", "*HOGraspFlow*", "w/o image (hand only)", "w/ image CB",
        "w/ Contact (oracle)", "untrained prior", "thumb–index template", "## Per grasp type",
        "coverage / precision", "2 cm & 20°", "## Simulated execution (MuJoCo)", "success@1 ↑",
        "RGB-D success@10 ↑", "ground-truth labels (validates", "## Taxonomy confusions"})
    EXPECT_NE(md.find(row), std::string::npos) << row;
  std::ifstream mj(dir + "/metrics.json");
  const auto j = nlohmann::json::parse(mj);
  ASSERT_EQ(j["results"].size(), 8u);
  for (const auto& r : j["results"])
    for (const char* k :
         {"ta_top1", "ta_top3", "ca", "contact_f1", "emd", "emd_rotation", "emd_translation",
          "emd_symmetric", "coverage", "precision", "coverage_symmetric", "precision_symmetric",
          "coverage_near", "precision_near", "per_type", "baselines", "confusion"})
      EXPECT_TRUE(r.contains(k)) << k;
  for (const auto& r : j["results"]) {
    // The confusion matrix holds every test sample once; its diagonal is TA's hits (from ranks).
    int64_t all = 0, diagonal = 0;
    for (const auto& e : r["confusion"]) {
      all += e["count"].get<int64_t>();
      if (e["true"] == e["predicted"]) diagonal += e["count"].get<int64_t>();
    }
    EXPECT_EQ(all, r["samples"].get<int64_t>()) << r["name"];
    EXPECT_NEAR(100.0 * static_cast<double>(diagonal) / static_cast<double>(all),
                r["ta_top1"].get<double>(), 1e-9)
        << r["name"];
  }
  for (const auto& r : j["results"]) {
    // The symmetric distance never exceeds the paper's, pair by pair, so neither can its EMD.
    EXPECT_LE(r["emd_symmetric"]["mean"].get<double>(), r["emd"]["mean"].get<double>() + 1e-12);
    EXPECT_LE(r["baselines"]["prior_symmetric"]["mean"].get<double>(),
              r["baselines"]["prior"]["mean"].get<double>() + 1e-12);
    EXPECT_GE(r["coverage_symmetric"].get<double>(), r["coverage"].get<double>() - 1e-12);
  }
  for (const auto& r : j["results"]) {
    // Every smoke test sample's object is an analytic solid, so all are simulated; counts add up.
    const auto& s = r["sim"];
    EXPECT_EQ(s["samples"].get<int64_t>(), 3);
    int64_t total = 0;
    for (const auto& [k, v] : s["outcomes"].items()) total += v.get<int64_t>();
    EXPECT_EQ(total, 3 * budget.eval.sampler.grasps) << r["name"];
    for (const char* k : {"success_at_1", "success_at_10", "success_at_1_depth",
                          "success_at_10_depth", "success_all", "labels", "prior"}) {
      ASSERT_TRUE(s[k].is_number()) << k;
      EXPECT_GE(s[k].get<double>(), 0.0);
      EXPECT_LE(s[k].get<double>(), 100.0);
    }
  }
  for (const char* png :
       {"emd_hist.png", "emd_hist_flow.png", "emd_hist_diffusion.png", "denoising.png"}) {
    std::ifstream f(dir + "/" + png, std::ios::binary);
    char sig[8] = {};
    f.read(sig, 8);
    EXPECT_EQ(std::string(sig + 1, 3), "PNG") << png;
  }
  // A second run reuses every evaluation (resumable) and gives the same report.
  eval::ablate(budget, dir, true);
  std::ifstream in2(dir + "/report.md");
  const std::string md2((std::istreambuf_iterator<char>(in2)), std::istreambuf_iterator<char>());
  EXPECT_EQ(md, md2);
  // A cache of an older format (here 5, its lines also without "predicted_class") is
  // evaluated again, reusing the trained run; the evaluation is deterministic, so the samples
  // come out the same.
  const std::string cache = dir + "/eval/flow-hand-only.jsonl";
  std::vector<std::string> lines;
  {
    std::ifstream c(cache);
    for (std::string l; std::getline(c, l);) lines.push_back(l);
  }
  ASSERT_GT(lines.size(), 1u);
  auto head = nlohmann::json::parse(lines[0]);
  EXPECT_EQ(head["format"], 6);
  head["format"] = 5;  // before the header held the evaluation options
  auto old_line = nlohmann::json::parse(lines[1]);
  old_line.erase("predicted_class");
  {
    std::ofstream c(cache);
    c << head.dump() << "\n" << old_line.dump() << "\n";  // and a truncated sample list
  }
  eval::ablate(budget, dir, true);
  std::vector<std::string> again;
  {
    std::ifstream c(cache);
    for (std::string l; std::getline(c, l);) again.push_back(l);
  }
  ASSERT_EQ(again.size(), lines.size());
  EXPECT_EQ(nlohmann::json::parse(again[0])["format"], 6);
  for (size_t k = 1; k < lines.size(); ++k) EXPECT_EQ(again[k], lines[k]) << k;
  // Other evaluation options (`--eval-samples 2 --no-simulate`), in a copy of the folder: every
  // cache is evaluated again with them (2 samples, no simulation), the trained runs reused.
  const auto other = test::scratch_dir("eval", "ablate_other_options");
  std::filesystem::remove_all(other);
  std::filesystem::copy(dir, other, std::filesystem::copy_options::recursive);
  auto fewer = budget;
  fewer.eval.max_samples = 2;
  fewer.eval.simulate = false;
  eval::ablate(fewer, other, true);
  for (const auto& e : std::filesystem::directory_iterator(other + "/eval")) {
    std::vector<nlohmann::json> two;
    std::ifstream c(e.path());
    for (std::string l; std::getline(c, l);) two.push_back(nlohmann::json::parse(l));
    ASSERT_EQ(two.size(), 3u) << e.path();
    EXPECT_EQ(two[0]["eval"]["max_samples"], 2) << e.path();
    EXPECT_FALSE(two[0]["eval"]["simulate"].get<bool>()) << e.path();
    for (size_t k = 1; k < two.size(); ++k) EXPECT_TRUE(two[k]["sim"].is_null()) << e.path();
  }
  // A subset run with the first options: its variant is evaluated again with them, and the
  // other 7 (evaluated with other options) are left out of the report, not mixed into it,
  // each named on stderr with the flag that evaluates it again.
  testing::internal::CaptureStderr();
  eval::ablate(budget, other, true, {"flow/hand-only"});
  {
    const auto err = testing::internal::GetCapturedStderr();
    size_t notes = 0;
    for (auto at = err.find("left out of the report"); at != std::string::npos;
         at = err.find("left out of the report", at + 1))
      ++notes;
    EXPECT_EQ(notes, 7u) << err;
    for (const auto* v : {"diffusion/hand-only", "diffusion/image+codebook", "flow/contact-oracle"})
      EXPECT_NE(err.find(std::string("(--variants ") + v + " evaluates it again)"),
                std::string::npos)
          << v << "\n"
          << err;
    EXPECT_EQ(err.find("(--variants flow/hand-only "), std::string::npos) << err;
    std::ifstream mj2(other + "/metrics.json");
    const auto j2 = nlohmann::json::parse(mj2);
    ASSERT_EQ(j2["results"].size(), 1u);
    EXPECT_EQ(j2["results"][0]["name"], "flow / hand-only");
    EXPECT_EQ(j2["results"][0]["samples"], 3);
    EXPECT_EQ(j2["results"][0]["ta_top1"], j["results"][4]["ta_top1"]);
  }
  // A count above the split's is the whole split: recorded as 0, every test sample evaluated.
  auto beyond = budget;
  beyond.eval.max_samples = 1000;
  eval::ablate(beyond, other, true, {"flow/hand-only"});
  {
    std::ifstream c(other + "/eval/flow-hand-only.jsonl");
    std::vector<nlohmann::json> all;
    for (std::string l; std::getline(c, l);) all.push_back(nlohmann::json::parse(l));
    ASSERT_FALSE(all.empty());
    EXPECT_EQ(all[0]["eval"]["max_samples"], 0);
    EXPECT_EQ(static_cast<int64_t>(all.size()) - 1, data::Dataset(dir + "/data", "test").size());
  }
  EXPECT_THROW(eval::ablate_budget("medium"), Error);

  // Guidance chosen on the validation split: a 2 x 2 grid of (w, λ_gd) on the smoke run.
  auto m = model::load_model(dir + "/runs/flow-image-codebook/model");
  const data::Dataset val(dir + "/data", "val");
  eval::GuidanceSweepOptions g;
  g.cfg_weights = {1.0, 2.0};
  g.guidance_weights = {0.0, 0.05};
  g.eval.max_samples = 2;
  g.eval.sampler = budget.eval.sampler;
  const auto sw = eval::sweep_guidance(m, val, g, true);
  ASSERT_EQ(sw.points.size(), 4u);
  size_t best = 0;
  for (size_t k = 0; k < 4; ++k)
    if (sw.points[k].emd_symmetric() < sw.points[best].emd_symmetric()) best = k;
  EXPECT_EQ(sw.best, best);
  EXPECT_EQ(sw.points[3].cfg_weight, 2.0);
  EXPECT_EQ(sw.points[3].guidance_weight, 0.05);
  // The grid point (w = 1, λ = 0) is a plain evaluation with guidance off.
  auto e = g.eval;
  e.sampler.cfg_weight = 1.0;
  e.sampler.guidance.enabled = false;
  const auto direct = eval::evaluate(m, val, e, "direct", true).summary();
  EXPECT_DOUBLE_EQ(sw.points[0].emd_symmetric(), direct["emd_symmetric"]["mean"].get<double>());
  const auto sdir = test::scratch_dir("eval", "sweep");
  eval::write_guidance_sweep(sw, g, sdir, "smoke sweep");
  for (const char* f : {"sweep.md", "sweep.jsonl", "sweep.png"})
    EXPECT_TRUE(std::filesystem::exists(sdir + "/" + f)) << f;
  g.cfg_weights.clear();
  EXPECT_THROW(eval::sweep_guidance(m, val, g, true), Error);

  // A subset reuses the cached evaluations; the report keeps every variant the folder has an
  // evaluation of (here all but the one whose cache is removed), in report order; an unknown
  // name is refused before any work, listing the names there are.
  std::filesystem::remove(dir + "/eval/diffusion-hand-only.jsonl");
  eval::ablate(budget, dir, true, {"flow/hand-only", "diffusion/image"});
  std::ifstream ms(dir + "/metrics.json");
  const auto sub = nlohmann::json::parse(ms);
  ASSERT_EQ(sub["results"].size(), 7u);
  EXPECT_EQ(sub["results"][0]["name"], "diffusion / image");
  EXPECT_EQ(sub["results"][3]["name"], "flow / hand-only");
  EXPECT_EQ(sub["results"][3]["ta_top1"], j["results"][4]["ta_top1"]);
  std::ifstream rs(dir + "/report.md");
  const std::string rmd((std::istreambuf_iterator<char>(rs)), std::istreambuf_iterator<char>());
  EXPECT_NE(rmd.find("This report holds 7 of the 8 variants"), std::string::npos);
  const auto bad = test::error_of([&] { eval::ablate(budget, dir, true, {"flow/hands"}); });
  EXPECT_NE(bad.find("'flow/hands'"), std::string::npos) << bad;
  EXPECT_NE(bad.find("flow/image+codebook"), std::string::npos) << bad;
}

}  // namespace
}  // namespace hgf
