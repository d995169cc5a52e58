// Dataset shards: field-by-field equality for write/read round trips, and clear errors for
// truncated or foreign files.
#include <H5Cpp.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <set>

#include "core/error.hpp"
#include "data/objects.hpp"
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

// The objects of a split (data/objects.hpp) against brute force over the samples written: four
// objects (two of one family, told apart by their dimensions only), nine samples over three
// splits in two shards, and the overlap of the test split with the training split's objects.
TEST(Objects, DistinctObjectsAndOverlapMatchBruteForce) {
  const auto dir = tmpdir("objects");
  std::mt19937_64 rng(12);
  const std::vector<ObjectId> objs = {{0, {1, 0.1 + 0.2, 0.3, 0}},
                                      {0, {1, 0.3, 0.3, 0}},
                                      {1, {2, 1.0 / 3.0, 0, 0}},
                                      {2, {-1, 0, 0, 0}}};
  // random_sample's split is i mod 3: train 0, 3, 6 hold objects 0, 1, 0; test 2, 5, 8 hold 1,
  // 2, 3.
  const int object_of[9] = {0, 3, 1, 1, 2, 2, 0, 3, 3};
  std::vector<Sample> samples;
  for (int i = 0; i < 9; ++i) {
    auto x = random_sample(i, 8, 1, rng);
    const auto& o = objs[static_cast<size_t>(object_of[i])];
    x.object_family = o.family;
    x.object_shape = o.shape;
    samples.push_back(x);
  }
  write_shard(dir + "/a.h5", {samples.begin(), samples.begin() + 5}, {"synth", 8, "{}"});
  write_shard(dir + "/b.h5", {samples.begin() + 5, samples.end()}, {"synth", 8, "{}"});
  auto brute = [&](SplitTag t) {
    std::set<ObjectId> s;
    for (const auto& x : samples)
      if (x.split == t) s.insert({x.object_family, x.object_shape});
    return std::vector<ObjectId>(s.begin(), s.end());
  };
  const Dataset train(dir, "train"), test(dir, "test");
  EXPECT_EQ(distinct_objects(train), brute(SplitTag::Train));
  EXPECT_EQ(distinct_objects(test), brute(SplitTag::Test));
  int64_t k = 0;  // the split's samples in file order
  for (const auto& x : samples) {
    if (x.split == SplitTag::Test) {
      EXPECT_EQ(test.object_id(k), x.object_id());
      ++k;
    }
  }
  ASSERT_EQ(k, test.size());
  EXPECT_THROW(test.object_id(k), Error);

  const auto training = brute(SplitTag::Train);
  const std::set<ObjectId> in_train(training.begin(), training.end());
  std::vector<int64_t> idx;
  for (int64_t i = 0; i < test.size(); ++i) idx.push_back(i);
  const auto r = object_overlap(test, idx, training);
  std::set<ObjectId> all, seen;
  int64_t samples_seen = 0;
  for (const auto& x : samples)
    if (x.split == SplitTag::Test) {
      all.insert(x.object_id());
      if (in_train.count(x.object_id())) {
        seen.insert(x.object_id());
        ++samples_seen;
      }
    }
  ASSERT_GT(seen.size(), 0u);  // else the test could not tell a count from zero
  ASSERT_LT(seen.size(), all.size());
  EXPECT_EQ(r.objects, static_cast<int64_t>(all.size()));
  EXPECT_EQ(r.objects_seen, static_cast<int64_t>(seen.size()));
  EXPECT_EQ(r.samples, test.size());
  EXPECT_EQ(r.samples_seen, samples_seen);
  EXPECT_EQ(r.seen, std::vector<ObjectId>(seen.begin(), seen.end()));
  EXPECT_EQ(r.describe(), std::to_string(seen.size()) + " of the " + std::to_string(all.size()) +
                              " objects (" + std::to_string(samples_seen) + " of the " +
                              std::to_string(test.size()) + " samples)");
  EXPECT_EQ(object_overlap(test, {0}, {}).describe(), "none of the 1 objects");
}

// A shard before version 2 has no object_shape: its objects are told apart by their instance id.
TEST(Objects, Version1ShardsIdentifyObjectsByFamily) {
  const auto dir = tmpdir("objects_v1");
  std::mt19937_64 rng(2);
  auto x = random_sample(0, 8, 1, rng);
  x.object_shape = {3, 0.01, 0.1, 0};
  const auto path = dir + "/v1.h5";
  write_shard(path, {x}, {"synth", 8, "{}"});
  {
    H5::H5File f(path, H5F_ACC_RDWR);
    const int64_t v1 = 1;
    f.openAttribute("version").write(H5::PredType::NATIVE_INT64, &v1);
    for (const char* name :
         {"object_shape", "estimate_hand_pose", "estimate_hand_shape", "estimate_T_cam_wrist"})
      f.unlink(name);
  }
  const ObjectId want{x.object_family,
                      {ObjectId::kNoShape, static_cast<double>(x.object_instance), 0, 0}};
  EXPECT_EQ(ShardReader(path).object_id(0), want);
}

