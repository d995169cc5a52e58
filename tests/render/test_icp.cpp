// Z-only ICP on rendered synthetic frames: the hand's depth is shifted by up to ±10 cm along the
// ray to the hand centre and the correction must undo it (median error < 5 mm), also with the
// object's pixels in the hand's box (every frame within 1 cm); too little depth is refused with
// a reason.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "data/shard.hpp"
#include "data/synth.hpp"
#include "hand/hand_model.hpp"
#include "hand/procedural.hpp"
#include "render/icp.hpp"
#include "support/hand_faces.hpp"
#include "support/scratch.hpp"
#include "support/tiny_data.hpp"

namespace hgf {
namespace {

struct Frame {
  std::vector<Eigen::Vector3d> observed, model, normals;
  Eigen::Vector3d centre;
  Eigen::MatrixX3d V;  // the hand's vertices, camera frame
};

// The depth pixels labelled hand, back-projected through the full-image K at the crop's pixel
// centres (the renderer's convention), and the hand's camera-facing vertices.
Frame frame_of(const data::Sample& s, int S, const Eigen::MatrixX3i& F) {
  Frame f;
  const double step = s.crop_box[2] / S;
  for (int r = 0; r < S; ++r)
    for (int c = 0; c < S; ++c) {
      const size_t p = static_cast<size_t>(r * S + c);
      if (s.mask[p] != 1 || s.depth[p] <= 0) continue;
      const double u = s.crop_box[0] + (c + 0.5) * step, v = s.crop_box[1] + (r + 0.5) * step;
      const double z = s.depth[p];
      f.observed.emplace_back((u - s.K(0, 2)) / s.K(0, 0) * z, (v - s.K(1, 2)) / s.K(1, 1) * z, z);
    }
  Eigen::MatrixX3d V(778, 3);
  for (int i = 0; i < 778; ++i) {
    const Eigen::Vector4d x(s.hand_vertices[static_cast<size_t>(3 * i)],
                            s.hand_vertices[static_cast<size_t>(3 * i + 1)],
                            s.hand_vertices[static_cast<size_t>(3 * i + 2)], 1);
    V.row(i) = (s.T_cam_wrist * x).head<3>().transpose();
  }
  f.centre = V.colwise().mean().transpose();
  render::camera_facing(V, F, f.model, f.normals);
  f.V = V;
  return f;
}

TEST(ZIcp, UndoesDepthShiftsOnRenderedFrames) {
  const auto dir = test::write_rendered_frames(test::scratch_dir("render", "icp"), 8, 5, 128);
  const data::Dataset ds(dir);
  const auto F = test::procedural_hand_faces();
  for (bool plane : {false, true}) {
    std::vector<double> errors;
    for (int64_t i = 0; i < ds.size(); ++i) {
      const auto f = frame_of(ds.get(i), ds.crop_size(), F);
      const Eigen::Vector3d d = f.centre.normalized();
      for (double delta : {-0.10, -0.06, -0.02, 0.03, 0.07, 0.10}) {
        auto shifted = f.model;
        for (auto& x : shifted) x += delta * d;
        render::ZIcpOptions o;
        o.point_to_plane = plane;
        const auto r = render::z_only_icp(f.observed, shifted, f.normals, f.centre + delta * d, o);
        ASSERT_TRUE(r.applied) << r.reason;
        EXPECT_GT(r.inliers, 0);
        // Point-to-point minimises the trimmed RMS it reports, for fixed matches and again by
        // re-matching and re-trimming, so it never rises from its start; point-to-plane
        // minimises another objective and, from the consensus start (already within a grid
        // step), may end a little above it in this one.
        if (!plane) EXPECT_LE(r.residual, r.residual_before + 1e-12);
        errors.push_back(std::abs(r.shift + delta));
      }
    }
    std::sort(errors.begin(), errors.end());
    const double med = errors[errors.size() / 2];
    EXPECT_LT(med, 0.005) << (plane ? "point-to-plane" : "point-to-point") << ", worst "
                          << errors.back();
  }
}

// What infer gives the ICP: every depth pixel in the hand's box (no mask), the object's too. Where
// the object hides part of the hand, the hidden camera-facing vertices find object points in
// front of them and trimmed least squares alone can settle centimetres too near; the consensus
// search over shifts must bring every frame within 1 cm (brute force over 60 rendered frames,
// any start). Without it, the same frames show the failure the search exists for. The search
// on 3 threads gives the same answers as on one.
TEST(ZIcp, ObjectPixelsInTheBoxDoNotPullTheHandOffItsDepth) {
  const auto dir = test::write_rendered_frames(test::scratch_dir("render", "icp_box"), 60, 5, 160);
  const data::Dataset ds(dir);
  const auto F = test::procedural_hand_faces();
  const int S = ds.crop_size();
  double worst = 0, worst_without = 0;
  int restarted = 0;
  for (int64_t i = 0; i < ds.size(); ++i) {
    const auto s = ds.get(i);
    const auto f = frame_of(s, S, F);
    const Eigen::Vector3d d = f.centre.normalized();
    // The box of the hand's pixels, every pixel with depth inside it (as infer selects).
    int x0 = S, y0 = S, x1 = 0, y1 = 0;
    for (int v = 0; v < S; ++v)
      for (int u = 0; u < S; ++u)
        if (s.mask[static_cast<size_t>(v * S + u)] == 1)
          x0 = std::min(x0, u), y0 = std::min(y0, v), x1 = std::max(x1, u + 1),
          y1 = std::max(y1, v + 1);
    const double step = s.crop_box[2] / S;
    std::vector<Eigen::Vector3d> box;
    for (int v = y0; v < y1; ++v)
      for (int u = x0; u < x1; ++u) {
        const double z = s.depth[static_cast<size_t>(v * S + u)];
        if (!(z > 0)) continue;
        const double px = s.crop_box[0] + (u + 0.5) * step, py = s.crop_box[1] + (v + 0.5) * step;
        box.emplace_back((px - s.K(0, 2)) / s.K(0, 0) * z, (py - s.K(1, 2)) / s.K(1, 1) * z, z);
      }
    for (double delta : {-0.06, 0.0, 0.06}) {
      auto shifted = f.model;
      for (auto& x : shifted) x += delta * d;
      render::ZIcpOptions o;
      auto r = render::z_only_icp(box, shifted, f.normals, f.centre + delta * d, o);
      ASSERT_TRUE(r.applied) << r.reason;
      restarted += r.consensus_restarted;
      // The consensus search's votes on 3 threads: the same answer as on one.
      const auto t = render::z_only_icp(render::DepthPoints(box), shifted, f.normals,
                                        f.centre + delta * d, o, 3);
      EXPECT_EQ(t.shift, r.shift);
      EXPECT_EQ(t.consensus_votes, r.consensus_votes);
      EXPECT_EQ(t.consensus_restarted, r.consensus_restarted);
      worst = std::max(worst, std::abs(r.shift + delta));
      EXPECT_LT(std::abs(r.shift + delta), 0.01)
          << "frame " << i << ", start " << delta << " votes " << r.consensus_votes << " restarted "
          << r.consensus_restarted;
      o.consensus_range = 0;
      r = render::z_only_icp(box, shifted, f.normals, f.centre + delta * d, o);
      worst_without = std::max(worst_without, std::abs(r.shift + delta));
    }
  }
  EXPECT_GT(worst_without, 0.02) << "the frames no longer show the failure";
  EXPECT_GT(restarted, 0) << "no frame restarts from the consensus (the threads' case untested)";
  std::printf("worst depth error after the ICP: %.4f m (without the consensus search %.4f m)\n",
              worst, worst_without);
}

TEST(ZIcp, RefusesWithoutEnoughDepth) {
  std::vector<Eigen::Vector3d> model(100, Eigen::Vector3d(0, 0, 0.5)),
      few(5, Eigen::Vector3d(0, 0, 0.6));
  auto r = render::z_only_icp({}, model, {}, Eigen::Vector3d(0, 0, 1));
  EXPECT_FALSE(r.applied);
  EXPECT_NE(r.reason.find("too few points: 0 depth points"), std::string::npos) << r.reason;
  r = render::z_only_icp(few, model, {}, Eigen::Vector3d(0, 0, 1));
  EXPECT_FALSE(r.applied);
  // A plane 2 m behind the hand: the correction is refused as implausible.
  std::vector<Eigen::Vector3d> far;
  for (int k = 0; k < 100; ++k) far.emplace_back(0.001 * k, 0, 2.5);
  std::vector<Eigen::Vector3d> m2;
  for (int k = 0; k < 100; ++k) m2.emplace_back(0.001 * k, 0, 0.5);
  r = render::z_only_icp(far, m2, {}, Eigen::Vector3d(0, 0, 1));
  EXPECT_FALSE(r.applied);
  EXPECT_NE(r.reason.find("exceeds max_shift"), std::string::npos) << r.reason;
  // A clean 1-D case: the model is the observation shifted by 4 cm along z.
  for (auto& x : m2) x.z() = 2.46;
  r = render::z_only_icp(far, m2, {}, Eigen::Vector3d(0, 0, 1));
  ASSERT_TRUE(r.applied);
  EXPECT_NEAR(r.shift, 0.04, 1e-9);
  EXPECT_TRUE(r.converged);
}

// The k-d tree's nearest point is the brute-force nearest, on scattered points and queries.
TEST(ZIcp, DepthPointsFindTheNearestPoint) {
  std::vector<Eigen::Vector3d> pts;
  for (int k = 0; k < 500; ++k)
    pts.emplace_back(0.1 * std::sin(1.3 * k), 0.1 * std::cos(0.7 * k), 0.5 + 0.05 * std::sin(k));
  const render::DepthPoints cloud(pts);
  ASSERT_EQ(cloud.size(), pts.size());
  for (int q = 0; q < 200; ++q) {
    const Eigen::Vector3d x(0.12 * std::cos(2.1 * q), 0.12 * std::sin(0.9 * q),
                            0.5 + 0.01 * (q % 7));
    size_t best = 0;
    for (size_t i = 1; i < pts.size(); ++i)
      if ((pts[i] - x).squaredNorm() < (pts[best] - x).squaredNorm()) best = i;
    double d2 = -1;
    const auto i = cloud.nearest(x, d2);
    EXPECT_EQ(i, best) << q;
    EXPECT_NEAR(d2, (pts[best] - x).squaredNorm(), 1e-15) << q;
  }
  // No points: built without a tree, and refused before any query, also at min_points 0.
  render::ZIcpOptions o;
  o.min_points = 0;
  const std::vector<Eigen::Vector3d> model(10, Eigen::Vector3d(0, 0, 0.5));
  const auto r =
      render::z_only_icp(render::DepthPoints({}), model, {}, Eigen::Vector3d(0, 0, 1), o);
  EXPECT_FALSE(r.applied);
  EXPECT_NE(r.reason.find("0 depth points and 10 camera-facing hand vertices (need 1 each)"),
            std::string::npos)
      << r.reason;
}

// register_hand (one k-d tree for its three stages) against its stages run one by one on the
// point lists (a tree each), as its header states them: the Z-only ICP along the ray to the
// centroid, the whole hand's registration of the shifted vertices, then the palm's from there
// (one start, the palm's widths); T = palm.T · rigid.T · Translate(s d). On rendered hands
// turned by 12° and moved 2 cm along the ray, which it must also undo.
TEST(ZIcp, RegisterHandComposesItsStages) {
  const auto dir = test::write_rendered_frames(test::scratch_dir("render", "register"), 4, 9, 128);
  const data::Dataset ds(dir);
  const auto F = test::procedural_hand_faces();
  const auto palm = hand::palm_vertices(hand::ProceduralHand());
  int palm_applied = 0;
  for (int64_t n = 0; n < ds.size(); ++n) {
    const auto f = frame_of(ds.get(n), ds.crop_size(), F);
    Eigen::Matrix4d M = Eigen::Matrix4d::Identity();  // the estimate's error
    M.topLeftCorner<3, 3>() =
        Eigen::AngleAxisd(12 * 3.14159265358979323846 / 180, Eigen::Vector3d(1, 1, 0).normalized())
            .toRotationMatrix();
    M.topRightCorner<3, 1>() =
        f.centre - M.topLeftCorner<3, 3>() * f.centre + 0.02 * f.centre.normalized();
    Eigen::MatrixX3d V = f.V;
    for (Eigen::Index i = 0; i < V.rows(); ++i)
      V.row(i) = (M * Eigen::Vector4d(f.V(i, 0), f.V(i, 1), f.V(i, 2), 1)).head<3>().transpose();
    const render::ZIcpOptions zo;
    const render::RigidIcpOptions ro;
    const auto h = render::register_hand(V, F, f.observed, zo, &ro,
                                         render::RigidVertices::HandThenPalm, &palm);
    std::vector<Eigen::Vector3d> model, normals;
    std::vector<Eigen::Index> rows;
    render::camera_facing(V, F, model, normals, &rows);
    const auto z =
        render::z_only_icp(f.observed, model, normals, V.colwise().mean().transpose(), zo);
    ASSERT_TRUE(z.applied) << z.reason;
    EXPECT_EQ(h.icp.shift, z.shift);
    Eigen::Matrix4d S = Eigen::Matrix4d::Identity();
    S.topRightCorner<3, 1>() = z.shift * z.ray;
    for (auto& x : model) x = (S * x.homogeneous()).head<3>();
    const auto rigid = render::rigid_icp(f.observed, model, ro);
    ASSERT_TRUE(h.rigid_ran);
    ASSERT_TRUE(h.rigid.applied) << h.rigid.reason;
    EXPECT_EQ(h.rigid.T, rigid.T);
    EXPECT_EQ(h.rigid.votes, rigid.votes);
    std::vector<bool> use;
    for (const auto v : rows) use.push_back(palm[static_cast<size_t>(v)]);
    for (auto& x : model) x = (rigid.T * x.homogeneous()).head<3>();
    auto po = ro;
    po.restart_angle = 0;
    po.welsch_widths = ro.palm_widths;
    const auto p = render::rigid_icp(f.observed, model, po, &use);
    ASSERT_TRUE(h.palm_ran);
    palm_applied += h.palm.applied;
    EXPECT_EQ(h.palm.T, p.T);
    EXPECT_EQ(h.palm.votes, p.votes);  // also where refused (T the identity on both sides)
    EXPECT_EQ(h.palm.reason, p.reason);
    EXPECT_TRUE((h.T - p.T * rigid.T * S).cwiseAbs().maxCoeff() < 1e-12) << h.T;
    const Eigen::Matrix4d E = h.T * M;  // the identity where the error was undone
    EXPECT_LT(Eigen::AngleAxisd(Eigen::Matrix3d(E.topLeftCorner<3, 3>())).angle(),
              3 * 3.14159265358979323846 / 180)
        << n;
    EXPECT_LT(((E * f.centre.homogeneous()).head<3>() - f.centre).norm(), 0.005) << n;
  }
  // The palm's stage is refused where it brings no more palm vertices onto the depth (3 of
  // these 4 frames); on one it applies, so its composition is checked with a motion.
  EXPECT_GE(palm_applied, 1);
}

// The rigid refinement on rendered frames: the hand's camera-facing vertices rotated about
// their centroid by 5–20° (about axes across and along the view) and moved by up to 1 cm; the
// registration, by either solver, must bring them back, checked against the known motion: T
// composed with it is within 2° and 2 mm (at the centroid) of the identity in the median, within 5°
// / 1 cm everywhere.
TEST(RigidIcp, UndoesRotationsOfTheHandOnRenderedFrames) {
  const auto dir = test::write_rendered_frames(test::scratch_dir("render", "rigid"), 8, 5, 128);
  const data::Dataset ds(dir);
  const auto F = test::procedural_hand_faces();
  std::vector<double> angle[2], offset[2];  // per solver: Welsch, trimmed
  for (int64_t i = 0; i < ds.size(); ++i) {
    const auto f = frame_of(ds.get(i), ds.crop_size(), F);
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (const auto& m : f.model) c += m;
    c /= static_cast<double>(f.model.size());
    int k = 0;
    for (double deg : {5.0, 10.0, 20.0}) {
      for (const Eigen::Vector3d axis : {Eigen::Vector3d(1, 0, 0), Eigen::Vector3d(0, 1, 1)}) {
        const Eigen::Matrix3d R =
            Eigen::AngleAxisd(deg * 3.14159265358979323846 / 180, axis.normalized())
                .toRotationMatrix();
        const Eigen::Vector3d t = 0.01 * Eigen::Vector3d(std::sin(k), std::cos(k), 0.3);
        ++k;
        Eigen::Matrix4d M = Eigen::Matrix4d::Identity();  // the applied motion
        M.topLeftCorner<3, 3>() = R;
        M.topRightCorner<3, 1>() = c - R * c + t;
        std::vector<Eigen::Vector3d> moved;
        for (const auto& m : f.model) moved.push_back((M * m.homogeneous()).head<3>());
        for (const auto solver : {render::RigidSolver::Welsch, render::RigidSolver::Trimmed}) {
          render::RigidIcpOptions o;
          o.solver = solver;
          const auto r = render::rigid_icp(f.observed, moved, o);
          const std::string what = std::string(render::rigid_solver_name(solver)) + ", frame " +
                                   std::to_string(i) + ", " + std::to_string(deg) + "°";
          ASSERT_TRUE(r.applied) << r.reason << " (" << what << ")";
          EXPECT_EQ(r.solver, solver);
          EXPECT_GT(r.votes, r.votes_before) << what;
          EXPECT_LE(r.residual, r.residual_before) << what;
          const Eigen::Matrix4d E = r.T * M;  // the identity if the motion was undone
          const double a = Eigen::AngleAxisd(Eigen::Matrix3d(E.topLeftCorner<3, 3>())).angle();
          const double d = ((E * c.homogeneous()).head<3>() - c).norm();
          EXPECT_LT(a, 5 * 3.14159265358979323846 / 180) << what;
          EXPECT_LT(d, 0.01) << what;
          const int which = solver == render::RigidSolver::Welsch ? 0 : 1;
          angle[which].push_back(a);
          offset[which].push_back(d);
        }
      }
    }
  }
  for (int which = 0; which < 2; ++which) {
    auto& an = angle[which];
    auto& of = offset[which];
    std::sort(an.begin(), an.end());
    std::sort(of.begin(), of.end());
    const char* name = which == 0 ? "welsch" : "trimmed";
    EXPECT_LT(an[an.size() / 2], 2 * 3.14159265358979323846 / 180) << name;
    EXPECT_LT(of[of.size() / 2], 0.002) << name;
    std::printf(
        "rigid ICP (%s): median residual rotation %.2f°, centroid %.2f mm (worst %.2f°, %.2f mm)\n",
        name, an[an.size() / 2] * 180 / 3.14159265358979323846, 1e3 * of[of.size() / 2],
        an.back() * 180 / 3.14159265358979323846, 1e3 * of.back());
  }
}

// Refusals leave T the identity: too few points; a registration that does not bring more
// vertices onto the depth (already aligned); a correction beyond max_rotation.
TEST(RigidIcp, RefusesWithTheReasonAndLeavesTheHandWhereItWas) {
  std::vector<Eigen::Vector3d> model(100, Eigen::Vector3d(0, 0, 0.5));
  auto r = render::rigid_icp({}, model);
  EXPECT_FALSE(r.applied);
  EXPECT_NE(r.reason.find("too few points: 0 depth points"), std::string::npos) << r.reason;
  // A grid observed exactly where the model is: nothing to gain.
  std::vector<Eigen::Vector3d> grid;
  for (int u = 0; u < 12; ++u)
    for (int v = 0; v < 12; ++v) grid.emplace_back(0.01 * u, 0.01 * v, 0.5 + 0.002 * u * v);
  r = render::rigid_icp(grid, grid);
  EXPECT_FALSE(r.applied);
  EXPECT_NE(r.reason.find("does not bring more hand vertices"), std::string::npos) << r.reason;
  EXPECT_EQ(r.T, Eigen::Matrix4d::Identity());
  // The same grid tilted by 10°: undone, unless max_rotation forbids it.
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.17, Eigen::Vector3d(1, 0, 0)).toRotationMatrix();
  std::vector<Eigen::Vector3d> tilted;
  for (const auto& g : grid) tilted.push_back(R * (g - grid[66]) + grid[66]);
  r = render::rigid_icp(grid, tilted);
  ASSERT_TRUE(r.applied) << r.reason;
  EXPECT_NEAR(r.rotation, 0.17, 0.02);
  render::RigidIcpOptions o;
  o.max_rotation = 0.05;
  r = render::rigid_icp(grid, tilted, o);
  EXPECT_FALSE(r.applied);
  EXPECT_NE(r.reason.find("exceeds max_rotation"), std::string::npos) << r.reason;
  EXPECT_EQ(r.T, Eigen::Matrix4d::Identity());
  o = {};
  o.min_points = 1;  // fewer kept pairs than a rigid motion needs
  r = render::rigid_icp(grid, tilted, o);
  EXPECT_FALSE(r.applied);
  EXPECT_NE(r.reason.find("min_points >= 3"), std::string::npos) << r.reason;
}

// The `use` subset: a "palm" plate and a "finger" plate observed where they are; the model's
// palm moved by a rigid motion M and its finger by M and a further 25° turn about the finger's
// base (an articulation error). With the palm flagged the registration is exactly that of the
// palm's points passed alone (a second way to the same answer) and it is nearer M⁻¹ than the
// registration of every point, which the bent finger pulls; fewer flagged points than
// min_points register every point; flags of the wrong count are refused.
// A "palm" plate and a "finger" plate observed where they are; the model's palm moved by a
// rigid motion M and its finger by M and a further 25° turn about the finger's base (an
// articulation error, as the estimate's fingers have). palm[i]: point i is the palm's.
struct BentFinger {
  std::vector<Eigen::Vector3d> observed, model;
  std::vector<bool> palm;
  Eigen::Matrix4d M = Eigen::Matrix4d::Identity();
  Eigen::Vector3d c{0.035, 0.035, 0.52};
  // The registration's error against M⁻¹: rotation (rad) and the offset at c (m).
  std::pair<double, double> error(const render::RigidIcpReport& r) const {
    const Eigen::Matrix4d E = r.T * M;  // the identity where M was undone
    return {Eigen::AngleAxisd(Eigen::Matrix3d(E.topLeftCorner<3, 3>())).angle(),
            ((E * c.homogeneous()).head<3>() - c).norm()};
  }
};

BentFinger bent_finger() {
  BentFinger b;
  for (int u = 0; u < 14; ++u)
    for (int v = 0; v < 14; ++v) {
      const double x = 0.005 * u, y = 0.005 * v;
      b.observed.emplace_back(x, y, 0.5 + 20 * x * y);  // curved: the registration is determined
      b.palm.push_back(true);
    }
  for (int u = 0; u < 14; ++u)
    for (int v = 0; v < 10; ++v) {
      const double x = 0.07 + 0.005 * u, y = 0.005 * v;
      b.observed.emplace_back(x, y, 0.5 + 10 * x * x - 15 * y * y);
      b.palm.push_back(false);
    }
  const Eigen::Vector3d base(0.07, 0.02, 0.5);
  const Eigen::Matrix3d R =
      Eigen::AngleAxisd(0.15, Eigen::Vector3d(1, 2, 0).normalized()).toRotationMatrix();  // 8.6°
  b.M.topLeftCorner<3, 3>() = R;
  b.M.topRightCorner<3, 1>() = b.c - R * b.c + Eigen::Vector3d(0.004, -0.003, 0.002);
  const Eigen::Matrix3d bend = Eigen::AngleAxisd(0.44, Eigen::Vector3d(0, 1, 0)).toRotationMatrix();
  for (size_t i = 0; i < b.observed.size(); ++i) {
    Eigen::Vector3d x = b.observed[i];
    if (!b.palm[i]) x = bend * (x - base) + base;
    b.model.push_back((b.M * x.homogeneous()).head<3>());
  }
  return b;
}

// The `use` subset, on the bent finger with the trimmed solver: with the palm flagged the
// registration is exactly that of the palm's points passed alone (a second way to the same
// answer) and it is nearer M⁻¹ than the registration of every point, which the bent finger
// pulls; fewer flagged points than min_points register every point; flags of the wrong count
// are refused.
TEST(RigidIcp, RegistersTheFlaggedSubset) {
  const auto b = bent_finger();
  const auto& observed = b.observed;
  const auto& model = b.model;
  const auto& palm = b.palm;
  render::RigidIcpOptions o;
  o.solver = render::RigidSolver::Trimmed;
  auto error = [&](const render::RigidIcpReport& r) { return b.error(r); };
  const auto sub = render::rigid_icp(observed, model, o, &palm);
  ASSERT_TRUE(sub.applied) << sub.reason;
  EXPECT_TRUE(sub.subset);
  EXPECT_EQ(sub.model, 196);
  const auto [a_sub, d_sub] = error(sub);
  std::vector<Eigen::Vector3d> palm_only;
  for (size_t i = 0; i < model.size(); ++i)
    if (palm[i]) palm_only.push_back(model[i]);
  const auto alone = render::rigid_icp(observed, palm_only, o);
  ASSERT_TRUE(alone.applied) << alone.reason;
  EXPECT_FALSE(alone.subset);
  EXPECT_EQ(sub.T, alone.T);
  EXPECT_EQ(sub.votes, alone.votes);
  const auto all = render::rigid_icp(observed, model, o);
  EXPECT_FALSE(all.subset);
  EXPECT_EQ(all.model, static_cast<int64_t>(model.size()));
  const auto [a_all, d_all] = error(all);
  EXPECT_LT(a_sub, a_all);
  std::printf("palm subset: %.2f° / %.2f mm; every point: %.2f° / %.2f mm\n",
              a_sub * 180 / 3.14159265358979323846, 1e3 * d_sub,
              a_all * 180 / 3.14159265358979323846, 1e3 * d_all);
  // Too few flagged: every point, as without flags.
  std::vector<bool> few(model.size(), false);
  for (int i = 0; i < 10; ++i) few[static_cast<size_t>(i)] = true;
  const auto fallback = render::rigid_icp(observed, model, o, &few);
  EXPECT_FALSE(fallback.subset);
  EXPECT_EQ(fallback.model, all.model);
  EXPECT_EQ(fallback.T, all.T);
  few.pop_back();
  const auto wrong = render::rigid_icp(observed, model, o, &few);
  EXPECT_FALSE(wrong.applied);
  EXPECT_NE(wrong.reason.find("flags for"), std::string::npos) << wrong.reason;
}

// The Welsch solver ends at a minimum of what it minimises: the Welsch loss at its narrowest
// width ν, Σᵢ ν²(1 − exp(−dᵢ²/2ν²)) with dᵢ the distance of model point i to its nearest depth
// point, here by brute force over every depth point (not the solver's k-d tree). On the bent
// finger (no motion matches every point) and on a rendered hand turned by 10°, no small turn
// (±0.05° about each axis through the centroid) or shift (±0.05 mm along each) of the result
// lowers that loss by more than 1e-9 of it; the same perturbations of the trimmed solver's
// result do (it minimises another loss), which shows the check can fail.
TEST(RigidIcp, TheWelschSolutionIsAMinimumOfTheWelschLoss) {
  auto loss = [](const std::vector<Eigen::Vector3d>& observed,
                 const std::vector<Eigen::Vector3d>& model, const Eigen::Matrix4d& T, double nu) {
    double L = 0;
    for (const auto& m : model) {
      const Eigen::Vector3d x = (T * m.homogeneous()).head<3>();
      double d2 = std::numeric_limits<double>::infinity();
      for (const auto& q : observed) d2 = std::min(d2, (x - q).squaredNorm());
      L += nu * nu * (1 - std::exp(-d2 / (2 * nu * nu)));
    }
    return L;
  };
  // The largest drop of the loss over the 12 perturbations of T, relative to the loss at T.
  auto largest_drop = [&](const std::vector<Eigen::Vector3d>& observed,
                          const std::vector<Eigen::Vector3d>& model, const Eigen::Matrix4d& T,
                          double nu) {
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (const auto& m : model) c += (T * m.homogeneous()).head<3>();
    c /= static_cast<double>(model.size());
    const double L0 = loss(observed, model, T, nu);
    double drop = 0;
    for (int axis = 0; axis < 3; ++axis)
      for (const double sign : {1.0, -1.0}) {
        Eigen::Matrix4d P = Eigen::Matrix4d::Identity();
        const Eigen::Matrix3d R = Eigen::AngleAxisd(sign * 0.05 * 3.14159265358979323846 / 180,
                                                    Eigen::Vector3d::Unit(axis))
                                      .toRotationMatrix();
        P.topLeftCorner<3, 3>() = R;
        P.topRightCorner<3, 1>() = c - R * c;
        drop = std::max(drop, (L0 - loss(observed, model, P * T, nu)) / L0);
        P = Eigen::Matrix4d::Identity();
        P.topRightCorner<3, 1>() = sign * 5e-5 * Eigen::Vector3d::Unit(axis);
        drop = std::max(drop, (L0 - loss(observed, model, P * T, nu)) / L0);
      }
    return drop;
  };
  const auto b = bent_finger();
  const auto dir = test::write_rendered_frames(test::scratch_dir("render", "welsch"), 1, 5, 128);
  const data::Dataset ds(dir);
  const auto f = frame_of(ds.get(0), ds.crop_size(), test::procedural_hand_faces());
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (const auto& m : f.model) c += m;
  c /= static_cast<double>(f.model.size());
  const Eigen::Matrix3d R =
      Eigen::AngleAxisd(10 * 3.14159265358979323846 / 180, Eigen::Vector3d(1, 1, 0).normalized())
          .toRotationMatrix();
  std::vector<Eigen::Vector3d> turned;
  for (const auto& m : f.model) turned.push_back(R * (m - c) + c);
  render::RigidIcpOptions o;
  o.restart_angle = 0;
  const double nu = o.welsch_widths.back();
  int k = 0;
  for (const auto& [observed, model] :
       {std::pair{b.observed, b.model}, std::pair{f.observed, turned}}) {
    const std::string scene = k++ ? "rendered hand" : "bent finger";
    o.solver = render::RigidSolver::Welsch;
    const auto welsch = render::rigid_icp(observed, model, o);
    ASSERT_TRUE(welsch.applied) << welsch.reason << " (" << scene << ")";
    const double drop = largest_drop(observed, model, welsch.T, nu);
    EXPECT_LT(drop, 1e-9) << scene;
    o.solver = render::RigidSolver::Trimmed;
    const auto trimmed = render::rigid_icp(observed, model, o);
    ASSERT_TRUE(trimmed.applied) << trimmed.reason << " (" << scene << ")";
    const double drop_trimmed = largest_drop(observed, model, trimmed.T, nu);
    EXPECT_GT(drop_trimmed, 1e-6) << scene;
    std::printf(
        "%s: the Welsch loss (ν %.0f mm) drops by %.2g of itself around the Welsch "
        "solution, by %.2g around the trimmed one\n",
        scene.c_str(), 1e3 * nu, drop, drop_trimmed);
  }
}

// The solver's options: the Welsch widths must be positive, at least one, with iterations; the
// trimmed solver does not read them. Solver names parse both ways and refuse anything else.
TEST(RigidIcp, ChecksTheSolversOptionsAndNames) {
  const auto b = bent_finger();
  render::RigidIcpOptions o;
  o.restart_angle = 0;
  for (const auto& widths : {std::vector<double>{}, std::vector<double>{0.01, -0.001},
                             std::vector<double>{0.01, std::nan("")}}) {
    o.welsch_widths = widths;
    const auto r = render::rigid_icp(b.observed, b.model, o);
    EXPECT_FALSE(r.applied);
    EXPECT_NE(r.reason.find("welsch_widths > 0"), std::string::npos) << r.reason;
    EXPECT_EQ(r.T, Eigen::Matrix4d::Identity());
  }
  o.welsch_widths = {0.01};
  o.welsch_iterations = 0;
  EXPECT_NE(render::rigid_icp(b.observed, b.model, o).reason.find("welsch_iterations >= 1"),
            std::string::npos);
  o.solver = render::RigidSolver::Trimmed;
  o.welsch_widths.clear();
  EXPECT_TRUE(render::rigid_icp(b.observed, b.model, o).applied);
  for (const auto s : {render::RigidSolver::Welsch, render::RigidSolver::Trimmed})
    EXPECT_EQ(render::parse_rigid_solver(render::rigid_solver_name(s), "x"), s);
  try {
    render::parse_rigid_solver("gauss", "--icp-rigid-solver");
    ADD_FAILURE() << "accepted 'gauss'";
  } catch (const std::exception& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("--icp-rigid-solver"), std::string::npos) << m;
    EXPECT_NE(m.find("'gauss'"), std::string::npos) << m;
    EXPECT_NE(m.find("'welsch'"), std::string::npos) << m;
  }
}

