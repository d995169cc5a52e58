// eval/image_probe.hpp against properties that hold by construction: a model whose hand
// encoder outputs zero classifies the same with the image alone as with the hand, and another
// sample's image moves it; a model whose image adapter outputs zero cannot be moved by any image;
// a taxonomy head fixed to one type scores that type's share, counted from the labels; a model
// without an image branch, or fewer than 2 samples, is refused.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <filesystem>

#include "core/error.hpp"
#include "data/shard.hpp"
#include "data/synth.hpp"
#include "eval/evaluate.hpp"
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
    const auto r = probe_image(m, ds, 0, 3);  // batches of 3, 3 and 1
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
  // The taxonomy head fixed to one type (zero weights, that type's bias): every input predicts
  // it, so each accuracy is that type's share of the probed samples, counted here from the data
  // set's labels.
  {
    model::GraspModel m(test::tiny_config(model::Variant::Image));
    const auto idx = eval_indices(ds.size(), 5);
    const int type = ds.class_id(idx[0]) - 1;
    auto& head = *m->perception->named_children()["cls"]->as<torch::nn::Linear>();
    {
      torch::NoGradGuard g;
      head.weight.zero_();
      head.bias.zero_();
      head.bias[type] = 1;
    }
    int64_t of_type = 0;
    for (const auto i : idx) of_type += ds.class_id(i) - 1 == type;
    const auto r = probe_image(m, ds, 5, 2);
    EXPECT_EQ(r.samples, 5);
    for (const double ta : {r.with_image, r.image_alone, r.blank_image, r.other_image})
      EXPECT_DOUBLE_EQ(ta, 100.0 * static_cast<double>(of_type) / 5.0);
    EXPECT_DOUBLE_EQ(r.changed_blank, 0);
    EXPECT_DOUBLE_EQ(r.changed_other, 0);
  }
}

// With the hand encoder zeroed y depends on the image alone, so swapping in another sample's
// image moves it (the partner is another sample, not the same one); too few samples to swap is
// refused.
TEST(ImageProbe, AnotherSamplesImageMovesAnImageOnlyDescriptor) {
  const data::Dataset ds(dataset("swap"), "all");
  torch::manual_seed(4);
  model::GraspModel m(test::tiny_config(model::Variant::ImageCodebook));
  zero(*m->perception->named_children()["enc"]);
  const auto r = probe_image(m, ds, 0, 16);
  EXPECT_GT(r.descriptor_change_other, 0);
  EXPECT_GT(r.image_alone_spread, 0);
  EXPECT_THROW(probe_image(m, ds, 1), Error);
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
