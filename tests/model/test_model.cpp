// model/networks: output shapes for every variant, the zero-initialised DiT (adaLN-Zero), and
// gradients behind the transposes against finite differences.
#include <gtest/gtest.h>

#include <fstream>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "core/error.hpp"
#include "geometry/so3.hpp"
#include "model/grasp_model.hpp"
#include "support/errors.hpp"
#include "support/helpers.hpp"
#include "support/scratch.hpp"
#include "support/tiny_model.hpp"

namespace hgf {
namespace {

using test::tiny_config;

TEST(Networks, ShapesForEveryVariantAndZeroInitialisedDiT) {
  torch::manual_seed(0);
  const int64_t B = 3;
  for (auto v : {model::Variant::HandOnly, model::Variant::Image, model::Variant::ImageCodebook,
                 model::Variant::ContactOracle}) {
    SCOPED_TRACE(model::variant_name(v));
    model::GraspModel m(tiny_config(v));
    const auto out = m->perception->forward(torch::randn({B, 55}), torch::randn({B, 3, 48, 48}),
                                            torch::rand({B, 778}));
    EXPECT_EQ(out.y.sizes(), (std::vector<int64_t>{B, 32}));
    EXPECT_EQ(out.contact_logits.sizes(), (std::vector<int64_t>{B, 778}));
    EXPECT_EQ(out.class_logits.sizes(), (std::vector<int64_t>{B, 33}));
    const bool cb = v == model::Variant::ImageCodebook || v == model::Variant::ContactOracle;
    EXPECT_EQ(out.gamma.defined(), cb);
    if (cb) {
      EXPECT_EQ(out.gamma.sizes(), out.y.sizes());
    }
    const auto R = so3::random({B}, torch::TensorOptions().dtype(torch::kFloat));
    const auto d = m->dit->forward(torch::randn({B, 3}), R, torch::rand({B}), out.y, out.gamma,
                                   torch::tensor({true, false, true}));
    EXPECT_EQ(d.v.sizes(), (std::vector<int64_t>{B, 3}));
    EXPECT_EQ(d.w.sizes(), (std::vector<int64_t>{B, 3}));
    // adaLN-Zero: the output layer starts at exactly zero.
    EXPECT_EQ(d.v.abs().max().item<float>(), 0.f);
    EXPECT_EQ(d.w.abs().max().item<float>(), 0.f);
  }
  model::GraspModel m(tiny_config(model::Variant::ContactOracle));
  EXPECT_THROW(m->perception->forward(torch::randn({2, 55}), torch::randn({2, 3, 32, 32})),
               Error);  // no contacts
  EXPECT_THROW(m->perception->forward(torch::randn({2, 54}), torch::randn({2, 3, 32, 32}),
                                      torch::rand({2, 778})),
               Error);
}

TEST(Networks, TaxonomyHeadAndOracleConditioningSwitches) {
  torch::manual_seed(1);
  auto names = [](const model::ModelConfig& c) {
    std::set<std::string> n;
    for (const auto& kv : model::GraspModel(c)->named_parameters()) n.insert(kv.key());
    return n;
  };
  auto c = tiny_config(model::Variant::ImageCodebook);
  // The default is what a config without the key means (below): the linear head.
  EXPECT_EQ(c.perception.taxonomy_head, "linear");
  c.perception.taxonomy_head = "mlp";  // the paper's classifier MLP
  auto n = names(c);
  EXPECT_TRUE(n.count("perception.cls.0.weight") && n.count("perception.cls.2.weight"));
  EXPECT_FALSE(n.count("perception.cls.weight"));
  c.perception.taxonomy_head = "linear";
  n = names(c);
  EXPECT_TRUE(n.count("perception.cls.weight"));
  EXPECT_FALSE(n.count("perception.cls.0.weight"));
  // The paper's oracle has no image branch: y does not depend on the image at all.
  const auto hand = torch::randn({2, 55}), contact = torch::rand({2, 778});
  const auto i1 = torch::randn({2, 3, 32, 32}), i2 = torch::randn({2, 3, 32, 32});
  auto oc = tiny_config(model::Variant::ContactOracle);
  EXPECT_EQ(oc.perception.oracle_conditioning, "image");
  oc.perception.oracle_conditioning = "paper";
  EXPECT_FALSE(oc.perception.uses_image());
  EXPECT_FALSE(names(oc).count("perception.adapter.weight"));
  {
    model::GraspModel m(oc);
    torch::NoGradGuard g;
    EXPECT_TRUE(torch::equal(m->perception->forward(hand, i1, contact).y,
                             m->perception->forward(hand, {}, contact).y));
    EXPECT_TRUE(m->perception->forward(hand, i2, contact).gamma.defined());  // codebook kept
  }
  oc.perception.oracle_conditioning = "image";
  EXPECT_TRUE(oc.perception.uses_image());
  {
    model::GraspModel m(oc);
    torch::NoGradGuard g;
    EXPECT_FALSE(torch::equal(m->perception->forward(hand, i1, contact).y,
                              m->perception->forward(hand, i2, contact).y));
  }
  // A config without the keys is a model folder from before them: linear head, image oracle.
  auto j = tiny_config(model::Variant::ContactOracle).to_json();
  j.erase("taxonomy_head");
  j.erase("oracle_conditioning");
  const auto legacy = model::ModelConfig::from_json(j, "legacy");
  EXPECT_EQ(legacy.perception.taxonomy_head, "linear");
  EXPECT_EQ(legacy.perception.oracle_conditioning, "image");
  j["taxonomy_head"] = "transformer";
  try {
    model::ModelConfig::from_json(j, "cfg.json");
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("taxonomy_head"), std::string::npos) << e.what();
  }
}

// The small CNN's norm switch. "none" must keep the layer names of the models written before it
// (conv k at net.2k: conv, ReLU), "group" puts a GroupNorm after each conv (net.3k, .3k+1); a
// saved "group" model loads as one; and the reason for the switch: at LibTorch's default
// initialisation the unnormalised CNN's tokens hardly differ between images, the normalised
// one's do (measured: 3.6 % and 57 % of the tokens' RMS on these images).
TEST(Networks, GroupNormKeepsImagesApartInTheSmallCnnTokens) {
  torch::manual_seed(5);
  auto c = tiny_config(model::Variant::ImageCodebook);  // channels {8, 16}: 4 convolutions
  EXPECT_EQ(c.perception.backbone.norm, "none");
  const auto names = [](const model::ModelConfig& cfg) {
    std::set<std::string> n;
    for (const auto& kv : model::GraspModel(cfg)->named_parameters())
      if (kv.key().rfind("perception.backbone.", 0) == 0) n.insert(kv.key());
    return n;
  };
  std::set<std::string> old, grouped;
  for (int k = 0; k < 4; ++k)
    for (const char* p : {"weight", "bias"}) {
      old.insert("perception.backbone.net." + std::to_string(2 * k) + "." + p);
      grouped.insert("perception.backbone.net." + std::to_string(3 * k) + "." + p);
      grouped.insert("perception.backbone.net." + std::to_string(3 * k + 1) + "." + p);
    }
  EXPECT_EQ(names(c), old);
  c.perception.backbone.norm = "group";
  EXPECT_EQ(names(c), grouped);

  const auto dir = test::scratch_dir("model", "group-norm");
  model::GraspModel m(c);
  model::save_model(m, dir);
  auto back = model::load_model(dir);
  EXPECT_EQ(back->config().perception.backbone.norm, "group");
  {
    torch::NoGradGuard g;
    const auto hand = torch::randn({2, 55}), img = torch::randn({2, 3, 32, 32});
    EXPECT_TRUE(torch::allclose(m->perception->forward(hand, img).y,
                                back->perception->forward(hand, img).y, 1e-6, 1e-6));
  }

  // Smooth images with a colour offset each, through the default widths at the default size.
  const auto img = torch::nn::functional::interpolate(
                       torch::randn({16, 3, 7, 7}), torch::nn::functional::InterpolateFuncOptions()
                                                        .size(std::vector<int64_t>{112, 112})
                                                        .mode(torch::kBilinear)
                                                        .align_corners(false)) +
                   torch::randn({16, 3, 1, 1});
  const auto spread = [&](const std::string& norm) {
    model::BackboneOptions o;
    o.norm = norm;
    torch::manual_seed(6);
    model::SmallCnn cnn(o);
    torch::NoGradGuard g;
    const auto t = cnn->forward(img);  // [B, P, C]
    return ((t - t.mean(0)).pow(2).mean().sqrt() / t.pow(2).mean().sqrt()).item<double>();
  };
  EXPECT_LT(spread("none"), 0.1);
  EXPECT_GT(spread("group"), 0.3);

  // gcd(C, 8) groups of C channels after each convolution, in order: widths 12 and 16 give 4, 8.
  {
    model::BackboneOptions o;
    o.norm = "group";
    o.channels = {12, 16};
    model::SmallCnn cnn(o);
    std::vector<std::pair<int64_t, int64_t>> groups;
    for (const auto& mod : cnn->modules(/*include_self=*/false))
      if (const auto* gn = mod->as<torch::nn::GroupNormImpl>())
        groups.emplace_back(gn->options.num_groups(), gn->options.num_channels());
    const std::vector<std::pair<int64_t, int64_t>> want{{4, 12}, {4, 12}, {8, 16}, {8, 16}};
    EXPECT_EQ(groups, want);
  }

  // A config without the key is a model from before it; an unknown value names the field.
  auto j = c.to_json();
  j["backbone"].erase("norm");
  EXPECT_EQ(model::ModelConfig::from_json(j, "legacy").perception.backbone.norm, "none");
  j["backbone"]["norm"] = "group";
  j["backbone"]["kind"] = "dinov2";
  EXPECT_NE(test::error_of([&] {
              model::ModelConfig::from_json(j, "cfg.json");
            }).find("field 'backbone.norm' is the small CNN's: kind 'dinov2' takes none"),
            std::string::npos);
  j["backbone"]["kind"] = "small-cnn";
  j["backbone"]["norm"] = "batch";
  EXPECT_NE(test::error_of([&] {
              model::ModelConfig::from_json(j, "cfg.json");
            }).find("cfg.json: field 'backbone.norm' must be none or group"),
            std::string::npos);
}

TEST(Networks, ADroppedHandLeavesTheImageAloneInTheFusion) {
  // Modality dropout (TrainConfig::hand_drop): a row whose hand_keep is false must not depend on
  // the hand at all, every other row must be exactly the forward without the mask, and the
  // dropped row must still read the image.
  torch::manual_seed(4);
  model::GraspModel m(tiny_config(model::Variant::ImageCodebook));
  torch::NoGradGuard g;
  const auto img = torch::randn({3, 3, 32, 32}), img2 = torch::randn({3, 3, 32, 32});
  const auto h1 = torch::randn({3, 55}), h2 = torch::randn({3, 55});
  const auto keep = torch::tensor({true, false, true});
  const auto a = m->perception->forward(h1, img, {}, {}, keep);
  const auto b = m->perception->forward(h2, img, {}, {}, keep);
  const auto full = m->perception->forward(h1, img);
  for (auto f : {&model::PerceptionOutput::y, &model::PerceptionOutput::class_logits,
                 &model::PerceptionOutput::contact_logits, &model::PerceptionOutput::gamma}) {
    EXPECT_TRUE(torch::equal((a.*f)[1], (b.*f)[1]));      // the hand is gone
    EXPECT_FALSE(torch::allclose((a.*f)[0], (b.*f)[0]));  // kept rows still see it
    EXPECT_TRUE(torch::allclose((a.*f)[0], (full.*f)[0], 1e-6, 1e-6));
    EXPECT_TRUE(torch::allclose((a.*f)[2], (full.*f)[2], 1e-6, 1e-6));
  }
  const auto c = m->perception->forward(h1, img2, {}, {}, keep);
  EXPECT_FALSE(torch::allclose(a.y[1], c.y[1]));  // the dropped row reads the image
  // Without an image a dropped hand leaves nothing: refused, naming why.
  model::GraspModel ho(tiny_config(model::Variant::HandOnly));
  EXPECT_NE(test::error_of([&] {
              ho->perception->forward(h1, img, {}, {}, keep);
            }).find("hand_keep needs a variant with an image"),
            std::string::npos);
  EXPECT_THROW(m->perception->forward(h1, img, {}, {}, torch::tensor({true, false})), Error);
}

TEST(Networks, PerceptionGradientsAreSaneBehindTransposes) {
  // Regression: the fused GELU backward of LibTorch 1.13 produced ~1e30 gradients here.
  torch::manual_seed(0);
  model::GraspModel m(tiny_config(model::Variant::ImageCodebook));
  const auto out = m->perception->forward(torch::randn({8, 55}), torch::randn({8, 3, 32, 32}));
  torch::nn::functional::cross_entropy(out.class_logits, torch::zeros({8}, torch::kLong))
      .backward();
  for (const auto& kv : m->perception->named_parameters())
    if (kv.value().grad().defined()) {
      EXPECT_LT(kv.value().grad().abs().max().item<double>(), 100.0) << kv.key();
    }
  // Gelu matches the exact definition x Φ(x), by value and by finite-difference gradient.
  auto x = torch::linspace(-4, 4, 41, torch::kDouble).requires_grad_(true);
  model::Gelu g;
  const auto y = g->forward(x);
  EXPECT_LT((y - x * 0.5 * (1 + torch::erf(x / std::sqrt(2.0)))).abs().max().item<double>(), 1e-12);
  y.sum().backward();
  const auto h = 1e-6;
  const auto fd = (g->forward(x.detach() + h) - g->forward(x.detach() - h)) / (2 * h);
  EXPECT_LT((x.grad() - fd).abs().max().item<double>(), 1e-6);
}

// The folder's config.json must match the config embedded in the weights: a method edited in the
// folder keeps every tensor shape, so only this check stops a flow model sampling as diffusion.
TEST(Networks, AFolderWhoseConfigDisagreesWithItsWeightsIsRefused) {
  const auto dir = test::scratch_dir("model", "mixed");
  model::GraspModel m(tiny_config(model::Variant::ImageCodebook, model::Method::Flow));
  model::save_model(m, dir);
  EXPECT_NO_THROW(model::load_model(dir));
  auto cfg = m->config().to_json();
  // A moved model whose backbone path was edited still loads.
  cfg["backbone"]["path"] = "/elsewhere/dinov2";
  std::ofstream(dir + "/config.json") << cfg.dump(2);
  EXPECT_NO_THROW(model::load_model(dir));
  cfg["method"] = "diffusion";
  std::ofstream(dir + "/config.json") << cfg.dump(2);
  const auto e = test::error_of([&] { model::load_model(dir); });
  EXPECT_EQ(e.rfind(dir + "/config.json: disagrees with the config embedded in " + dir +
                        "/model.safetensors (at '/method': the weights were saved with "
                        "\"flow\", config.json says \"diffusion\")",
                    0),
            0u)
      << e;
}

}  // namespace
}  // namespace hgf