// An L-shaped pair of curved plates (observed as they are) and the model turned by `turn` about
// `axis` through their centroid; M is that turn.
struct TurnedPlates {
  std::vector<Eigen::Vector3d> observed, model;
  Eigen::Matrix4d M = Eigen::Matrix4d::Identity();
};

TurnedPlates turned_plates(double turn, const Eigen::Vector3d& axis) {
  TurnedPlates t;
  for (int u = 0; u < 14; ++u)
    for (int v = 0; v < 14; ++v) {
      const double x = 0.005 * u, y = 0.005 * v;
      t.observed.emplace_back(x, y, 0.5 + 20 * x * y);
    }
  for (int u = 0; u < 14; ++u)
    for (int v = 0; v < 6; ++v) {
      const double x = 0.07 + 0.005 * u, y = 0.005 * v;
      t.observed.emplace_back(x, y, 0.5 + 10 * x * x - 15 * y * y);
    }
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (const auto& p : t.observed) c += p;
  c /= static_cast<double>(t.observed.size());
  const Eigen::Matrix3d R = Eigen::AngleAxisd(-turn, axis.normalized()).toRotationMatrix();
  t.M.topLeftCorner<3, 3>() = R;
  t.M.topRightCorner<3, 1>() = c - R * c;
  for (const auto& p : t.observed) t.model.push_back((t.M * p.homogeneous()).head<3>());
  return t;
}

