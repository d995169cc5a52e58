// Meshes, ray casting, the gripper and antipodal labels, checked against analytic geometry.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <numbers>

#include "core/error.hpp"
#include "labels/antipodal.hpp"
#include "labels/gripper.hpp"
#include "labels/mesh.hpp"
#include "labels/raycast.hpp"

namespace hgf::labels {
namespace {

constexpr double kPi = std::numbers::pi;

std::string tmp(const std::string& name) {
  const auto d =
      std::filesystem::temp_directory_path() / ("hgf_labels_" + std::to_string(::getpid()));
  std::filesystem::create_directories(d);
  return (d / name).string();
}

TEST(Mesh, PrimitiveVolumesAndNormalsAreAnalytic) {
  EXPECT_NEAR(make_box({0.1, 0.2, 0.3}).volume(), 0.006, 1e-15);
  const int N = 48;
  // A prism over the inscribed N-gon: (N/2) r² sin(2π/N) h.
  EXPECT_NEAR(make_cylinder(0.02, 0.1, N).volume(), N / 2.0 * 0.0004 * std::sin(2 * kPi / N) * 0.1,
              1e-12);
  const auto s = make_sphere(0.03);
  EXPECT_NEAR(s.volume(), 4.0 / 3 * kPi * 0.027e-3, 0.01 * 4.0 / 3 * kPi * 0.027e-3);
  for (Eigen::Index i = 0; i < s.vertices.rows(); ++i)
    EXPECT_LT((s.normals.row(i) - s.vertices.row(i) / 0.03).norm(), 1e-6);
  const auto t = make_torus(0.04, 0.01);
  EXPECT_NEAR(t.volume(), 2 * kPi * kPi * 0.04 * 1e-4, 0.02 * 2 * kPi * kPi * 0.04 * 1e-4);
  EXPECT_GT(make_capsule(0.01, 0.05).volume(), kPi * 1e-4 * 0.05);
}

TEST(Mesh, LoadsObjAndPlyWithScaleAndRejectsBadFiles) {
  const auto obj = tmp("tet.obj");
  std::ofstream(obj)
      << "v 0 0 0\nv 10 0 0\nv 0 10 0\nv 0 0 10\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";
  const auto m = load_mesh(obj, 0.001);  // millimetres
  EXPECT_EQ(m.faces.rows(), 4);
  EXPECT_NEAR(m.volume(), 1e-6 / 6, 1e-15);
  const auto ply = tmp("tet.ply");
  std::ofstream(ply)
      << "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty "
         "float z\nelement face 4\nproperty list uchar int vertex_indices\nend_header\n"
         "0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";
  EXPECT_NEAR(load_mesh(ply).volume(), 1.0 / 6, 1e-12);
  // The same tetrahedron as binary little-endian PLY with double coordinates, an extra vertex
  // property and a quad-free uchar/int face list.
  const auto bin = tmp("tet_bin.ply");
  {
    std::ofstream o(bin, std::ios::binary);
    o << "ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty double x\nproperty "
         "double y\n"
         "property double z\nproperty uchar red\nelement face 4\nproperty list uchar int "
         "vertex_indices\n"
         "end_header\n";
    const double P[4][3] = {{0, 0, 0}, {2, 0, 0}, {0, 2, 0}, {0, 0, 2}};
    for (const auto& v : P) {
      o.write(reinterpret_cast<const char*>(v), sizeof(v));
      o.put(static_cast<char>(200));
    }
    const int F[4][3] = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}};
    for (const auto& t : F) {
      o.put(3);
      o.write(reinterpret_cast<const char*>(t), sizeof(t));
    }
  }
  EXPECT_NEAR(load_mesh(bin).volume(), 8.0 / 6, 1e-12);
  std::filesystem::resize_file(bin, std::filesystem::file_size(bin) - 5);
  EXPECT_THROW(load_mesh(bin), Error);
  EXPECT_THROW(load_mesh(tmp("missing.obj")), Error);
  const auto bad = tmp("bad.obj");
  std::ofstream(bad) << "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n";
  EXPECT_THROW(load_mesh(bad), Error);
  const auto trunc = tmp("trunc.ply");
  std::ofstream(trunc)
      << "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty "
         "float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 "
         "0\n";
  try {
    load_mesh(trunc);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("trunc.ply"), std::string::npos) << e.what();
  }
  EXPECT_THROW(load_mesh(tmp("x.stl")), Error);
}