// A foreign shard's NaN in object_shape is refused on open: it would break the ordering of the
// object sets (data/objects.hpp).
TEST(Objects, ANonFiniteObjectShapeIsRefusedOnOpen) {
  const auto dir = tmpdir("objects_nan");
  std::mt19937_64 rng(3);
  const auto path = dir + "/nan.h5";
  write_shard(path, {random_sample(0, 8, 1, rng)}, {"synth", 8, "{}"});
  {
    H5::H5File f(path, H5F_ACC_RDWR);
    const double bad[4] = {1, std::nan(""), 0.1, 0};
    f.openDataSet("object_shape").write(bad, H5::PredType::NATIVE_DOUBLE);
  }
  const auto msg = test::error_of([&] { ShardReader r(path); });
  EXPECT_NE(msg.find(path), std::string::npos) << msg;
  EXPECT_NE(msg.find("dataset 'object_shape', row 0: dimensions must be finite"), std::string::npos)
      << msg;
}

// training_objects.json keeps doubles exactly (equality decides whether an object was seen).
TEST(Objects, TrainingObjectsRoundTripExactly) {
  const auto path = tmpdir("objects_io") + "/training_objects.json";
  TrainingObjects t;
  t.dataset = "data/synth";
  t.objects = {
      {0, {1, 0.1 + 0.2, 1.0 / 3.0, 1e-300}}, {4, {-1, 0, 0, 0}}, {7, {0, 0.015, 0.02, 0.5}}};
  write_training_objects(path, t);
  const auto r = read_training_objects(path);
  EXPECT_EQ(r.dataset, "data/synth");
  EXPECT_EQ(r.split, "train");
  EXPECT_EQ(r.objects, t.objects);
}

TEST(Objects, BadTrainingObjectsNameTheFileAndField) {
  const auto dir = tmpdir("objects_bad");
  const std::string head =
      R"({"schema": "hograspflow-training-objects", "version": 1, "dataset": "d", "split": "train", )";
  const std::vector<std::pair<std::string, std::string>> cases = {
      {R"({"schema": "x", "version": 1, "objects": []})", "schema is 'x', expected"},
      {R"({"schema": "hograspflow-training-objects", "version": 2, "objects": []})",
       "version 2 is not 1"},
      {R"({"schema": "hograspflow-training-objects", "version": 1})", "missing the 'objects' list"},
      {head + R"("objects": [], "extra": 1})", "unknown field 'extra'"},
      {head + R"("objects": [{"family": 0}]})", "objects[0]: needs 'family' and 'shape'"},
      {head + R"("objects": [{"family": 0, "shape": [1, 0.1, 0.2]}]})",
       "objects[0]: field 'shape' must hold 4 numbers"},
      {head + R"("objects": [{"family": 0, "shape": [1.5, 0.1, 0.2, 0]}]})",
       "objects[0]: shape[0] must be -1 or a primitive kind 0..4"},
      {head + R"("objects": [{"family": 0, "shape": [7, 0.1, 0.2, 0]}]})",
       "shape[0] must be -1 or a primitive kind 0..4"},
      {head + R"("objects": [{"family": 0, "shape": [1, -0.1, 0.2, 0]}]})",
       "objects[0]: shape dimensions must be finite and non-negative"},
      {head + R"("objects": [{"family": 2.5, "shape": [1, 0.1, 0.2, 0]}]})",
       "objects[0]: field 'family'"},
      {head + R"("objects": [{"family": 0, "shape": [1, 0.1, 0.2, 0], "id": 3}]})",
       "objects[0]: unknown field 'id'"},
      {head + R"("objects": [{"family": 0, "shape": [1, 0.1, 0.2, 0]},
                             {"family": 0, "shape": [1, 0.1, 0.2, 0]}]})",
       "objects[1]: the object is listed twice"},
  };
  for (size_t i = 0; i < cases.size(); ++i) {
    const auto path = dir + "/bad" + std::to_string(i) + ".json";
    std::ofstream(path) << cases[i].first;
    const auto msg = test::error_of([&] { read_training_objects(path); });
    EXPECT_NE(msg.find(path), std::string::npos) << msg;
    EXPECT_NE(msg.find(cases[i].second), std::string::npos) << i << ": " << msg;
  }
  EXPECT_NE(test::error_of([&] { read_training_objects(dir + "/nope.json"); }).find("nope.json"),
            std::string::npos);
}

}  // namespace
}  // namespace hgf::data
