// Simulated grasp execution on cases with known answers: closed-form holding limits (two
// Coulomb pads hold at most 2 μ F), geometric overlaps computed by hand from the gripper's
// dimensions, and determinism. The object frame is the world frame at t = 0.
#include <gtest/gtest.h>
#include <stb/stb_image.h>

#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "core/error.hpp"
#include "labels/gripper.hpp"
#include "labels/mesh.hpp"
#include "sim/filmstrip.hpp"
#include "sim/io.hpp"
#include "sim/options.hpp"
#include "sim/simulator.hpp"
#include "support/errors.hpp"
#include "support/scratch.hpp"

namespace hgf::sim {
namespace {

using Eigen::Isometry3d;
using Eigen::Vector3d;
using K = labels::Primitive::Kind;

labels::Primitive prim(K kind, Vector3d dims) {
  labels::Primitive p;
  p.kind = kind;
  p.dims = dims;
  return p;
}

// The thin box of these tests: 40 x 60 x 100 mm.
const labels::Primitive kBox = prim(K::Box, {0.04, 0.06, 0.10});

// A grasp closing along object x, approaching along object −y, TCP at `tcp`.
Isometry3d grasp_x_from_above(const Vector3d& tcp) {
  Isometry3d T = Isometry3d::Identity();
  const Vector3d x(1, 0, 0), z(0, -1, 0);
  T.linear().col(0) = x;
  T.linear().col(1) = z.cross(x);
  T.linear().col(2) = z;
  T.translation() = tcp;
  return T;
}

TrialResult run(const labels::Primitive& p, const Isometry3d& T, const SimOptions& o = {}) {
  const Simulator sim(labels::default_gripper(), SimObject::from_primitive(p), o);
  return sim.run(T);
}

TEST(Sim, BoxGraspedAcrossItsThinSideAtItsCentreHolds) {
  const auto r = run(kBox, grasp_x_from_above({0, 0, 0}));
  EXPECT_EQ(r.outcome, Outcome::Success) << outcome_name(r.outcome);
  // The pads stall on the 40 mm faces (MuJoCo's soft contacts let 100 N sink them in by about a
  // millimetre each).
  EXPECT_NEAR(r.width, 0.04, 3e-3);
  EXPECT_LT(r.width, 0.04);
  EXPECT_LT(r.final_offset, 0.005);
  EXPECT_EQ(r.penetration, 0);
  // The trial ran through every phase: close, settle, lift, shake (6 periods), hold.
  const SimOptions o;
  EXPECT_GT(r.time, o.settle_time + o.lift_time + 6 / o.shake_frequency + o.hold_time);
}

TEST(Sim, LightThinObjectsAreNotCrushedThrough) {
  // A 4.8 mm card pinched across its thickness and a 13 mm marble: mass-normalised soft contacts
  // at the default impedance let 100 N push the pads through such light objects; the scene's
  // impedance keeps the pads on their surfaces (within a millimetre each).
  Isometry3d across_z = Isometry3d::Identity();
  across_z.linear().col(0) = Vector3d(0, 0, 1);
  across_z.linear().col(2) = Vector3d(0, -1, 0);
  across_z.linear().col(1) = across_z.linear().col(2).cross(across_z.linear().col(0));
  across_z.translation() = Vector3d(0, 0.01, 0);
  const auto card = run(prim(K::Box, {0.05, 0.037, 0.0048}), across_z);
  EXPECT_EQ(card.outcome, Outcome::Success) << outcome_name(card.outcome);
  EXPECT_GT(card.width, 0.0048 - 2e-3);
  const auto marble = run(prim(K::Sphere, {0.013, 0, 0}), grasp_x_from_above({0, 0, 0}));
  EXPECT_EQ(marble.outcome, Outcome::Success) << outcome_name(marble.outcome);
  EXPECT_NEAR(marble.width, 0.026, 2e-3);
}

TEST(Sim, ZeroFrictionSlips) {
  SimOptions o;
  o.friction = 0;
  const auto r = run(kBox, grasp_x_from_above({0, 0, 0}), o);
  EXPECT_EQ(r.outcome, Outcome::Slipped) << outcome_name(r.outcome);
}

TEST(Sim, HoldingLimitIsTwoMuTimesTheGripForce) {
  // Two pads with Coulomb friction hold a weight up to 2 μ F: 200 N at μ = 1, F = 100 N, i.e.
  // 20.4 kg at rest; the lift's and shake's ~6.3 m/s² peaks lower that to ~12.5 kg. 3 kg and
  // 10 kg (161 N at the peaks) hold; 25 kg (245 N at rest) and 40 kg slip.
  SimOptions o;
  o.friction = 1.0;
  o.grip_force = 100;
  o.mass = 40;
  EXPECT_EQ(run(kBox, grasp_x_from_above({0, 0, 0}), o).outcome, Outcome::Slipped);
  o.mass = 25;
  EXPECT_EQ(run(kBox, grasp_x_from_above({0, 0, 0}), o).outcome, Outcome::Slipped);
  for (double kg : {3.0, 10.0}) {
    o.mass = kg;
    EXPECT_EQ(run(kBox, grasp_x_from_above({0, 0, 0}), o).outcome, Outcome::Success) << kg;
  }
}

TEST(Sim, FingersStartingInsideTheObjectCollide) {
  // Closing along the 100 mm side: the open pads' inner faces sit at ±42.5 mm, inside the box's
  // ±50 mm, so each finger (8 mm thick) overlaps the box by 7.5 mm along the closing axis.
  Isometry3d T = Isometry3d::Identity();
  T.linear().col(0) = Vector3d(0, 0, 1);   // closing along object z
  T.linear().col(2) = Vector3d(0, -1, 0);  // approaching along object −y
  T.linear().col(1) = T.linear().col(2).cross(T.linear().col(0));
  const auto r = run(kBox, T);
  EXPECT_EQ(r.outcome, Outcome::Collision);
  // MuJoCo's box-box depth is an estimate (here half the 7.5 mm overlap); it is well past the
  // tolerance either way. The sphere-box depth below is exact.
  EXPECT_GT(r.penetration, 0.003);
  EXPECT_LE(r.penetration, 0.0075 + 1e-6);
  EXPECT_EQ(r.time, 0);
}

TEST(Sim, SphereThroughThePalmCollidesByTheComputedOverlap) {
  // The palm's front face is at z = tip_depth − finger_length = −33 mm from the TCP; a sphere
  // of radius 35 mm centred at the TCP overlaps it by 2 mm.
  const auto g = labels::default_gripper();
  const double front = g.finger_tip_depth - g.finger_length;
  const auto r = run(prim(K::Sphere, {0.035, 0, 0}), grasp_x_from_above({0, 0, 0}));
  EXPECT_EQ(r.outcome, Outcome::Collision);
  EXPECT_NEAR(r.penetration, 0.035 + front, 2e-4);
}

TEST(Sim, GraspFiveCentimetresBeyondTheObjectMisses) {
  // The box's top face is at y = 30 mm; the fingertips reach 12 mm beyond the TCP: a TCP at
  // y = 30 + 50 + 12 mm leaves the fingertips 5 cm above the box.
  const auto r = run(kBox, grasp_x_from_above({0, 0.092, 0}));
  EXPECT_EQ(r.outcome, Outcome::Missed);
  EXPECT_NEAR(r.width, 0, 1e-3);  // closed on nothing
}

TEST(Sim, CylinderAcrossItsAxisHoldsAtItsDiameter) {
  const auto r = run(prim(K::Cylinder, {0.03, 0.16, 0}), grasp_x_from_above({0, 0, 0}));
  EXPECT_EQ(r.outcome, Outcome::Success) << outcome_name(r.outcome);
  EXPECT_NEAR(r.width, 0.06, 3e-3);
}

TEST(Sim, MeshObjectsAreCollidedWhereTheyAre) {
  // The box as a triangle mesh moved 3 cm along x: a grasp at its centre holds, one at the
  // origin has its left finger inside it.
  labels::TriMesh m = kBox.mesh();
  m.vertices.col(0).array() += 0.03;
  const SimObject obj = SimObject::from_mesh(m, "shifted box");
  EXPECT_TRUE(obj.uses_convex_hull());
  const Simulator sim(labels::default_gripper(), obj, SimOptions{});
  const auto held = sim.run(grasp_x_from_above({0.03, 0, 0}));
  EXPECT_EQ(held.outcome, Outcome::Success) << outcome_name(held.outcome);
  EXPECT_NEAR(held.width, 0.04, 3e-3);
  // Mass from the density: 0.04 · 0.06 · 0.1 m³ · 500 kg/m³ = 0.12 kg.
  EXPECT_NEAR(sim.object_mass(), 0.12, 1e-6);
  // At the origin the right pad (x ∈ [42.5, 50.5] mm) is inside the box (x ∈ [10, 50] mm).
  EXPECT_EQ(sim.run(grasp_x_from_above({0, 0, 0})).outcome, Outcome::Collision);
}

TEST(Sim, OpenScansAreCollidedByTheirHull) {
  // The box mesh without two of its triangles: not closed, still the same hull for MuJoCo.
  labels::TriMesh open = kBox.mesh();
  open.faces.conservativeResize(open.faces.rows() - 2, 3);
  EXPECT_TRUE(is_closed(kBox.mesh()));
  EXPECT_FALSE(is_closed(open));
  const Simulator sim(labels::default_gripper(), SimObject::from_mesh(open, "open box"), {});
  const Simulator closed(labels::default_gripper(), SimObject::from_mesh(kBox.mesh(), "box"), {});
  // Same hull, same physics: trial by trial (each trial its own shake order) the open scan
  // does what the closed mesh does, and a centred grasp of the box holds in nearly all of them
  // (a mesh hull meets the pads at fewer contact points than the analytic box, so one shake
  // order in ~20 slips).
  int held = 0;
  for (uint64_t trial = 0; trial < 8; ++trial) {
    const auto o = sim.run(grasp_x_from_above({0, 0, 0}), trial).outcome;
    EXPECT_EQ(o, closed.run(grasp_x_from_above({0, 0, 0}), trial).outcome) << trial;
    held += o == Outcome::Success;
  }
  EXPECT_GE(held, 6);
}

TEST(Sim, ConvexityTellsHullsFromShapes) {
  EXPECT_GT(convexity(kBox.mesh()), 0.99);
  EXPECT_GT(convexity(prim(K::Sphere, {0.03, 0, 0}).mesh()), 0.97);
  EXPECT_LT(convexity(prim(K::Torus, {0.05, 0.01, 0}).mesh()), 0.7);
}

TEST(Sim, ASeedGivesIdenticalOutcomesTwiceOnAnyThreadCount) {
  std::vector<Isometry3d> grasps;
  for (int k = 0; k < 6; ++k) {
    Isometry3d T = grasp_x_from_above({0.002 * k, 0.004 * k, -0.01 * k});
    T.linear() = Eigen::AngleAxisd(0.1 * k, Vector3d::UnitY()).toRotationMatrix() * T.linear();
    grasps.push_back(T);
  }
  SimOptions o;
  o.seed = 7;
  const Simulator sim(labels::default_gripper(), SimObject::from_primitive(kBox), o);
  const auto a = sim.run_all(grasps, 1), b = sim.run_all(grasps, 2);
  ASSERT_EQ(a.size(), grasps.size());
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].outcome, b[i].outcome) << i;
    EXPECT_EQ(a[i].time, b[i].time) << i;
    EXPECT_EQ(a[i].final_offset, b[i].final_offset) << i;
    EXPECT_EQ(a[i].width, b[i].width) << i;
    // Recording changes nothing.
    const auto rec = sim.run(grasps[i], i, true);
    EXPECT_EQ(rec.final_offset, a[i].final_offset) << i;
    EXPECT_FALSE(rec.frames.empty());
  }
}