TEST(RayCaster, HitsInsideTestAndAllHits) {
  const RayCaster box(make_box({0.1, 0.2, 0.3}));
  const auto h = box.closest({-1, 0.01, 0.02}, {1, 0, 0});
  ASSERT_TRUE(h.has_value());
  EXPECT_NEAR(h->t, 0.95, 1e-6);
  EXPECT_NEAR(h->normal.x(), -1, 1e-12);
  EXPECT_EQ(box.all({-1, 0.01, 0.02}, {1, 0, 0}).size(), 2u);
  EXPECT_FALSE(box.closest({-1, 0.5, 0}, {1, 0, 0}).has_value());
  EXPECT_TRUE(box.inside({0.04, -0.09, 0.14}));
  EXPECT_FALSE(box.inside({0.06, 0, 0}));
  const RayCaster sph(make_sphere(0.05, 48, 96));
  const auto s = sph.closest({0, 0, -1}, {0, 0, 1});
  ASSERT_TRUE(s.has_value());
  EXPECT_NEAR(s->t, 0.95, 1e-4);
  EXPECT_TRUE(sph.inside({0.02, 0.02, 0.02}));
  EXPECT_FALSE(sph.inside({0.04, 0.04, 0.0}));
}

TEST(Gripper, PointsInsideTheBoxesFollowTheFrameDrawing) {
  const auto g = labels::default_gripper();
  const double w = 0.04, half = (w + g.collision_margin) / 2;
  const double zc = g.finger_tip_depth - g.finger_length / 2;  // finger box centre along z
  const std::vector<Eigen::Vector3d> pts = {
      {0, 0, 0},                                    // the TCP, between the pads: free
      {half + g.finger_thickness / 2, 0, zc},       // inside the +x finger
      {-half - g.finger_thickness / 2, 0.005, zc},  // inside the -x finger
      {half + g.finger_thickness / 2, 0.02, zc},    // beside it (finger width 22 mm)
      {0, 0, g.finger_tip_depth - g.finger_length - g.palm_size.z() / 2},  // palm centre
      {0, 0, g.finger_tip_depth + 0.001}};  // beyond the fingertips: free
  EXPECT_EQ(g.points_inside(w, pts), 3);
  EXPECT_EQ(g.points_inside(w, {pts[0]}), 0);
  EXPECT_EQ(g.points_inside(w, {pts[1]}), 1);
  // Opened wider, the finger moves away from that point.
  EXPECT_EQ(g.points_inside(w + 2 * g.finger_thickness + 0.01, {pts[1]}), 0);
  // Grown boxes: 2 mm beside the finger (y beyond finger_width / 2) or beyond the fingertips is
  // inside a box grown by 3 mm, not by 1 mm; the TCP stays free until the inner face reaches it.
  const Eigen::Vector3d beside(half + g.finger_thickness / 2, g.finger_width / 2 + 0.002, zc),
      beyond(half + g.finger_thickness / 2, 0, g.finger_tip_depth + 0.002);
  for (const auto& p : {beside, beyond}) {
    EXPECT_EQ(g.points_inside(w, {p}), 0);
    EXPECT_EQ(g.points_inside(w, {p}, 0.001), 0);
    EXPECT_EQ(g.points_inside(w, {p}, 0.003), 1);
  }
  EXPECT_EQ(g.points_inside(w, {pts[0]}, half - 0.001), 0);
  EXPECT_EQ(g.points_inside(w, {pts[0]}, half + 0.001), 2);  // both fingers' grown boxes
}

