// The estimated-wrist placement (eval/placement.hpp) against closed forms: an estimate that only
// moves the wrist along the ray, or only rotates it, gives T_W_W′ as constructed; the Z-only ICP
// on the rendered depth crop undoes the depth error (as the ICP's own tests on the same
// frames); no hand pixels: the ICP refuses and the RGB-D placement is the RGB one. And
// evaluate() with Wrist::Estimated simulates every generated grasp at T_obj_W · T_W_W′ · g and
// the RGB-D top 10 at the ICP-corrected placement, checked by simulating them again here.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>

#include "core/error.hpp"
#include "core/rng.hpp"
#include "data/shard.hpp"
#include "data/synth.hpp"
#include "eval/evaluate.hpp"
#include "eval/placement.hpp"
#include "eval/ranking.hpp"
#include "eval/wrist_study.hpp"
#include "hand/procedural.hpp"
#include "labels/gripper.hpp"
#include "labels/primitive.hpp"
#include "model/grasp_model.hpp"
#include "render/depth_noise.hpp"
#include "sim/simulator.hpp"
#include "support/errors.hpp"
#include "support/hand_faces.hpp"
#include "support/scratch.hpp"
#include "support/tiny_data.hpp"

namespace hgf {
namespace {

Eigen::MatrixX3d true_vertices(const data::Sample& s) {  // wrist frame W
  Eigen::MatrixX3d V(static_cast<Eigen::Index>(s.hand_vertices.size() / 3), 3);
  for (Eigen::Index v = 0; v < V.rows(); ++v)
    for (int a = 0; a < 3; ++a) V(v, a) = s.hand_vertices[static_cast<size_t>(v * 3 + a)];
  return V;
}

// `samples` synth samples with WiLoR-level estimated hands in a scratch folder named `name`.
std::string wilor_samples(const std::string& name, uint64_t seed, int64_t samples = 4) {
  const std::string dir = test::scratch_dir("placement", name);
  data::SynthRunOptions so;
  so.samples = samples;
  so.seed = seed;
  so.quiet = true;
  data::SynthOptions opts;
  opts.hand_noise = data::hand_noise("wilor");
  data::run_synth(dir, opts, so);
  return dir;
}

model::GraspModel bundled_model() {
  return model::load_model(std::string(HGF_SOURCE_DIR) + "/models/hograspflow-small");
}

// A small simulated evaluation of every sample (no baselines).
eval::EvalOptions simulated_eval(int labels, int64_t grasps, int steps) {
  eval::EvalOptions e;
  e.split = "all";
  e.simulate = true;
  e.baselines = false;
  e.sim_max_labels = labels;
  e.sampler.grasps = grasps;
  e.sampler.ode.steps = steps;
  return e;
}

Eigen::Vector3d centre_in_camera(const data::Sample& s) {
  const auto V = true_vertices(s);
  const Eigen::Vector3d c = V.colwise().mean().transpose();
  return (s.T_cam_wrist * c.homogeneous()).head<3>();
}

TEST(EstimatedWrist, DepthErrorIsTheConstructedOffsetAndTheIcpUndoesIt) {
  const auto dir = test::write_rendered_frames(test::scratch_dir("placement", "depth"), 8, 5, 128);
  const data::Dataset ds(dir);
  const auto F = test::procedural_hand_faces();
  std::vector<double> after;
  for (int64_t i = 0; i < ds.size(); ++i) {
    auto s = ds.get(i);
    const auto V = true_vertices(s);  // the estimate's articulation is the truth's here
    const Eigen::Vector3d ray = centre_in_camera(s).normalized();
    for (double delta : {-0.08, -0.03, 0.04, 0.09}) {
      s.estimate.T_cam_wrist = s.T_cam_wrist;
      s.estimate.T_cam_wrist.topRightCorner<3, 1>() += delta * ray;
      const auto p = eval::estimated_wrist(s, ds.crop_size(), V, F);
      // T_W_W′ = T_cam_W⁻¹ · Translate(δ ray) · T_cam_W: the rotation I, the translation
      // R_cam_Wᵀ δ ray.
      const Eigen::Vector3d t = s.T_cam_wrist.topLeftCorner<3, 3>().transpose() * (delta * ray);
      EXPECT_LT((p.T_wrist_rgb.topLeftCorner<3, 3>() - Eigen::Matrix3d::Identity()).norm(), 1e-9);
      EXPECT_LT((p.T_wrist_rgb.topRightCorner<3, 1>() - t).norm(), 1e-9);
      EXPECT_NEAR(p.translation_error, std::abs(delta), 1e-9);
      EXPECT_NEAR(p.rotation_error, 0.0, 1e-7);
      ASSERT_TRUE(p.icp.applied) << p.icp.reason;
      // The ICP moves the wrist along its ray only: the rotation stays, the error shrinks.
      EXPECT_LT((p.T_wrist_depth.topLeftCorner<3, 3>() - Eigen::Matrix3d::Identity()).norm(), 1e-9);
      EXPECT_NEAR(p.translation_error_icp, (p.T_wrist_depth.topRightCorner<3, 1>().norm()), 1e-12);
      EXPECT_LT(p.translation_error_icp, 0.01) << "frame " << i << ", δ " << delta;
      after.push_back(p.translation_error_icp);
    }
  }
  std::sort(after.begin(), after.end());
  EXPECT_LT(after[after.size() / 2], 0.005);
}

TEST(EstimatedWrist, RotationErrorIsTheConstructedAngleAndOnlyTheRigidIcpCorrectsIt) {
  const auto dir = test::write_rendered_frames(test::scratch_dir("placement", "rot"), 3, 9, 96);
  const data::Dataset ds(dir);
  const auto F = test::procedural_hand_faces();
  std::vector<double> after;  // the rotation error after the rigid refinement
  for (int64_t i = 0; i < ds.size(); ++i) {
    auto s = ds.get(i);
    const auto V = true_vertices(s);
    for (double deg : {5.0, 17.0, 40.0}) {
      const double a = deg * 3.14159265358979323846 / 180.0;
      const Eigen::Matrix3d dR =
          Eigen::AngleAxisd(a, Eigen::Vector3d(1, 2, -1).normalized()).toRotationMatrix();
      s.estimate.T_cam_wrist = s.T_cam_wrist;
      s.estimate.T_cam_wrist.topLeftCorner<3, 3>() = dR * s.T_cam_wrist.topLeftCorner<3, 3>();
      const auto p = eval::estimated_wrist(s, ds.crop_size(), V, F);
      EXPECT_NEAR(p.rotation_error, a, 1e-9);
      EXPECT_NEAR(p.translation_error, 0.0, 1e-12);
      // T_W_W′'s rotation is R_cam_Wᵀ dR R_cam_W (a rotation about the wrist origin).
      const Eigen::Matrix3d R = s.T_cam_wrist.topLeftCorner<3, 3>();
      EXPECT_LT((p.T_wrist_rgb.topLeftCorner<3, 3>() - R.transpose() * dR * R).norm(), 1e-9);
      EXPECT_LT(
          (p.T_wrist_depth.topLeftCorner<3, 3>() - p.T_wrist_rgb.topLeftCorner<3, 3>()).norm(),
          1e-12);
      EXPECT_NEAR(p.rotation_error_icp, p.rotation_error, 1e-9);
      EXPECT_FALSE(p.rigid.applied);
      // With the rigid refinement the RGB-D placement's rotation error shrinks (the estimate's
      // articulation is exact here); the RGB placement is the reconstruction's, unchanged.
      const render::RigidIcpOptions rigid;
      const auto q = eval::estimated_wrist(s, ds.crop_size(), V, F, {}, &rigid);
      EXPECT_EQ(q.T_wrist_rgb, p.T_wrist_rgb);
      if (deg < 30) {
        EXPECT_TRUE(q.rigid.applied) << q.rigid.reason;
        after.push_back(q.rotation_error_icp);
      }
    }
  }
  std::sort(after.begin(), after.end());
  EXPECT_LT(after[after.size() / 2], 3 * 3.14159265358979323846 / 180);
}

// RigidVertices::HandThenPalm on WiLoR-level estimates (12 synth samples): its first
// registration is the Hand one's, exactly; its second registers the palm's camera-facing
// vertices (counted here from the camera-facing test and the palm's flags); the wrist it
// reports is the composition palm.T · rigid.T · Translate(s d) of the estimate (recomputed here
// from the reports); and it leaves the wrist nearer the true one than the hand's registration
// alone, in the median (the estimate's fingers are off by their joint errors, the palm moves
// with the wrist; measured on 301 validation samples: 2.0° → 1.1°, docs/evaluation.md).
TEST(EstimatedWrist, ThePalmAfterTheHandLandsNearerTheTrueWrist) {
  const data::Dataset ds(wilor_samples("hand-then-palm", 41, 12));
  const auto F = test::procedural_hand_faces();
  const hand::ProceduralHand hand_model;
  const auto palm = hand::palm_vertices(hand_model);
  const render::RigidIcpOptions rigid;
  // palm_widths reach the palm's stage (one 20 mm kernel ends elsewhere than 5 → 1 mm), and
  // a "palm" of 10 vertices is refused with the count rather than registering every vertex.
  auto wide = rigid;
  wide.palm_widths = {0.02};
  std::vector<bool> tiny(palm.size(), false);
  for (size_t v = 0, n = 0; v < palm.size() && n < 10; ++v)
    if (palm[v]) tiny[v] = true, ++n;
  std::vector<double> hand_error, then_palm_error;
  int64_t palm_moved = 0, differs = 0;
  for (int64_t i = 0; i < ds.size(); ++i) {
    const auto s = ds.get(i);
    const auto V = eval::estimated_hand_vertices(hand_model, s);
    const auto h = eval::estimated_wrist(s, ds.crop_size(), V, F, {}, &rigid,
                                         render::RigidVertices::Hand, &palm);
    const auto p = eval::estimated_wrist(s, ds.crop_size(), V, F, {}, &rigid,
                                         render::RigidVertices::HandThenPalm, &palm);
    ASSERT_TRUE(p.icp.applied) << "sample " << i << ": " << p.icp.reason;
    EXPECT_EQ(p.rigid.T, h.rigid.T) << "sample " << i;
    EXPECT_EQ(p.rigid.votes, h.rigid.votes) << "sample " << i;
    EXPECT_FALSE(h.palm.applied);
    EXPECT_EQ(h.palm.model, 0);
    // The palm's camera-facing vertices at the estimate.
    Eigen::MatrixX3d Vc(V.rows(), 3);
    for (Eigen::Index v = 0; v < V.rows(); ++v)
      Vc.row(v) =
          (s.estimate.T_cam_wrist * V.row(v).transpose().homogeneous()).head<3>().transpose();
    std::vector<Eigen::Vector3d> pts, nrm;
    std::vector<Eigen::Index> rows;
    render::camera_facing(Vc, F, pts, nrm, &rows);
    const auto facing_palm = std::count_if(
        rows.begin(), rows.end(), [&](Eigen::Index v) { return palm[static_cast<size_t>(v)]; });
    EXPECT_TRUE(p.palm.subset) << "sample " << i;
    EXPECT_EQ(p.palm.model, facing_palm) << "sample " << i;
    Eigen::Matrix4d shift = Eigen::Matrix4d::Identity();
    shift.topRightCorner<3, 1>() = p.icp.shift * p.icp.ray;
    const Eigen::Matrix4d expected =
        s.T_cam_wrist.inverse() * p.palm.T * p.rigid.T * shift * s.estimate.T_cam_wrist;
    EXPECT_LT((p.T_wrist_depth - expected).cwiseAbs().maxCoeff(), 1e-12) << "sample " << i;
    palm_moved += p.palm.applied && p.palm.rotation > 1e-4;
    hand_error.push_back(h.rotation_error_icp);
    then_palm_error.push_back(p.rotation_error_icp);
    const auto q = eval::estimated_wrist(s, ds.crop_size(), V, F, {}, &wide,
                                         render::RigidVertices::HandThenPalm, &palm);
    differs += (p.T_wrist_depth - q.T_wrist_depth).cwiseAbs().maxCoeff() > 1e-9;
    const auto few = eval::estimated_wrist(s, ds.crop_size(), V, F, {}, &rigid,
                                           render::RigidVertices::HandThenPalm, &tiny);
    EXPECT_FALSE(few.palm.applied);
    EXPECT_NE(few.palm.reason.find("of the palm's vertices face the camera (need 30)"),
              std::string::npos)
        << few.palm.reason;
    EXPECT_EQ(few.T_wrist_depth, h.T_wrist_depth);  // refused, the hand's answer stays
  }
  EXPECT_GT(palm_moved, 0) << "the palm's registration moved no sample: the test checks nothing";
  EXPECT_GT(differs, 0) << "palm_widths changed no sample's wrist";
  std::sort(hand_error.begin(), hand_error.end());
  std::sort(then_palm_error.begin(), then_palm_error.end());
  const double deg = 180 / 3.14159265358979323846;
  std::printf("median wrist rotation after: hand %.2f°, hand then palm %.2f°\n",
              hand_error[hand_error.size() / 2] * deg,
              then_palm_error[then_palm_error.size() / 2] * deg);
  EXPECT_LT(then_palm_error[then_palm_error.size() / 2], hand_error[hand_error.size() / 2]);
}

TEST(EstimatedWrist, WithoutHandPixelsTheIcpRefusesAndBadCropsAreErrors) {
  const auto dir = test::write_rendered_frames(test::scratch_dir("placement", "none"), 1, 5, 64);
  const data::Dataset ds(dir);
  auto s = ds.get(0);
  const auto V = true_vertices(s);
  const auto F = test::procedural_hand_faces();
  s.estimate.T_cam_wrist = s.T_cam_wrist;
  s.estimate.T_cam_wrist(2, 3) += 0.05;
  for (auto& m : s.mask) m = m == 1 ? 0 : m;  // the hand hidden: no detection box
  const auto p = eval::estimated_wrist(s, ds.crop_size(), V, F);
  EXPECT_FALSE(p.icp.applied);
  EXPECT_FALSE(p.icp.reason.empty());
  EXPECT_EQ(p.T_wrist_depth, p.T_wrist_rgb);
  EXPECT_EQ(p.translation_error_icp, p.translation_error);
  s.depth.pop_back();
  EXPECT_NE(test::error_of([&] {
              eval::estimated_wrist(s, ds.crop_size(), V, F);
            }).find("no 64x64 depth crop"),
            std::string::npos);
  EXPECT_EQ(eval::parse_wrist("true", "--wrist"), eval::Wrist::True);
  EXPECT_EQ(eval::parse_wrist("estimated", "--wrist"), eval::Wrist::Estimated);
  const auto msg = test::error_of([] { eval::parse_wrist("camera", "--wrist"); });
  EXPECT_NE(msg.find("--wrist"), std::string::npos);
  EXPECT_NE(msg.find("'camera'"), std::string::npos);
  EXPECT_NE(msg.find("'estimated'"), std::string::npos);
}

// evaluate() with the estimated wrist: every generated grasp of every sample, taken from the
// true-wrist run of the same seed (its ranking cases), simulated again here at
// T_obj_W · T_cam_W⁻¹ · T_cam_W′ · g, gives the estimated-wrist run's per-sample counts; the
// recorded wrist errors are those of that placement; the labels did not move.
TEST(EstimatedWrist, EvaluationSimulatesGraspsThroughTheReconstructedWrist) {
  const data::Dataset ds(wilor_samples("eval", 23));
  auto m = bundled_model();
  auto e = simulated_eval(2, 16, 3);
  const auto F = test::procedural_hand_faces();
  const auto palm = hand::palm_vertices(hand::ProceduralHand());
  std::vector<eval::RankingCase> cases;
  auto at_true = e;
  at_true.on_ranking_case = [&](eval::RankingCase&& c) { cases.push_back(std::move(c)); };
  const auto a = eval::evaluate(m, ds, at_true, "true wrist", true);
  auto at_est = e;
  at_est.wrist = eval::Wrist::Estimated;
  const auto b = eval::evaluate(m, ds, at_est, "estimated wrist", true);
  ASSERT_EQ(a.samples.size(), b.samples.size());
  ASSERT_FALSE(cases.empty());
  int64_t moved = 0, palm_kept = 0;
  for (const auto& c : cases) {
    const auto s = ds.get(c.index);
    const auto it = std::find_if(b.samples.begin(), b.samples.end(),
                                 [&](const auto& x) { return x.index == c.index; });
    ASSERT_NE(it, b.samples.end());
    const auto& bs = it->sim;
    ASSERT_TRUE(bs.has_placement);
    const Eigen::Matrix4d E = s.T_cam_wrist.inverse() * s.estimate.T_cam_wrist;
    EXPECT_NEAR(bs.wrist_rotation_error,
                Eigen::AngleAxisd(Eigen::Matrix3d(E.topLeftCorner<3, 3>())).angle(), 1e-9);
    EXPECT_NEAR(bs.wrist_translation_error, (E.topRightCorner<3, 1>().norm()), 1e-9);
    labels::Primitive shape;
    shape.kind = static_cast<labels::Primitive::Kind>(static_cast<int>(s.object_shape[0]));
    shape.dims = {s.object_shape[1], s.object_shape[2], s.object_shape[3]};
    const sim::Simulator simulator(labels::default_gripper(), sim::SimObject::from_primitive(shape),
                                   e.sim);
    std::vector<Eigen::Isometry3d> poses;
    for (const auto& g : c.generated) poses.emplace_back(s.T_wrist_obj.inverse() * E * g);
    int64_t held = 0;
    for (const auto& r : simulator.run_all(poses)) held += r.outcome == sim::Outcome::Success;
    EXPECT_EQ(bs.generated.trials, static_cast<int64_t>(c.generated.size()));
    EXPECT_EQ(bs.generated.success, held) << "sample " << c.index;
    // The RGB-D ranking's trials: the grasps, the estimated hand and its contacts placed by
    // estimated_wrist's T_wrist_depth (checked against closed forms above), ranked again with
    // the depth crop, the top 10 run at their batch positions after the labels.
    Eigen::MatrixX3d hand(static_cast<Eigen::Index>(c.hand_vertices.size()), 3);
    for (Eigen::Index v = 0; v < hand.rows(); ++v)
      hand.row(v) = c.hand_vertices[static_cast<size_t>(v)].transpose();
    const render::RigidIcpOptions rigid;  // evaluate()'s default, as infer's
    const auto pl = eval::estimated_wrist(s, ds.crop_size(), hand, F, {}, &rigid,
                                          render::RigidVertices::HandThenPalm, &palm);
    EXPECT_NEAR(bs.wrist_translation_error_icp, pl.translation_error_icp, 1e-12);
    EXPECT_EQ(bs.rigid_applied, pl.rigid.applied);
    EXPECT_EQ(bs.palm_applied, pl.palm.applied);
    palm_kept += pl.palm.applied;
    PoseSet placed;
    for (const auto& g : c.generated) placed.push_back(pl.T_wrist_depth * g);
    std::vector<Eigen::Vector3d> placed_hand, contacts;
    for (size_t v = 0; v < c.hand_vertices.size(); ++v) {
      placed_hand.push_back((pl.T_wrist_depth * c.hand_vertices[v].homogeneous()).head<3>());
      if (c.contact_prob[v] >= e.rank.contact_threshold) contacts.push_back(placed_hand.back());
    }
    const auto ranking =
        eval::rank_grasps(placed, eval::grasp_density(c.generated), contacts,
                          eval::drop_hand_points(c.scene, placed_hand, e.rank.hand_clearance), true,
                          labels::default_gripper(), e.rank);
    const size_t top = std::min<size_t>(10, ranking.order.size());
    const auto first =
        static_cast<uint64_t>(c.generated.size()) + static_cast<uint64_t>(bs.labels.trials);
    int64_t held_depth = 0;
    for (size_t j = 0; j < top; ++j)
      held_depth += simulator
                        .run(Eigen::Isometry3d(s.T_wrist_obj.inverse() *
                                               placed[static_cast<size_t>(ranking.order[j])]),
                             first + j)
                        .outcome == sim::Outcome::Success;
    EXPECT_EQ(bs.top10_depth.trials, static_cast<int64_t>(top));
    EXPECT_EQ(bs.top10_depth.success, held_depth) << "sample " << c.index;
    const auto ia = std::find_if(a.samples.begin(), a.samples.end(),
                                 [&](const auto& x) { return x.index == c.index; });
    EXPECT_EQ(ia->sim.labels.success, bs.labels.success);
    EXPECT_EQ(ia->sim.labels.trials, bs.labels.trials);
    EXPECT_FALSE(ia->sim.has_placement);
    moved += E.topRightCorner<3, 1>().norm() > 1e-3;
  }
  EXPECT_GT(moved, 0) << "the estimates all sit at the true wrist: the test checks nothing";
  // per_sample.jsonl keeps the placement's fields.
  const auto back = eval::SampleMetrics::from_json(b.samples[0].to_json()).sim;
  EXPECT_TRUE(back.has_placement);
  EXPECT_EQ(back.wrist_rotation_error, b.samples[0].sim.wrist_rotation_error);
  EXPECT_EQ(back.wrist_translation_error_icp, b.samples[0].sim.wrist_translation_error_icp);
  EXPECT_EQ(back.icp_applied, b.samples[0].sim.icp_applied);
  EXPECT_EQ(back.wrist_translation_error, b.samples[0].sim.wrist_translation_error);
  EXPECT_EQ(back.wrist_rotation_error_icp, b.samples[0].sim.wrist_rotation_error_icp);
  EXPECT_EQ(back.rigid_applied, b.samples[0].sim.rigid_applied);
  EXPECT_EQ(back.palm_applied, b.samples[0].sim.palm_applied);
  // A record written before the rigid refinement (no rotation after the ICP): the Z-only ICP's.
  auto old = b.samples[0].to_json();
  old["sim"]["wrist"].erase("rotation_error_icp");
  old["sim"]["wrist"].erase("rigid_applied");
  old["sim"]["wrist"].erase("palm_applied");
  const auto before_rigid = eval::SampleMetrics::from_json(old).sim;
  EXPECT_EQ(before_rigid.wrist_rotation_error_icp, b.samples[0].sim.wrist_rotation_error);
  EXPECT_FALSE(before_rigid.rigid_applied);
  EXPECT_FALSE(before_rigid.palm_applied);
  // The summary's wrist block, only for the estimated placement.
  EXPECT_TRUE(a.summary()["sim"]["wrist"].is_null());
  EXPECT_EQ(b.summary()["sim"]["wrist"]["samples"].get<int64_t>(),
            static_cast<int64_t>(cases.size()));
  EXPECT_NEAR(b.summary()["sim"]["wrist"]["palm_applied"].get<double>(),  // a percentage
              100.0 * static_cast<double>(palm_kept) / static_cast<double>(cases.size()), 1e-9);
  // Its quarters by rotation error: ascending, every simulated sample in one, one each here.
  ASSERT_EQ(cases.size(), 4u) << "the quarters below assume 4 simulated samples";
  std::vector<double> rot;
  for (const auto& x : b.samples)
    rot.push_back(x.sim.wrist_rotation_error * 180 / 3.14159265358979323846);
  std::sort(rot.begin(), rot.end());
  const auto bins = b.summary()["sim_by_wrist_rotation"];
  ASSERT_EQ(bins.size(), 4u);
  for (size_t q = 0; q < 4; ++q) {
    EXPECT_NEAR(bins[q]["rotation_error_deg_min"].get<double>(), rot[q], 1e-9);
    EXPECT_NEAR(bins[q]["rotation_error_deg_max"].get<double>(), rot[q], 1e-9);
    EXPECT_EQ(bins[q]["sim"]["samples"].get<int64_t>(), 1);
  }
  EXPECT_FALSE(a.summary().contains("sim_by_wrist_rotation"));
  // The ranking sweep re-ranks at the true wrist.
  at_est.on_ranking_case = [](eval::RankingCase&&) {};
  EXPECT_NE(test::error_of([&] {
              eval::evaluate(m, ds, at_est, "sweep", true);
            }).find("cannot run with the estimated wrist"),
            std::string::npos);
}

// The placement's options reach it through evaluate(): with a depth camera's errors, the palm's
// vertices and no restarts, each sample's recorded wrist errors after the ICP are those of
// estimated_wrist() on the sample's depth crop noised by add_depth_noise with the sample's
// stream (a second path to the same numbers), and differ from the exact depth's somewhere.
TEST(EstimatedWrist, EvaluationAppliesTheDepthNoiseAndTheRigidOptions) {
  const data::Dataset ds(wilor_samples("eval-options", 29));
  auto m = bundled_model();
  auto e = simulated_eval(1, 8, 2);
  e.sim_ranked_only = false;
  std::vector<eval::RankingCase> cases;  // the estimated hands, from a true-wrist run
  auto at_true = e;
  at_true.on_ranking_case = [&](eval::RankingCase&& c) { cases.push_back(std::move(c)); };
  eval::evaluate(m, ds, at_true, "true wrist", true);
  ASSERT_FALSE(cases.empty());
  auto noisy = e;
  noisy.wrist = eval::Wrist::Estimated;
  noisy.depth_noise = render::depth_noise("tof");
  noisy.icp_rigid_vertices = render::RigidVertices::Palm;
  noisy.icp_rigid_options.restart_angle = 0;
  const auto r = eval::evaluate(m, ds, noisy, "noisy", true);
  const auto F = test::procedural_hand_faces();
  const hand::ProceduralHand hand_model;
  const auto palm = hand::palm_vertices(hand_model);
  int64_t differs = 0;
  for (const auto& c : cases) {
    const auto it = std::find_if(r.samples.begin(), r.samples.end(),
                                 [&](const auto& x) { return x.index == c.index; });
    ASSERT_NE(it, r.samples.end());
    Eigen::MatrixX3d hand(static_cast<Eigen::Index>(c.hand_vertices.size()), 3);
    for (Eigen::Index v = 0; v < hand.rows(); ++v)
      hand.row(v) = c.hand_vertices[static_cast<size_t>(v)].transpose();
    auto s = ds.get(c.index);
    const auto exact =
        eval::estimated_wrist(s, ds.crop_size(), hand, F, {}, &noisy.icp_rigid_options,
                              render::RigidVertices::Palm, &palm);
    auto rng = Rng::of(noisy.sampler.seed, stream::kDepthNoise, static_cast<uint64_t>(c.index));
    render::add_depth_noise(s.depth, ds.crop_size(), ds.crop_size(), noisy.depth_noise, rng);
    const auto pl = eval::estimated_wrist(s, ds.crop_size(), hand, F, {}, &noisy.icp_rigid_options,
                                          render::RigidVertices::Palm, &palm);
    EXPECT_NEAR(it->sim.wrist_translation_error_icp, pl.translation_error_icp, 1e-12);
    EXPECT_NEAR(it->sim.wrist_rotation_error_icp, pl.rotation_error_icp, 1e-12);
    EXPECT_EQ(it->sim.rigid_applied, pl.rigid.applied);
    if (pl.rigid.applied) {
      EXPECT_TRUE(pl.rigid.subset) << "sample " << c.index;
    }
    differs += std::abs(pl.translation_error_icp - exact.translation_error_icp) > 1e-6;
  }
  EXPECT_GT(differs, 0) << "the noise changed no sample's placement";
  // eval-wrist's study of the split with the same options registers the same noisy crops.
  eval::WristStudyOptions wo;
  wo.split = "all";
  wo.depth_noise = noisy.depth_noise;
  wo.seed = noisy.sampler.seed;
  wo.rigid = noisy.icp_rigid_options;
  wo.rigid_vertices = render::RigidVertices::Palm;
  const auto st = eval::study_wrist(ds, wo, true);
  ASSERT_EQ(st.samples.size(), r.samples.size());
  for (size_t k = 0; k < r.samples.size(); ++k) {
    EXPECT_EQ(st.samples[k].index, r.samples[k].index);
    EXPECT_NEAR(st.samples[k].rotation_error_icp, r.samples[k].sim.wrist_rotation_error_icp, 1e-12);
    EXPECT_NEAR(st.samples[k].translation_error_icp, r.samples[k].sim.wrist_translation_error_icp,
                1e-12);
    EXPECT_EQ(st.samples[k].rigid_applied, r.samples[k].sim.rigid_applied);
  }
}

// The study's summary and files, on records made up here: the medians (even and odd counts), the
// samples beyond each threshold and the kept runs' starts counted by hand; wrist.jsonl carries
// one line per record in degrees and millimetres; summary.json the same summary.
TEST(WristStudy, SummarisesAndWritesTheRecords) {
  eval::WristStudy st;
  st.options = {{"icp_rigid", true}};
  const double d = 3.14159265358979323846 / 180;
  const double after[] = {1, 3, 5, 7, 9, 12, 20};  // degrees
  for (int k = 0; k < 7; ++k) {
    eval::WristRecord r;
    r.index = k;
    r.rotation_error = (10 + k) * d;
    r.translation_error = 0.05;
    r.rotation_error_icp = after[k] * d;
    r.translation_error_icp = 0.001 * (k + 1);
    r.icp_applied = true;
    r.rigid_applied = k != 6;
    r.palm_applied = k % 2 == 0;  // 4 of 7
    r.start = k % 3;
    r.seconds = 0.01 * (k + 1);
    st.samples.push_back(r);
  }
  const auto sum = st.summary();
  EXPECT_EQ(sum["samples"], 7);
  EXPECT_NEAR(sum["median_rotation_error_deg"].get<double>(), 13, 1e-9);
  EXPECT_NEAR(sum["median_rotation_error_icp_deg"].get<double>(), 7, 1e-9);
  EXPECT_NEAR(sum["median_translation_error_icp_mm"].get<double>(), 4, 1e-9);
  EXPECT_NEAR(sum["median_ms"].get<double>(), 40, 1e-9);
  EXPECT_EQ(sum["samples_beyond_deg"]["4"], 5);
  EXPECT_EQ(sum["samples_beyond_deg"]["8"], 3);
  EXPECT_EQ(sum["samples_beyond_deg"]["15"], 1);
  EXPECT_NEAR(sum["rigid_applied"].get<double>(), 6.0 / 7, 1e-12);
  EXPECT_NEAR(sum["palm_applied"].get<double>(), 4.0 / 7, 1e-12);
  EXPECT_EQ(sum["starts"], nlohmann::json({{"0", 2}, {"1", 2}, {"2", 2}}));
  st.samples.pop_back();  // an even count: the mean of the middle two
  EXPECT_NEAR(st.summary()["median_rotation_error_icp_deg"].get<double>(), 6, 1e-9);
  const auto out = test::scratch_dir("placement", "wrist-study");
  eval::write_wrist_study(st, out);
  std::ifstream in(out + "/wrist.jsonl");
  std::string line;
  int lines = 0;
  while (std::getline(in, line)) {
    const auto j = nlohmann::json::parse(line);
    EXPECT_NEAR(j["rotation_error_icp_deg"].get<double>(), after[lines], 1e-9);
    EXPECT_NEAR(j["translation_error_icp_mm"].get<double>(), lines + 1.0, 1e-9);
    EXPECT_EQ(j["palm_applied"].get<bool>(), lines % 2 == 0);
    ++lines;
  }
  EXPECT_EQ(lines, 6);
  std::ifstream js(out + "/summary.json");
  EXPECT_EQ(nlohmann::json::parse(js)["summary"], st.summary());
  EXPECT_TRUE(std::filesystem::exists(out + "/wrist_cdf.png"));
  EXPECT_TRUE(std::filesystem::exists(out + "/report.md"));
}

}  // namespace
}  // namespace hgf
