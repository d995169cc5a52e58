// eval/image_probe.hpp against properties that hold by construction: a model whose hand
// encoder outputs zero classifies the same with the image alone as with the hand; a model whose
// image adapter outputs zero cannot be moved by any image; a model whose hand encoder is zero and
// whose image is replaced by a blank one equals the blank image alone; a model without an image
// branch is refused.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <filesystem>

#include "core/error.hpp"
#include "data/shard.hpp"
#include "data/synth.hpp"
#include "eval/image_probe.hpp"
#include "support/tiny_model.hpp"

namespace hgf::eval {
namespace {

std::string dataset(const std::string& name) {
  const auto dir = (std::filesystem::temp_directory_path() / ("hgf_probe_" + name)).string();
  std::filesystem::remove_all(dir);
  data::SynthRunOptions so;
  so.samples = 7;
  so.seed = 5;
  so.quiet = true;
  data::SynthOptions o;
  o.crop_size = 32;
  data::run_synth(dir, o, so);
  return dir;
}

void zero(torch::nn::Module& mod) {
  torch::NoGradGuard g;
  for (auto& p : mod.parameters()) p.zero_();
}

TEST(ImageProbe, InputsThatCannotMatterDoNot) {
  const data::Dataset ds(dataset("props"), "all");
  torch::manual_seed(3);
  // The hand encoder zeroed: h = 0 for every hand, so leaving it out changes nothing.
  {
    model::GraspModel m(test::tiny_config(model::Variant::ImageCodebook));
    zero(*m->perception->named_children()["enc"]);
    const auto r = probe_image(m, ds, 0, 3);  // batches of 3, 3 and 1 (the last one paired)
    EXPECT_EQ(r.samples, 7);
    EXPECT_DOUBLE_EQ(r.with_image, r.image_alone);
    EXPECT_GT(r.descriptor_change, 0) << "a random adapter passes the image on";
  }
  // The image adapter zeroed: every image enters the fusion as the same tokens.
  {
    model::GraspModel m(test::tiny_config(model::Variant::ImageCodebook));
    zero(*m->perception->named_children()["adapter"]);
    const auto r = probe_image(m, ds, 0, 4);
    EXPECT_DOUBLE_EQ(r.with_image, r.blank_image);
    EXPECT_DOUBLE_EQ(r.with_image, r.other_image);
    EXPECT_DOUBLE_EQ(r.changed_blank, 0);
    EXPECT_DOUBLE_EQ(r.changed_other, 0);
    EXPECT_NEAR(r.descriptor_change, 0, 1e-6);
    EXPECT_NEAR(r.image_alone_spread, 0, 1e-6);
  }
  // Accuracies are shares of the 7 samples.
  {
    model::GraspModel m(test::tiny_config(model::Variant::Image));
    const auto r = probe_image(m, ds, 5, 2);
    EXPECT_EQ(r.samples, 5);
    for (const double ta : {r.with_image, r.image_alone, r.blank_image, r.other_image}) {
      const double k = ta / 20.0;  // 100 / 5
      EXPECT_NEAR(k, std::round(k), 1e-9) << ta;
    }
    EXPECT_GE(r.image_alone_spread, 0);
  }
}

TEST(ImageProbe, RefusesAModelWithoutAnImage) {
  const data::Dataset ds(dataset("refuse"), "all");
  model::GraspModel m(test::tiny_config(model::Variant::HandOnly));
  try {
    probe_image(m, ds, 0);
    FAIL() << "a hand-only model has no image to probe";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("hand-only"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace hgf::eval