TEST(Gripper, JsonRoundTripAndErrors) {
  const auto ok = tmp("g.json");
  std::ofstream(ok) << R"({"name": "test", "max_opening": 0.08, "collision_margin": 0.004,
    "finger": {"thickness": 0.01, "width": 0.02, "length": 0.05, "tip_depth": 0.01},
    "palm": {"size": [0.1, 0.05, 0.04]}})";
  const auto g = load_gripper(ok);
  EXPECT_EQ(g.name, "test");
  EXPECT_DOUBLE_EQ(g.max_opening, 0.08);
  const auto boxes = g.boxes(0.05);
  ASSERT_EQ(boxes.size(), 3u);
  // Fingers sit outside ±(width + margin)/2 along the closing axis x.
  EXPECT_NEAR(boxes[1].pose.translation().x() - boxes[1].size.x() / 2, (0.05 + 0.004) / 2, 1e-15);
  auto expect_msg = [](const std::string& text, const std::string& frag) {
    const auto p = tmp("bad.json");
    std::ofstream(p) << text;
    try {
      load_gripper(p);
      FAIL() << text;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(frag), std::string::npos) << e.what();
    }
  };
  expect_msg(R"({"max_opening": 0.08})", "missing key 'finger'");
  expect_msg(
      R"({"max_opening": -1, "collision_margin": 0, "finger": {"thickness": 0.01, "width": 0.02,
    "length": 0.05, "tip_depth": 0.01}, "palm": {"size": [0.1, 0.05, 0.04]}})",
      "max_opening");
  expect_msg("{not json", "not valid JSON");
}

// Analytic inside tests of the primitives, independent of FCL and Embree.
bool inside_box(const Eigen::Vector3d& p, const Eigen::Vector3d& size) {
  return std::abs(p.x()) < size.x() / 2 && std::abs(p.y()) < size.y() / 2 &&
         std::abs(p.z()) < size.z() / 2;
}
// Inside the circle inscribed in the mesh's N-gon (so within the tessellated cylinder).
bool inside_cyl(const Eigen::Vector3d& p, double r, double h, int n) {
  return std::hypot(p.x(), p.y()) < r * std::cos(kPi / n) && std::abs(p.z()) < h / 2;
}

// Samples points on a 5x5x5 lattice inside every gripper box.
template <class Inside>
bool gripper_intersects(const Gripper& g, const Grasp& gr, Inside inside) {
  for (const auto& b : g.boxes(gr.width))
    for (int i = 0; i < 5; ++i)
      for (int j = 0; j < 5; ++j)
        for (int k = 0; k < 5; ++k) {
          const Eigen::Vector3d local((i / 4.0 - 0.5) * b.size.x(), (j / 4.0 - 0.5) * b.size.y(),
                                      (k / 4.0 - 0.5) * b.size.z());
          if (inside(gr.T_obj_grasp * (b.pose * local))) return true;
        }
  return false;
}

TEST(Antipodal, BoxGraspsAreAntipodalCollisionFreeAndDeterministic) {
  const Eigen::Vector3d size(0.05, 0.07, 0.12);
  const RayCaster caster(make_box(size));
  const Gripper g = default_gripper();
  AntipodalOptions o;
  o.num_points = 150;
  o.seed = 3;
  const auto res = sample_antipodal(caster, g, o);
  ASSERT_GT(res.grasps.size(), 20u);
  EXPECT_EQ(res.stats.accepted, static_cast<int64_t>(res.grasps.size()));
  EXPECT_LE(res.stats.antipodal, res.stats.pairs);
  EXPECT_LE(res.stats.accepted, res.stats.tried);
  const double cos_fc = std::cos(std::atan(o.friction));
  for (const auto& gr : res.grasps) {
    EXPECT_LT(gr.width, g.max_opening);
    // Box face normal at each contact: the axis where the point lies on the surface.
    for (size_t j = 0; j < 2; ++j) {
      const auto& p = gr.contacts[j];
      Eigen::Vector3d n = Eigen::Vector3d::Zero();
      int axis = 0;
      double best = 1e9;
      for (int a = 0; a < 3; ++a) {
        const double d = std::abs(std::abs(p[a]) - size[a] / 2);
        if (d < best) best = d, axis = a;
      }
      EXPECT_LT(best, 1e-6) << "contact not on the surface";
      n[axis] = p[axis] > 0 ? 1 : -1;
      const Eigen::Vector3d c = (gr.contacts[1] - gr.contacts[0]).normalized();
      EXPECT_GE((j == 0 ? -n : n).dot(c), cos_fc - 1e-9) << "outside the friction cone";
    }
    // Closing axis is the gripper's x; TCP between the contacts.
    EXPECT_LT(
        (gr.T_obj_grasp.linear().col(0) - (gr.contacts[1] - gr.contacts[0]).normalized()).norm(),
        1e-9);
    EXPECT_FALSE(
        gripper_intersects(g, gr, [&](const Eigen::Vector3d& p) { return inside_box(p, size); }));
  }
  const auto again = sample_antipodal(caster, g, o);
  ASSERT_EQ(again.grasps.size(), res.grasps.size());
  EXPECT_TRUE(again.grasps.back().T_obj_grasp.isApprox(res.grasps.back().T_obj_grasp, 0));
}

