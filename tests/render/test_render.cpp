// render/: the WiLoR crop rule and crop intrinsics against hand-computed numbers, ray-cast
// scene rendering against closed-form ray-plane and ray-sphere depths, and the line plot's file.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "core/error.hpp"
#include "labels/primitive.hpp"
#include "render/camera.hpp"
#include "render/image_io.hpp"
#include "render/plot.hpp"
#include "render/scene_render.hpp"
#include "support/scratch.hpp"

namespace hgf::render {
namespace {

namespace sfs = std::filesystem;
using Eigen::Vector3d;

std::string tmpdir(const std::string& name) {
  return test::scratch_dir("render", name);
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

TEST(Plot, AxisTicksAreTheRoundMultiplesInsideTheRangeAndZeroIsPositive) {
  // A histogram's padded y range (−5 % below zero): ticks 0, 0.1, 0.2, 0.3, the first of them +0
  // (a running ceil(lo / step) · step gave -0, drawn as "-0").
  const auto t = render::axis_ticks(-0.0175, 0.3675, 5);
  ASSERT_EQ(t.size(), 4u);
  EXPECT_FALSE(std::signbit(t[0]));
  EXPECT_EQ(t[0], 0.0);
  // Brute force: every multiple of 0.1 in range, each the exact product k · 0.1.
  for (size_t k = 0; k < t.size(); ++k) EXPECT_EQ(t[k], static_cast<double>(k) * 0.1);
  // The step is the smallest of 1, 2, 5, 10 × 10^k at least (hi − lo) / n: 0–37 in 6 → 6.2 →
  // 10 (0, 10, 20, 30); −3.2 – 3.2 in 6 → 1.07 → 2 (−2, 0, 2); 0–0.9 in 5 → 0.18 → 0.2.
  EXPECT_EQ(render::axis_ticks(0, 37, 6), (std::vector<double>{0, 10, 20, 30}));
  const auto v = render::axis_ticks(-3.2, 3.2, 6);
  EXPECT_EQ(v, (std::vector<double>{-2, 0, 2}));
  EXPECT_FALSE(std::signbit(v[1]));
  EXPECT_EQ(render::axis_ticks(0, 0.9, 5), (std::vector<double>{0, 0.2, 0.4, 3 * 0.2, 0.8}));
  EXPECT_TRUE(render::axis_ticks(1, 1, 5).empty());
  EXPECT_TRUE(render::axis_ticks(0, std::nan(""), 5).empty());
}

// A series crossing the top-right corner must not strike through the legend: a zig-zag fills
// the whole frame, and the band just below the one entry (inside the legend's box, under the
// text's baseline: margins L 80, R 20, T 40, entry at T + 12) must stay white.
TEST(Plot, LegendIsDrawnOverTheSeries) {
  const auto dir = tmpdir("plot-legend");
  render::Series z{"a", {}, {}};
  for (int i = 0; i <= 400; ++i) z.x.push_back(i), z.y.push_back(i % 2);
  render::line_plot(dir + "/z.png", {z}, {"t", "x", "y", false, 320, 200});
  const auto img = render::load_rgb(dir + "/z.png");
  // Pixels of the band y in [57, 60], x in [x0, x1] with any channel below 250 (not white).
  const auto dark_in = [&](int x0, int x1) {
    int64_t n = 0;
    for (int y = 57; y <= 60; ++y)
      for (int x = x0; x <= x1; ++x) {
        const auto* px = &img.rgb[(static_cast<size_t>(y) * 320 + x) * 3];
        n += std::min({px[0], px[1], px[2]}) < 250;
      }
    return n;
  };
  EXPECT_EQ(dark_in(258, 290), 0);  // inside the legend box: 132 pixels, all white
  // And the zig-zag is there outside the legend (the same band, left of it).
  const auto drawn = dark_in(100, 200);
  EXPECT_GT(drawn, 100);
}

}  // namespace
}  // namespace hgf::render