TEST(Sim, BadInputsAreClearErrors) {
  auto err = [](const std::function<void()>& f) { return test::error_of(f); };
  EXPECT_NE(err([] {
              labels::primitive_from_json({{"type", "cone"}, {"radius", 0.1}}, "--primitive");
            }).find("unknown primitive 'cone'"),
            std::string::npos);
  EXPECT_NE(
      err([] {
        labels::primitive_from_json({{"type", "box"}, {"size", {0.1, -0.02, 0.1}}}, "--primitive");
      }).find("size[1]"),
      std::string::npos);
  EXPECT_NE(err([] {
              labels::primitive_from_json({{"type", "sphere"}}, "p");
            }).find("radius"),
            std::string::npos);
  EXPECT_NE(err([] {
              labels::primitive_from_json({{"type", "sphere"}, {"radius", 0.1}, {"h", 1}}, "p");
            }).find("'h'"),
            std::string::npos);
  // A non-rigid pose (a scaled rotation) is refused before any physics.
  Isometry3d T = grasp_x_from_above({0, 0, 0});
  T.linear() *= 1.1;
  const Simulator sim(labels::default_gripper(), SimObject::from_primitive(kBox), SimOptions{});
  EXPECT_NE(err([&] { sim.run(T); }).find("not a rigid transform"), std::string::npos);
  // Options: unknown keys and out-of-range values name the key.
  EXPECT_NE(err([] {
              sim_options_from_json({{"grip_forse", 50}}, "o.json");
            }).find("unknown field 'grip_forse'"),
            std::string::npos);
  EXPECT_NE(err([] {
              sim_options_from_json({{"grip_force", 500}}, "o.json");
            }).find("'grip_force'"),
            std::string::npos);
  EXPECT_NE(err([] {
              sim_options_from_json({{"seed", -1}}, "o.json");
            }).find("'seed'"),
            std::string::npos);
  // Degenerate objects never reach MuJoCo.
  labels::TriMesh flat = kBox.mesh();
  flat.vertices.col(2).setZero();
  EXPECT_NE(err([&] {
              Simulator(labels::default_gripper(), SimObject::from_mesh(flat, "flat"), {});
            }).find("flat"),
            std::string::npos);
  labels::TriMesh tiny = kBox.mesh();
  tiny.vertices *= 1e-200;
  EXPECT_NE(err([&] {
              Simulator(labels::default_gripper(), SimObject::from_mesh(tiny, "tiny"), {});
            }).find("extent"),
            std::string::npos);
  EXPECT_FALSE(err([] { SimObject::from_primitive(prim(K::Box, {0.1, -0.1, 0.1})); }).empty());
}

