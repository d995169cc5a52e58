// Dataset shards: field-by-field equality for write/read round trips, and clear errors for
// truncated or foreign files.
#include <H5Cpp.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>

#include "core/error.hpp"
#include "data/sample_checks.hpp"
#include "data/shard.hpp"
#include "render/image_io.hpp"
#include "support/errors.hpp"
#include "support/scratch.hpp"

namespace hgf::data {
namespace {

namespace sfs = std::filesystem;
using Eigen::Vector3d;

std::string tmpdir(const std::string& name) {
  return test::scratch_dir("ds", name);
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
  for (auto& v : s.estimate.hand_pose) v = U(rng);
  for (auto& v : s.estimate.hand_shape) v = U(rng);
  s.estimate.T_cam_wrist = Eigen::Matrix4d::Random();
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

// A version-2 shard (before the estimated hand): made here from a version-3 one by the two
// changes the format history says (version attribute 2, no estimate_* datasets). Its samples
// read with the estimate equal to the true hand, the hand the networks always read then.
TEST(Shard, Version2ShardsReadTheTrueHandAsTheEstimate) {
  const auto dir = tmpdir("version2");
  std::mt19937_64 rng(4);
  std::vector<Sample> samples = {random_sample(0, 16, 3, rng), random_sample(1, 16, 2, rng)};
  const auto path = dir + "/v2.h5";
  write_shard(path, samples, {"synth", 16, "{}"});
  {
    H5::H5File f(path, H5F_ACC_RDWR);
    const int64_t v2 = 2;
    f.openAttribute("version").write(H5::PredType::NATIVE_INT64, &v2);
    for (const char* name : {"estimate_hand_pose", "estimate_hand_shape", "estimate_T_cam_wrist"})
      f.unlink(name);
  }
  const ShardReader r(path);
  for (int64_t i = 0; i < 2; ++i) {
    const auto s = r.read(i);
    const auto& want = samples[static_cast<size_t>(i)];
    ASSERT_NE(want.estimate.hand_pose, want.hand_pose);  // else the test could not tell
    EXPECT_EQ(s.hand_pose, want.hand_pose);
    EXPECT_EQ(s.estimate.hand_pose, want.hand_pose);
    EXPECT_EQ(s.estimate.hand_shape, want.hand_shape);
    EXPECT_TRUE(s.estimate.T_cam_wrist == want.T_cam_wrist);
  }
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
  // One flipped bit in a stored pose (found by its value): every chunk carries a Fletcher-32
  // checksum, so the read is an error naming the shard and the sample, not a different pose.
  auto marked = random_sample(3, 16, 2, rng);
  const double mark = 0.123456789012345;
  marked.T_wrist_obj(0, 1) = mark;
  write_shard(dir + "/marked.h5", {marked}, {"synth", 16, "{}"});
  std::ifstream min(dir + "/marked.h5", std::ios::binary);
  std::string mb((std::istreambuf_iterator<char>(min)), std::istreambuf_iterator<char>());
  const auto at = mb.find(std::string(reinterpret_cast<const char*>(&mark), sizeof mark));
  ASSERT_NE(at, std::string::npos);
  EXPECT_EQ(ShardReader(dir + "/marked.h5").read(0).T_wrist_obj(0, 1), mark);
  mb[at + 3] = static_cast<char>(mb[at + 3] ^ 0x10);
  std::ofstream(dir + "/flipped.h5", std::ios::binary) << mb;
  const auto flipped = test::error_of([&] { ShardReader(dir + "/flipped.h5").read(0); });
  EXPECT_NE(flipped.find("flipped.h5: dataset 'T_wrist_obj', row 0: cannot be read, a checksum "
                         "or the compression fails (corrupt file"),
            std::string::npos)
      << flipped;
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

}  // namespace
}  // namespace hgf::data