TEST(Antipodal, CylinderGraspsAreCollisionFree) {
  const double r = 0.02, h = 0.15;
  const RayCaster caster(make_cylinder(r, h, 64));
  const Gripper g = default_gripper();
  AntipodalOptions o;
  o.num_points = 150;
  const auto res = sample_antipodal(caster, g, o);
  ASSERT_GT(res.grasps.size(), 20u);
  for (const auto& gr : res.grasps) {
    EXPECT_LT(gr.width, g.max_opening);
    EXPECT_FALSE(gripper_intersects(
        g, gr, [&](const Eigen::Vector3d& p) { return inside_cyl(p, r, h, 64); }));
  }
}

TEST(Antipodal, SphereGraspsPassThroughTheCentre) {
  const double r = 0.03;
  const RayCaster caster(make_sphere(r, 32, 64));
  const Gripper g = default_gripper();
  for (double mu : {0.4, 0.02}) {
    AntipodalOptions o;
    o.num_points = 120;
    o.friction = mu;
    o.cone = mu < 0.1 ? 0.01 : o.cone;
    const auto res = sample_antipodal(caster, g, o);
    ASSERT_GT(res.grasps.size(), 5u) << "μ = " << mu;
    // The chord's midpoint is r·sin(angle to the normal) from the centre, and that angle is
    // inside the friction cone.
    for (const auto& gr : res.grasps)
      EXPECT_LE(gr.T_obj_grasp.translation().norm(), r * std::sin(std::atan(mu)) + 2e-4)
          << "μ = " << mu;
  }
}

TEST(ContactMatching, ExactlyTheExpectedGraspsSurvive) {
  // Hand vertices: a cluster of region 4 at x = 0, region 10 at x = 0.05, a non-contact vertex
  // of region 2 at x = 0.1 and a lone contact vertex of region 7 beside the region-4 cluster.
  Eigen::MatrixX3d V(7, 3);
  V << 0, 0, 0, 0.002, 0, 0, 0, 0.003, 0, 0.05, 0, 0, 0.051, 0.001, 0, 0.1, 0, 0, 0.004, 0.004, 0;
  const std::vector<bool> contact = {true, true, true, true, true, false, true};
  const std::vector<int> regions = {4, 4, 4, 10, 10, 2, 7};
  const Eigen::Vector3d a(0.001, 0, 0), b(0.05, 0, 0), far(0.1, 0, 0), none(0.3, 0, 0);
  const auto ab = match_contacts({a, b}, V, contact, regions, 0.015);
  EXPECT_TRUE(ab.accepted);
  EXPECT_EQ(ab.jaws[0].region, 4);  // 3 votes for 4 beat 1 for 7
  EXPECT_EQ(ab.jaws[0].votes, 3);
  EXPECT_EQ(ab.jaws[1].region, 10);
  EXPECT_FALSE(match_contacts({a, a}, V, contact, regions).accepted);  // same region twice
  EXPECT_FALSE(
      match_contacts({a, far}, V, contact, regions).accepted);  // only a non-contact vertex
  EXPECT_FALSE(match_contacts({a, none}, V, contact, regions).accepted);  // nothing near the jaw
  EXPECT_EQ(match_contacts({a, none}, V, contact, regions).jaws[1].region, -1);
  EXPECT_THROW(match_contacts({a, b}, V, {true}, regions), Error);
}

}  // namespace
}  // namespace hgf::labels