TEST(Sim, OptionsRoundTripThroughJson) {
  SimOptions o;
  o.grip_force = 60;
  o.seed = 3;
  const auto back = sim_options_from_json(to_json(o), "roundtrip");
  EXPECT_EQ(back.grip_force, 60);
  EXPECT_EQ(back.seed, 3u);
  EXPECT_EQ(to_json(back), to_json(o));
}

TEST(Sim, ResultsAndFilmstrip) {
  const SimObject obj = SimObject::from_primitive(kBox);
  const Simulator sim(labels::default_gripper(), obj, SimOptions{});
  std::vector<TrialResult> rs = {sim.run(grasp_x_from_above({0, 0, 0}), 0, true),
                                 sim.run(grasp_x_from_above({0, 0.092, 0}), 1, true)};
  const auto doc =
      results_json(obj, sim.object_mass(), 1.0, labels::default_gripper(), sim.options(), rs);
  EXPECT_EQ(doc["schema"], kResultsSchema);
  EXPECT_EQ(doc["summary"]["trials"], 2);
  EXPECT_EQ(doc["summary"]["success"], 1);
  EXPECT_EQ(doc["summary"]["missed"], 1);
  EXPECT_EQ(doc["summary"]["unstable"], 0);
  EXPECT_DOUBLE_EQ(doc["summary"]["success_rate"].get<double>(), 0.5);
  EXPECT_EQ(doc["trials"][1]["outcome"], "missed");
  EXPECT_EQ(doc["object"]["collision_model"], "exact primitive");
  const auto path = test::scratch_dir("sim", "film") + "/filmstrip.png";
  write_filmstrip(path, labels::default_gripper(), obj.mesh,
                  {{"grasp 0", rs[0]}, {"grasp 1", rs[1]}}, 100);
  int w = 0, h = 0, c = 0;
  unsigned char* px = stbi_load(path.c_str(), &w, &h, &c, 3);
  ASSERT_NE(px, nullptr);
  // 150 px of labels + one 100 px panel per recorded moment; one row of 100 + 18 px per trial.
  EXPECT_EQ(w, 150 + 100 * static_cast<int>(rs[0].frames.size()));
  EXPECT_EQ(h, 2 * 118);
  // Something was drawn in the first panel of the first row (not all background).
  int drawn = 0;
  for (int y = 18; y < 118; ++y)
    for (int x = 151; x < 250; ++x) drawn += px[3 * (y * w + x)] != 255;
  EXPECT_GT(drawn, 200);
  stbi_image_free(px);
}

}  // namespace
}  // namespace hgf::sim
