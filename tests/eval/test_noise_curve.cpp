// The noise-level curve reads ablation folders the test writes by hand: levels placed by their
// σ, slopes against the closed form for equally spaced points, and every refusal names the
// folder and the field.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>

#include "data/hand_noise.hpp"
#include "eval/noise_curve.hpp"
#include "support/errors.hpp"
#include "support/scratch.hpp"

namespace hgf::eval {
namespace {

namespace sfs = std::filesystem;
using nlohmann::json;

void write(const std::string& path, const std::string& text) {
  std::ofstream(path) << text;
}

json summary(const std::string& name, double ta, double f1, double emd_sym, double success10) {
  json s = {{"name", name},
            {"ta_top1", ta},
            {"contact_f1", f1},
            {"ca", 90.0},
            {"emd", {{"mean", emd_sym + 0.1}}},
            {"emd_symmetric", {{"mean", emd_sym}}},
            {"sim", {{"samples", 3}, {"success_at_10", success10}}}};
  if (std::isnan(success10)) s["sim"]["success_at_10"] = nullptr;  // evaluated without sim
  return s;
}

// One ablation folder at `level` (absent hand_noise for "none", as the earlier ablations wrote).
std::string folder(const std::string& root, const std::string& level, const json& results,
                   int64_t steps = 1500) {
  const auto dir = root + "/" + level;
  sfs::create_directories(dir);
  json cfg = {{"budget", "full"}, {"samples", 1600}, {"train", {{"steps", steps}}}};
  if (level != "none") {
    cfg["hand_noise"] = data::hand_noise(level).to_json();
    cfg["eval"] = {{"hand_model", "procedural"}};  // a key the older folder did not record
  }
  write(dir + "/ablate_config.json", cfg.dump());
  write(dir + "/metrics.json", json({{"options", json::object()}, {"results", results}}).dump());
  return dir;
}

TEST(NoiseCurve, LevelsArePlacedByTheirSigmaAndSlopesAreLeastSquares) {
  const auto root = test::scratch_dir("noise_curve", "levels");
  const auto none = folder(root, "none",
                           {summary("flow / hand-only", 98, 70, 0.60, 90),
                            summary("flow / image+codebook", 97, 71, 0.58, 91),
                            summary("diffusion / hand-only", 96, 70, 0.62, 88),
                            summary("diffusion / image+codebook", 98, 71, 0.60, 89)});
  // The diffusion variants are not evaluated at 2x (as in the committed curve).
  const auto wilor = folder(root, "wilor",
                            {summary("flow / hand-only", 80, 60, 0.66, 85),
                             summary("flow / image+codebook", 92, 66, 0.61, 88),
                             summary("diffusion / hand-only", 85, 60, 0.68, 80),
                             summary("diffusion / image+codebook", 88, 66, 0.63, 84)});
  const auto two = folder(root, "2x",
                          {summary("flow / hand-only", 60, 50, 0.72, NAN),
                           summary("flow / image+codebook", 88, 62, 0.63, NAN),
                           summary("flow / image", 80, 60, 0.7, 80)});  // at one level only
  const auto c = read_noise_curve({two, none, wilor});
  ASSERT_EQ(c.levels.size(), 3u);
  EXPECT_EQ(c.levels[0].level, "none");
  EXPECT_EQ(c.levels[1].level, "wilor");
  EXPECT_EQ(c.levels[2].level, "2x");
  EXPECT_DOUBLE_EQ(c.levels[0].scale, 0.0);
  EXPECT_DOUBLE_EQ(c.levels[1].scale, 1.0);
  EXPECT_DOUBLE_EQ(c.levels[2].scale, 2.0);
  ASSERT_EQ(c.unrecorded.size(), 1u);
  EXPECT_EQ(c.unrecorded[0], "eval.hand_model");

  const auto out = root + "/curve";
  const auto md = write_noise_curve(c, out);
  std::ifstream in(out + "/curve.json");
  const auto j = json::parse(in);
  // Three equally spaced points: the least-squares slope is (y₂ − y₀) / 2.
  EXPECT_NEAR(j["variants"]["flow / hand-only"]["ta_top1"]["slope"].get<double>(),
              (60.0 - 98.0) / 2, 1e-12);
  EXPECT_NEAR(j["variants"]["flow / image+codebook"]["emd_symmetric.mean"]["slope"].get<double>(),
              (0.63 - 0.58) / 2, 1e-12);
  // Success without simulation at 2x: the slope of the two remaining points.
  const auto& s10 = j["variants"]["flow / hand-only"]["sim.success_at_10"];
  EXPECT_TRUE(s10["values"][2].is_null());
  EXPECT_NEAR(s10["slope"].get<double>(), 85.0 - 90.0, 1e-12);
  // A variant seen at one level is not drawn.
  EXPECT_FALSE(j["variants"].contains("flow / image"));
  EXPECT_NE(md.find("none -1.0 points, wilor 12.0 points, 2x 28.0 points"), std::string::npos)
      << md;
  EXPECT_NE(md.find("none 2.0 points, wilor 3.0 points, 2x not evaluated"), std::string::npos)
      << md;
  EXPECT_NE(md.find("`eval.hand_model`"), std::string::npos);
  for (const auto& m : curve_metrics()) {
    auto f = m.key;
    std::replace(f.begin(), f.end(), '.', '_');
    std::ifstream png(out + "/" + f + ".png", std::ios::binary);
    char sig[4] = {};
    png.read(sig, 4);
    EXPECT_EQ(std::string(sig + 1, 3), "PNG") << f;
  }
}

TEST(NoiseCurve, RefusesFoldersThatCannotBeCompared) {
  const auto root = test::scratch_dir("noise_curve", "refusals");
  const json one = {summary("flow / hand-only", 98, 70, 0.6, 90)};
  const auto none = folder(root, "none", one);
  // A different training budget: the curve would compare different trainings.
  const auto other = folder(root + "/b", "wilor", one, 3000);
  auto e = test::error_of([&] { read_noise_curve({none, other}); });
  EXPECT_NE(e.find(other + "/ablate_config.json"), std::string::npos) << e;
  EXPECT_NE(e.find("train.steps"), std::string::npos) << e;
  // Two folders differing in a key a third, older one does not record: still refused.
  const auto w2 = folder(root + "/e", "wilor", one), x2 = folder(root + "/e", "2x", one);
  {
    auto cfg = json::parse(std::ifstream(x2 + "/ablate_config.json"));
    cfg["eval"]["hand_model"] = "mano";
    write(x2 + "/ablate_config.json", cfg.dump());
  }
  e = test::error_of([&] { read_noise_curve({none, w2, x2}); });
  EXPECT_NE(e.find(x2 + "/ablate_config.json: field 'eval.hand_model' is \"mano\""),
            std::string::npos)
      << e;
  // A training key the older folder did not write reads as the default it trained with, so a
  // newer folder's non-default value is refused, not skipped as unrecorded.
  const auto w3 = folder(root + "/f", "wilor", one);
  {
    auto cfg = json::parse(std::ifstream(w3 + "/ablate_config.json"));
    cfg["train"]["model"] = {{"score", {{"t_schedule", "uniform-sigma"}}}};
    write(w3 + "/ablate_config.json", cfg.dump());
  }
  e = test::error_of([&] { read_noise_curve({none, w3}); });
  EXPECT_NE(e.find(w3 + "/ablate_config.json: field 'train.model.score.t_schedule' is "
                        "\"uniform-sigma\" but \"uniform\""),
            std::string::npos)
      << e;
  // Another catalogue: absent (every folder before the key) is the default 12, so a folder
  // made with `--instances 48` is refused, not skipped as unrecorded, and an explicit 12 is not.
  const auto w4 = folder(root + "/g", "wilor", one), x4 = folder(root + "/g", "2x", one);
  for (const auto& [dir, n] : {std::pair{w4, 12}, std::pair{x4, 48}}) {
    auto cfg = json::parse(std::ifstream(dir + "/ablate_config.json"));
    cfg["instances_per_family"] = n;
    write(dir + "/ablate_config.json", cfg.dump());
  }
  const auto same = read_noise_curve({none, w4});
  EXPECT_EQ(std::count(same.unrecorded.begin(), same.unrecorded.end(), "instances_per_family"), 0);
  e = test::error_of([&] { read_noise_curve({none, x4}); });
  EXPECT_NE(e.find(x4 + "/ablate_config.json: field 'instances_per_family' is 48 but 12"),
            std::string::npos)
      << e;
  {
    auto cfg = json::parse(std::ifstream(x4 + "/ablate_config.json"));
    cfg["instances_per_family"] = "many";
    write(x4 + "/ablate_config.json", cfg.dump());
  }
  e = test::error_of([&] { read_noise_curve({none, x4}); });
  EXPECT_NE(e.find(x4 + "/ablate_config.json: field 'instances_per_family' must be a whole number"),
            std::string::npos)
      << e;
  // The same level twice.
  const auto again = folder(root + "/c", "none", one);
  e = test::error_of([&] { read_noise_curve({none, again}); });
  EXPECT_NE(e.find("the same hand-noise level 'none'"), std::string::npos) << e;
  // An ablation that has not finished (no metrics.json) names the file.
  const auto wilor = folder(root + "/d", "wilor", one);
  sfs::remove(wilor + "/metrics.json");
  e = test::error_of([&] { read_noise_curve({none, wilor}); });
  EXPECT_NE(e.find(wilor + "/metrics.json"), std::string::npos) << e;
  // Results without names, and a single folder.
  write(wilor + "/metrics.json", R"({"results": [{"ta_top1": 1}]})");
  e = test::error_of([&] { read_noise_curve({none, wilor}); });
  EXPECT_NE(e.find("'name'"), std::string::npos) << e;
  e = test::error_of([&] { read_noise_curve({none}); });
  EXPECT_NE(e.find("at least two"), std::string::npos) << e;
  // No variant in common: nothing to draw.
  write(wilor + "/metrics.json",
        json({{"results", {summary("diffusion / image", 1, 1, 1, 1)}}}).dump());
  e = test::error_of([&] { write_noise_curve(read_noise_curve({none, wilor}), root + "/x"); });
  EXPECT_NE(e.find("two noise levels"), std::string::npos) << e;
}

TEST(NoiseCurve, NestedKeysReadAsNumbersOrNaN) {
  const json s = {{"a", {{"b", 2.5}}}, {"c", "text"}};
  EXPECT_EQ(curve_value(s, "a.b"), 2.5);
  EXPECT_TRUE(std::isnan(curve_value(s, "a.x")));
  EXPECT_TRUE(std::isnan(curve_value(s, "c")));
  EXPECT_TRUE(std::isnan(curve_value(s, "c.d")));
}

}  // namespace
}  // namespace hgf::eval
