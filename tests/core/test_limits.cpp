// core/limits.hpp and the readers and computations that enforce it (#17, "unbounded work and
// memory"): each refuses an input beyond its limit before allocating for it, with the number it
// asked for. The expected numbers are computed here from the inputs (pairs, bytes), and peak
// memory is read from the kernel (getrusage), not from the code under test.
#include <gtest/gtest.h>
#include <sys/resource.h>

#include <Eigen/Core>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>

#include "core/limits.hpp"
#include "core/npy.hpp"
#include "deploy/inputs.hpp"
#include "eval/emd.hpp"
#include "eval/ranking.hpp"
#include "labels/gripper.hpp"
#include "model/config.hpp"
#include "support/errors.hpp"
#include "support/scratch.hpp"

namespace hgf {
namespace {

double peak_rss_bytes() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return 1024.0 * static_cast<double>(u.ru_maxrss);  // Linux reports KiB
}

TEST(Limits, MemoryChecksStateTheNeedAndTheBudget) {
  EXPECT_EQ(limits::format_bytes(512), "512 bytes");
  EXPECT_EQ(limits::format_bytes(1536), "1.5 KiB");
  EXPECT_EQ(limits::format_bytes(4.0 * (1 << 30)), "4.0 GiB");
  EXPECT_NO_THROW(limits::check_memory(static_cast<double>(limits::kMemoryBudget), "x", "y"));
  const auto e = test::error_of([] { limits::check_memory(5.0 * (1 << 30), "rank", "it"); });
  EXPECT_EQ(e.rfind("rank: it needs 5.0 GiB, above the 4.0 GiB memory budget", 0), 0u) << e;
  EXPECT_THROW(limits::check_memory(std::nan(""), "x", "y"), Error);
}

// Ranking compares every pair of a hand's grasps: 24 000 grasps would need 24 000² doubles.
TEST(Limits, RankingRefusesGraspCountsBeyondTheMemoryBudget) {
  const std::vector<Eigen::Matrix4d> grasps(24000, Eigen::Matrix4d::Identity());
  const auto e =
      test::error_of([&] { eval::rank_grasps(grasps, {}, {}, false, labels::Gripper{}); });
  const double need = 8.0 * 24000 * 24000;  // 4.29 GiB
  EXPECT_NE(e.find("the pair distances of 24000 grasps needs " + limits::format_bytes(need)),
            std::string::npos)
      << e;
  EXPECT_LT(peak_rss_bytes(), need / 2);
}

TEST(Limits, EmdRefusesSetsWhoseTransportProblemIsTooLarge) {
  const PoseSet a(4097, Eigen::Matrix4d::Identity());
  const auto e = test::error_of([&] { eval::emd(a, a); });
  EXPECT_NE(e.find("between 4097 and 4097 grasps: " + std::to_string(4097 * 4097) +
                   " pose pairs, above the limit of " + std::to_string(4096 * 4096)),
            std::string::npos)
      << e;
  const auto t = test::error_of([] { eval::optimal_transport({}, 5000, 5000); });
  EXPECT_NE(t.find("25000000 pose pairs"), std::string::npos) << t;
  // Sets inside the limit are computed as before.
  const PoseSet b(3, Eigen::Matrix4d::Identity());
  EXPECT_NEAR(eval::emd(b, b).emd, 0.0, 1e-12);
}

TEST(Limits, HandsFilesListAtMostTheHandsOfOneFrame) {
  nlohmann::json j = {{"hands", nlohmann::json::array()}};
  for (int k = 0; k < 65; ++k) j["hands"].push_back(nlohmann::json::object());
  const auto e = test::error_of([&] { deploy::parse_hands(j, "many.json"); });
  EXPECT_EQ(e, "many.json: hands: lists 65 hands, above the limit of 64 per frame");
}

// Every DiT size within its own bound, but together ~38 G parameters.
TEST(Limits, ModelConfigsDescribingHugeNetworksAreRefused) {
  const nlohmann::json huge = {
      {"dim", 4096},
      {"fusion_heads", 64},
      {"dit", {{"dim", 4096}, {"depth", 64}, {"heads", 64}, {"mlp_ratio", 16}}}};
  const auto e = test::error_of([&] { model::ModelConfig::from_json(huge, "config.json"); });
  // The bound from the DiT alone: 64 blocks × (4 + 2·16) · 4096² + 64 · 6 · 4096 · 4096.
  const double dit = 64.0 * (36.0 * 4096 * 4096 + 6.0 * 4096 * 4096);
  EXPECT_NE(e.find("config.json: fields 'dit' and 'dim' describe a model of at least"),
            std::string::npos)
      << e;
  EXPECT_NE(e.find("above the limit of " + std::to_string(limits::kMaxModelParameters)),
            std::string::npos)
      << e;
  EXPECT_GT(dit, static_cast<double>(limits::kMaxModelParameters));
  // The presets and the bundled sizes are far inside it.
  EXPECT_NO_THROW(model::ModelConfig::from_json({{"dit", {{"preset", "base"}}}}, "base.json"));
  EXPECT_NO_THROW(model::ModelConfig::from_json(nlohmann::json::object(), "default.json"));
}

// Patches the uncompressed size of every member header (local and central) of a stored .npz.
void patch_declared_size(const std::string& path, uint32_t real, uint32_t declared) {
  std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
  std::string b((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  int patched = 0;
  auto patch = [&](const char* sig, size_t offset) {
    for (size_t at = b.find(std::string(sig, 4)); at != std::string::npos;
         at = b.find(std::string(sig, 4), at + 4)) {
      uint32_t v = 0;
      std::memcpy(&v, b.data() + at + offset, 4);  // little-endian, as this machine
      if (v != real) continue;
      std::memcpy(b.data() + at + offset, &declared, 4);
      ++patched;
    }
  };
  patch("PK\x03\x04", 22);
  patch("PK\x01\x02", 24);
  ASSERT_GE(patched, 1);
  f.seekp(0);
  f.write(b.data(), static_cast<std::streamsize>(b.size()));
}

TEST(Limits, NpzMembersDeclaringMoreThanTheyStoreAreRefusedBeforeAllocation) {
  const auto dir = test::scratch_dir("limits", "npz");
  npy::Array a;
  a.dtype = "f8";
  a.shape = {4};
  a.data = {1, 2, 3, 4};
  const auto real = static_cast<uint32_t>(npy::to_npy_bytes(a).size());
  for (uint32_t declared : {0xF0000000u, 0x00200000u}) {
    const auto path = dir + "/x" + std::to_string(declared) + ".npz";
    npy::write_npz(path, {{"a", a}});
    ASSERT_EQ(npy::read_npz(path).at("a").data, a.data);
    patch_declared_size(path, real, declared);
    const auto e = test::error_of([&] { npy::read_npz(path); });
    EXPECT_EQ(e.rfind(path, 0), 0u) << e;
    EXPECT_NE(e.find("declares " + std::to_string(declared) + " bytes"), std::string::npos) << e;
  }
  EXPECT_LT(peak_rss_bytes(), 2.0 * (1 << 30));  // the 3.75 GiB member was never allocated
}

}  // namespace
}  // namespace hgf