// Restarts: an L-shaped pair of curved plates observed as they are, the model turned by 70°
// about the camera's z axis through its centroid. From the given pose trimmed ICP stops short of
// it (the test runs the trimmed solver); with restart_angle = 70° the +z restart starts at the
// truth and its run is kept (start 5, the motion undone), on any number of threads. The limits
// still apply to the kept run.
TEST(RigidIcp, RestartsReachATurnTheFirstRunCannot) {
  const double turn = 70 * 3.14159265358979323846 / 180;
  const auto t = turned_plates(turn, Eigen::Vector3d::UnitZ());
  const auto& observed = t.observed;
  const auto& model = t.model;
  const Eigen::Matrix4d& M = t.M;
  auto error = [&](const render::RigidIcpReport& r) {
    const Eigen::Matrix4d E = r.T * M;
    return Eigen::AngleAxisd(Eigen::Matrix3d(E.topLeftCorner<3, 3>())).angle();
  };
  render::RigidIcpOptions o;
  o.solver = render::RigidSolver::Trimmed;  // the restarts' job: the solver stops short
  o.max_rotation = 1.5;                     // allow the 70° correction
  o.restart_angle = 0;                      // one start
  const auto once = render::rigid_icp(observed, model, o);
  EXPECT_EQ(once.start, 0);
  const double once_error = once.applied ? error(once) : turn;
  EXPECT_GT(once_error, 5 * 3.14159265358979323846 / 180);
  o.restart_angle = turn;
  const auto restarted = render::rigid_icp(observed, model, o);
  ASSERT_TRUE(restarted.applied) << restarted.reason;
  EXPECT_EQ(restarted.start, 5);  // +z
  EXPECT_LT(error(restarted), 1e-6);
  EXPECT_EQ(restarted.votes, static_cast<int64_t>(model.size()));
  std::printf("70° turn: one start leaves %.1f°, restarts %.2g°\n",
              once_error * 180 / 3.14159265358979323846,
              error(restarted) * 180 / 3.14159265358979323846);
  // The runs on any number of threads: the same run kept, the same answer to the bit (each run
  // has its own buffers; the choice goes in the starts' order).
  for (const auto solver : {render::RigidSolver::Trimmed, render::RigidSolver::Welsch}) {
    auto p = o;
    p.solver = solver;
    p.threads = 1;
    const auto serial = render::rigid_icp(observed, model, p);
    for (const int threads : {0, 2, 5, 13}) {
      p.threads = threads;
      const auto q = render::rigid_icp(observed, model, p);
      const std::string what = std::string(render::rigid_solver_name(solver)) + ", " +
                               std::to_string(threads) + " threads";
      EXPECT_EQ(q.start, serial.start) << what;
      EXPECT_EQ(q.T, serial.T) << what;
      EXPECT_EQ(q.votes, serial.votes) << what;
      EXPECT_EQ(q.residual, serial.residual) << what;
      EXPECT_EQ(q.iterations, serial.iterations) << what;
    }
    if (solver == render::RigidSolver::Trimmed) EXPECT_EQ(serial.T, restarted.T);
  }
  auto negative = o;
  negative.threads = -1;
  EXPECT_NE(render::rigid_icp(observed, model, negative).reason.find("threads >= 0"),
            std::string::npos);
  o.max_rotation = 0.7;  // the default 40°: the restart's 70° run is out of bounds
  const auto bounded = render::rigid_icp(observed, model, o);
  EXPECT_NE(bounded.start, 5);
  o.restart_angle = -0.1;
  EXPECT_NE(render::rigid_icp(observed, model, o).reason.find("restart_angle in [0, pi]"),
            std::string::npos);
}

