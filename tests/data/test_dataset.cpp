// Analytic primitives, the camera/crop rule, ray-cast rendering and dataset shards, each against
// an independent derivation: brute-force surface distances, closed-form ray-plane and ray-sphere
// depths, hand-computed crops, and field-by-field equality for round trips.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>

#include "core/error.hpp"
#include "core/progress.hpp"
#include "data/sample_checks.hpp"
#include "data/scene_render.hpp"
#include "data/shard.hpp"
#include "labels/primitive.hpp"
#include "labels/raycast.hpp"
#include "render/camera.hpp"
#include "render/image_io.hpp"
#include "render/plot.hpp"
#include "support/scratch.hpp"

namespace hgf::data {
namespace {

namespace sfs = std::filesystem;
using Eigen::Vector3d;
using labels::Primitive;

std::string tmpdir(const std::string& name) {
  return test::scratch_dir("ds", name);
}

// Area-weighted points on the mesh surface (independent of the SDF code).
std::vector<Vector3d> surface_points(const labels::TriMesh& m, int n, std::mt19937_64& rng) {
  std::vector<double> cum;
  double tot = 0;
  for (Eigen::Index f = 0; f < m.faces.rows(); ++f) {
    const Vector3d a = m.vertices.row(m.faces(f, 0)), b = m.vertices.row(m.faces(f, 1)),
                   c = m.vertices.row(m.faces(f, 2));
    tot += 0.5 * (b - a).cross(c - a).norm();
    cum.push_back(tot);
  }
  std::uniform_real_distribution<double> U(0, 1);
  std::vector<Vector3d> pts;
  for (int i = 0; i < n; ++i) {
    const auto f = static_cast<Eigen::Index>(
        std::lower_bound(cum.begin(), cum.end(), U(rng) * tot) - cum.begin());
    double u = U(rng), v = U(rng);
    if (u + v > 1) u = 1 - u, v = 1 - v;
    const Vector3d a = m.vertices.row(m.faces(f, 0)), b = m.vertices.row(m.faces(f, 1)),
                   c = m.vertices.row(m.faces(f, 2));
    pts.push_back(a + u * (b - a) + v * (c - a));
  }
  return pts;
}

TEST(Primitive, SdfMatchesBruteForceDistanceAndInsideTest) {
  const std::vector<Primitive> prims = {{Primitive::Kind::Box, {0.06, 0.03, 0.02}},
                                        {Primitive::Kind::Cylinder, {0.02, 0.08, 0}},
                                        {Primitive::Kind::Sphere, {0.03, 0, 0}},
                                        {Primitive::Kind::Capsule, {0.01, 0.05, 0}},
                                        {Primitive::Kind::Torus, {0.03, 0.008, 0}}};
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<double> U(-1, 1);
  for (const auto& p : prims) {
    SCOPED_TRACE(p.describe());
    const auto mesh = p.mesh();
    const labels::RayCaster caster(mesh);
    const auto surf = surface_points(mesh, 40000, rng);
    const double R = p.bounding_radius() + 0.01;
    for (int i = 0; i < 150; ++i) {
      const Vector3d x(R * U(rng), R * U(rng), R * U(rng));
      const double d = p.sdf(x);
      double best = 1e9;
      for (const auto& s : surf) best = std::min(best, (s - x).norm());
      EXPECT_NEAR(std::abs(d), best, 1.0e-3) << "at " << x.transpose();
      if (std::abs(d) > 1e-3) {
        EXPECT_EQ(d < 0, caster.inside(x)) << "at " << x.transpose();
      }
    }
    EXPECT_GT(p.sdf(Vector3d(R, R, R)), 0);
  }
}

TEST(Camera, WilorCropAndCropIntrinsicsByHand) {
  const auto c = render::wilor_crop(Eigen::Vector4d(10, 20, 50, 40), 2.0);
  EXPECT_DOUBLE_EQ(c.side, 80);  // 2 x max(40, 20)
  EXPECT_DOUBLE_EQ(c.x0, -10);   // centre (30, 30) - 40
  EXPECT_DOUBLE_EQ(c.y0, -10);
  render::Intrinsics cam{610, 600, 321, 239, 640, 480};
  const auto ci = render::crop_intrinsics(cam, c, 224);
  for (const Vector3d& x : {Vector3d(0.01, -0.02, 0.5), Vector3d(-0.1, 0.05, 0.8)}) {
    const auto uv = cam.project(x), uvc = ci.project(x);
    EXPECT_NEAR(uvc.x(), (uv.x() - c.x0) * 224 / 80, 1e-9);
    EXPECT_NEAR(uvc.y(), (uv.y() - c.y0) * 224 / 80, 1e-9);
  }
  EXPECT_THROW(render::wilor_crop(Eigen::Vector4d(5, 0, 1, 1)), Error);
  EXPECT_THROW(render::bounding_box(cam, {Vector3d(0, 0, -1)}), Error);
}

SceneObject solid(labels::TriMesh m, const Eigen::Isometry3d& T, uint8_t label) {
  return {std::move(m), T, label, [](const Vector3d&) { return Vector3d(0.5, 0.5, 0.5); }};
}

TEST(Render, DepthOfAPlaneAndASphereMatchTheClosedForm) {
  const render::Intrinsics cam{500, 500, 160, 120, 320, 240};
  // A crop hanging over the top-left image corner: those pixels must stay empty.
  const render::CropBox crop{-40, -30, 200};
  const int S = 64;
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Vector3d(0, 0, 0.5);
  auto img = render_crop({solid(labels::make_box({2, 2, 0.01}), T, 2)}, cam, crop, S, {});
  int inside = 0;
  for (int r = 0; r < S; ++r)
    for (int c = 0; c < S; ++c) {
      const size_t p = static_cast<size_t>(r * S + c);
      const double u = crop.x0 + (c + 0.5) * crop.side / S, v = crop.y0 + (r + 0.5) * crop.side / S;
      if (u < 0 || v < 0) {
        EXPECT_EQ(img.depth[p], 0.f);
        EXPECT_EQ(img.mask[p], 0);
        EXPECT_EQ(img.rgb[3 * p], 0);
        continue;
      }
      ++inside;
      EXPECT_NEAR(img.depth[p], 0.495, 1e-6);  // the front face z = 0.5 - 0.005
      EXPECT_EQ(img.mask[p], 2);
    }
  EXPECT_GT(inside, S * S / 2);

  // Sphere of radius r at c: t = d.c - sqrt((d.c)^2 - |c|^2 + r^2) along the unit ray d.
  const double r = 0.05;
  const Vector3d ctr(0.01, -0.005, 0.4);
  T.translation() = ctr;
  const render::CropBox crop2{60, 40, 200};
  img = render_crop({solid(labels::make_sphere(r, 48, 96), T, 1)}, cam, crop2, S, {});
  int checked = 0, edge_mismatch = 0;
  for (int row = 0; row < S; ++row)
    for (int col = 0; col < S; ++col) {
      const size_t p = static_cast<size_t>(row * S + col);
      const double u = crop2.x0 + (col + 0.5) * crop2.side / S,
                   v = crop2.y0 + (row + 0.5) * crop2.side / S;
      const Vector3d d = cam.ray(u, v).normalized();
      const double b = d.dot(ctr), disc = b * b - ctr.squaredNorm() + r * r;
      EXPECT_EQ(img.mask[p] != 0, img.depth[p] > 0);
      if (disc > 0.25 * r * r) {  // away from the silhouette, where facets meet the ray steeply
        if (img.depth[p] == 0) {
          ++edge_mismatch;
          continue;
        }
        const double z = (b - std::sqrt(disc)) * d.z();
        EXPECT_NEAR(img.depth[p], z, 5e-4);
        ++checked;
      } else if (disc > 1e-5) {
        if (img.depth[p] == 0) ++edge_mismatch;
      } else if (disc < -1e-5) {
        EXPECT_EQ(img.depth[p], 0.f);
      }
    }
  EXPECT_GT(checked, 200);
  EXPECT_LE(edge_mismatch, checked / 50);
}

Sample random_sample(int64_t idx, int S, int grasps, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> U(-1, 1);
  Sample s;
  s.index = idx;
  s.split = static_cast<SplitTag>(idx % 3);
  s.class_id = 1 + static_cast<int>(idx % 33);
  s.object_family = static_cast<int>(idx);
  s.object_instance = static_cast<int>(100 + idx);
  s.mirrored = idx % 2 == 1;
  for (auto& v : s.hand_pose) v = U(rng);
  for (auto& v : s.hand_shape) v = U(rng);
  s.T_cam_wrist = Eigen::Matrix4d::Random();
  s.T_wrist_obj = Eigen::Matrix4d::Random();
  for (int i = 0; i < 778 * 3; ++i) s.hand_vertices.push_back(static_cast<float>(U(rng)));
  for (int i = 0; i < 778; ++i) s.contact.push_back(static_cast<float>(0.5 + 0.5 * U(rng)));
  s.penetration = {0.001f, 0.01f};
  for (int g = 0; g < grasps; ++g) {
    s.T_wrist_grasp.push_back(Eigen::Matrix4d::Random());
    s.grasp_width.push_back(0.04 + 0.01 * U(rng));
    s.grasp_regions.push_back({g % 17, (g + 3) % 17});
  }
  s.K = Eigen::Matrix3d::Random();
  s.image_size = {640, 480};
  s.crop_box = {U(rng), U(rng), 100 + U(rng)};
  for (int i = 0; i < S * S * 3; ++i) s.rgb.push_back(static_cast<uint8_t>(rng() & 0xff));
  for (int i = 0; i < S * S; ++i) s.depth.push_back(static_cast<float>(U(rng)));
  for (int i = 0; i < S * S; ++i) s.mask.push_back(static_cast<uint8_t>(rng() % 3));
  return s;
}

TEST(Shard, WriteReadRoundTripIsBitExact) {
  const auto dir = tmpdir("roundtrip");
  std::mt19937_64 rng(9);
  std::vector<Sample> samples;
  for (int i = 0; i < 4; ++i) samples.push_back(random_sample(i, 24, i == 2 ? 0 : 3 + i, rng));
  const auto path = dir + "/a.h5";
  write_shard(path, samples, {"synth", 24, "{\"k\":1}"});
  const ShardReader r(path);
  ASSERT_EQ(r.size(), 4);
  EXPECT_EQ(r.info().crop_size, 24);
  EXPECT_EQ(r.info().options_json, "{\"k\":1}");
  for (int i = 3; i >= 0; --i) expect_same_sample(r.read(i), samples[static_cast<size_t>(i)]);
  EXPECT_THROW(r.read(4), Error);
  // Split filter across shards, in manifest-free mode (every *.h5 sorted).
  write_shard(dir + "/b.h5", {samples[0]}, {"synth", 24, "{}"});
  EXPECT_EQ(Dataset(dir, "train").size(), 3);  // index 0 (in both files) and 3
  EXPECT_EQ(Dataset(dir, "val").size(), 1);
  EXPECT_EQ(Dataset(dir, "all").size(), 5);
  expect_same_sample(Dataset(dir, "val").get(0), samples[1]);
  EXPECT_THROW(Dataset(dir, "holdout"), Error);
}

TEST(Shard, TruncatedOrForeignFilesGiveClearErrors) {
  const auto dir = tmpdir("bad");
  std::mt19937_64 rng(2);
  const auto path = dir + "/good.h5";
  write_shard(path, {random_sample(0, 16, 2, rng)}, {"synth", 16, "{}"});
  std::ifstream in(path, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  for (size_t keep : {bytes.size() / 2, size_t{600}, size_t{7}, size_t{0}}) {
    const auto bad = dir + "/trunc.h5";
    std::ofstream(bad, std::ios::binary) << bytes.substr(0, keep);
    try {
      ShardReader r(bad);
      for (int64_t i = 0; i < r.size(); ++i) r.read(i);
      ADD_FAILURE() << "a shard truncated to " << keep << " bytes was accepted";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("trunc.h5"), std::string::npos) << e.what();
    }
  }
  std::ofstream(dir + "/text.h5") << "not hdf5";
  EXPECT_THROW(ShardReader(dir + "/text.h5"), Error);
  EXPECT_THROW(ShardReader(dir + "/missing.h5"), Error);
  // A sample that violates the schema is refused before anything is written.
  auto s = random_sample(1, 16, 1, rng);
  s.contact.pop_back();
  EXPECT_THROW(write_shard(dir + "/never.h5", {s}, {"synth", 16, "{}"}), Error);
  EXPECT_FALSE(sfs::exists(dir + "/never.h5"));
  // Unwritable destination: error naming it, nothing left behind.
  EXPECT_THROW(
      write_shard("/nonexistent-dir/x.h5", {random_sample(2, 16, 1, rng)}, {"synth", 16, "{}"}),
      Error);
}

TEST(Plot, LinePlotWritesAPngOfTheRequestedSize) {
  const auto dir = tmpdir("plot");
  render::Series a{"a", {0, 1, 2, 3}, {1.0, 0.5, 0.25, 0.125}}, b{"b", {0, 3}, {0.3, std::nan("")}};
  render::line_plot(dir + "/p.png", {a, b}, {"t", "x", "y", true, 320, 200});
  const auto img = render::load_rgb(dir + "/p.png");
  EXPECT_EQ(img.width, 320);
  EXPECT_EQ(img.height, 200);
  // Something besides white was drawn.
  EXPECT_TRUE(std::any_of(img.rgb.begin(), img.rgb.end(), [](uint8_t v) { return v < 128; }));
  render::line_plot(dir + "/empty.png", {}, {});
  EXPECT_TRUE(sfs::exists(dir + "/empty.png"));
  EXPECT_THROW(render::line_plot(dir + "/bad.png", {{"c", {0, 1}, {1}}}, {}), Error);
  EXPECT_THROW(render::line_plot("/nonexistent-dir/p.png", {a}, {}), Error);
}

TEST(Progress, DurationsAreHumanReadable) {
  EXPECT_EQ(format_duration(12.4), "12s");
  EXPECT_EQ(format_duration(187), "3m07s");
  EXPECT_EQ(format_duration(3720), "1h02m");
  EXPECT_EQ(format_duration(-1), "?");
}

}  // namespace
}  // namespace hgf::data
