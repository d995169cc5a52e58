// Depth inputs of `infer`: 16-bit PNG (millimetres) written by the library and decoded by stb,
// float32/float64 .npy in metres built byte by byte here, and every validation error.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <limits>

#include "core/error.hpp"
#include "render/image_io.hpp"
#include "support/errors.hpp"
#include "support/png16.hpp"
#include "support/scratch.hpp"

namespace hgf {
namespace {

// A v1 .npy of float32 (or float64) values, C order, little-endian (this machine's order).
template <class T>
void write_npy(const std::string& path, const std::vector<int64_t>& shape,
               const std::vector<T>& v) {
  std::string shp = "(";
  for (size_t k = 0; k < shape.size(); ++k)
    shp +=
        std::to_string(shape[k]) + (shape.size() == 1 ? "," : (k + 1 < shape.size() ? ", " : ""));
  shp += ")";
  std::string header = "{'descr': '<f" + std::to_string(sizeof(T)) +
                       "', 'fortran_order': False, 'shape': " + shp + ", }";
  while ((10 + header.size() + 1) % 64 != 0) header += ' ';
  header += '\n';
  std::ofstream f(path, std::ios::binary);
  f.write("\x93NUMPY\x01\x00", 8);
  const auto n = static_cast<uint16_t>(header.size());
  f.put(static_cast<char>(n & 0xff));
  f.put(static_cast<char>(n >> 8));
  f << header;
  f.write(reinterpret_cast<const char*>(v.data()),
          static_cast<std::streamsize>(v.size() * sizeof(T)));
}

TEST(DeployDepth, Png16RoundTripsInMillimetres) {
  const auto dir = test::scratch_dir("deploy", "depth_png");
  render::DepthImage d;
  d.width = 7;
  d.height = 5;
  for (int i = 0; i < 35; ++i)
    d.metres.push_back(i == 3 ? 0.f : 0.25f + 0.0371f * static_cast<float>(i));
  render::write_depth_png16(dir + "/d.png", d);
  const auto r = render::load_depth(dir + "/d.png");
  ASSERT_EQ(r.width, 7);
  ASSERT_EQ(r.height, 5);
  for (size_t i = 0; i < 35; ++i)
    EXPECT_NEAR(r.metres[i], std::round(d.metres[i] * 1000.0) / 1000.0, 1e-6) << i;
  // A PNG from the tests' own (independent) encoder in 0.1 mm units.
  test::write_png16(dir + "/t.png", 2, 1, {12345, 0});
  const auto t = render::load_depth(dir + "/t.png", 1e-4);
  EXPECT_NEAR(t.metres[0], 1.2345, 1e-6);
  EXPECT_EQ(t.metres[1], 0.f);
  // Beyond 16 bits at this unit: an error, not a wrapped value.
  d.metres[0] = 70.f;
  EXPECT_NE(test::error_of([&] { render::write_depth_png16(dir + "/big.png", d); }).find("16-bit"),
            std::string::npos);
}

TEST(DeployDepth, NpyInMetres) {
  const auto dir = test::scratch_dir("deploy", "depth_npy");
  write_npy<float>(dir + "/d.npy", {2, 3}, {0.5f, 0.f, 0.75f, 1.f, 1.25f, 2.f});
  auto r = render::load_depth(dir + "/d.npy");
  EXPECT_EQ(r.width, 3);
  EXPECT_EQ(r.height, 2);
  EXPECT_FLOAT_EQ(r.metres[4], 1.25f);
  write_npy<double>(dir + "/d8.npy", {1, 2}, {0.4, 0.6});
  r = render::load_depth(dir + "/d8.npy");
  EXPECT_FLOAT_EQ(r.metres[1], 0.6f);
}

TEST(DeployDepth, BadDepthNamesFileAndProblem) {
  const auto dir = test::scratch_dir("deploy", "depth_bad");
  auto err = [&](const std::string& file) {
    return test::error_of([&] { render::load_depth(dir + "/" + file); });
  };
  write_npy<float>(dir + "/zero.npy", {2, 2}, {0, 0, 0, 0});
  EXPECT_NE(err("zero.npy").find("zero.npy: depth has no measurement"), std::string::npos)
      << err("zero.npy");
  write_npy<float>(dir + "/nan.npy", {1, 2}, {0.5f, std::numeric_limits<float>::quiet_NaN()});
  EXPECT_NE(err("nan.npy").find("not finite at pixel (1, 0)"), std::string::npos) << err("nan.npy");
  write_npy<float>(dir + "/neg.npy", {1, 2}, {0.5f, -0.1f});
  EXPECT_NE(err("neg.npy").find("negative"), std::string::npos);
  write_npy<float>(dir + "/mm.npy", {1, 2}, {512.f, 600.f});
  EXPECT_NE(err("mm.npy").find("wrong units"), std::string::npos) << err("mm.npy");
  // The other way: metres scaled by 1e-6 (sub-micrometre depths) is a unit error too; 2 of 3
  // measured pixels below 1 cm is the majority rule's first refusal, 1 of 2 still passes.
  write_npy<float>(dir + "/um.npy", {1, 4}, {0.5e-6f, 0.6e-6f, 0.f, 0.7f});
  EXPECT_NE(err("um.npy").find("um.npy: 2 of the 3 measured pixels are nearer than 0.01"),
            std::string::npos)
      << err("um.npy");
  write_npy<float>(dir + "/half.npy", {1, 2}, {0.005f, 0.7f});
  EXPECT_NO_THROW(render::load_depth(dir + "/half.npy"));
  write_npy<float>(dir + "/3d.npy", {1, 2, 1}, {0.5f, 0.5f});
  EXPECT_NE(err("3d.npy").find("must be 2-D"), std::string::npos) << err("3d.npy");
  {
    std::ofstream f(dir + "/trunc.npy", std::ios::binary);
    f << "\x93NUMPY";
  }
  EXPECT_NE(err("trunc.npy").find("trunc.npy"), std::string::npos);
  EXPECT_NE(err("d.exr").find("unknown depth format '.exr'"), std::string::npos);
  EXPECT_NE(err("missing.png").find("does not exist"), std::string::npos);
  test::write_png16(dir + "/zero.png", 2, 2, {0, 0, 0, 0});
  EXPECT_NE(err("zero.png").find("no measurement"), std::string::npos);
}

}  // namespace
}  // namespace hgf