// The restarts' axes: 3, 7 or 13 unit axes, none parallel to another (so the 2n turns differ),
// the camera's first; other counts are errors. A 70° turn about the cube's diagonal (1, 1, 1)
// is reached by the 7-axis restarts' +diagonal start (start 2·3 + 1 = 7: the motion undone);
// with the trimmed solver the camera-axis restarts leave it more than 5° off (the Welsch
// solver's wide first kernel reaches it from those too, so the test runs the trimmed one).
TEST(RigidIcp, RestartAxesReachATurnAboutADiagonal) {
  for (const int n : {3, 7, 13}) {
    const auto axes = render::restart_axes(n);
    ASSERT_EQ(static_cast<int>(axes.size()), n);
    EXPECT_EQ(axes[0], Eigen::Vector3d::UnitX());
    EXPECT_EQ(axes[2], Eigen::Vector3d::UnitZ());
    for (size_t a = 0; a < axes.size(); ++a) {
      EXPECT_NEAR(axes[a].norm(), 1.0, 1e-12);
      for (size_t b = 0; b < a; ++b) EXPECT_LT(std::abs(axes[a].dot(axes[b])), 1 - 1e-6);
    }
  }
  EXPECT_THROW(render::restart_axes(6), std::exception);
  const double turn = 70 * 3.14159265358979323846 / 180;
  const auto t = turned_plates(turn, Eigen::Vector3d(1, 1, 1));
  const auto& observed = t.observed;
  const auto& model = t.model;
  const Eigen::Matrix4d& M = t.M;
  render::RigidIcpOptions o;
  o.solver = render::RigidSolver::Trimmed;  // the Welsch kernel's wide basin reaches it anyway
  o.max_rotation = 1.5;
  o.restart_angle = turn;
  o.restart_axes = 7;
  const auto seven = render::rigid_icp(observed, model, o);
  ASSERT_TRUE(seven.applied) << seven.reason;
  EXPECT_EQ(seven.start, 7);
  const Eigen::Matrix4d E = seven.T * M;
  EXPECT_LT(Eigen::AngleAxisd(Eigen::Matrix3d(E.topLeftCorner<3, 3>())).angle(), 1e-6);
  o.restart_axes = 3;  // the camera's axes: no start near the diagonal turn
  const auto three = render::rigid_icp(observed, model, o);
  const Eigen::Matrix4d E3 = three.T * M;
  const double three_error =
      three.applied ? Eigen::AngleAxisd(Eigen::Matrix3d(E3.topLeftCorner<3, 3>())).angle() : turn;
  EXPECT_GT(three_error, 5 * 3.14159265358979323846 / 180);
  std::printf("70° about (1, 1, 1): 3 axes leave %.1f°, 7 axes %.2g°\n",
              three_error * 180 / 3.14159265358979323846,
              Eigen::AngleAxisd(Eigen::Matrix3d(E.topLeftCorner<3, 3>())).angle() * 180 /
                  3.14159265358979323846);
  o.restart_axes = 5;
  EXPECT_NE(render::rigid_icp(observed, model, o).reason.find("restart_axes 3, 7 or 13"),
            std::string::npos);
}

}  // namespace
}  // namespace hgf
