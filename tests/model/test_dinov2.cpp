// DINOv2 in the Hugging Face layout: a tiny random checkpoint written here (config.json +
// model.safetensors with the published key names) is loaded by name, and its forward pass is
// compared with a reference computation written out below with plain tensor maths.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "core/error.hpp"
#include "core/safetensors.hpp"
#include "data/synth.hpp"
#include "model/dinov2.hpp"
#include "model/grasp_model.hpp"
#include "model/state_dict.hpp"
#include "train/trainer.hpp"

namespace hgf::model {
namespace {

namespace sfs = std::filesystem;

struct Tiny {
  std::string dir;
  std::map<std::string, torch::Tensor> w;
};

// hidden 8, 1 layer, 2 heads, patch 2, trained grid 4 x 4 (image 8), one register token.
Tiny write_tiny() {
  Tiny t;
  t.dir = (sfs::temp_directory_path() / ("hgf_dino_" + std::to_string(::getpid()))).string();
  sfs::create_directories(t.dir);
  const int64_t D = 8, H = 32;
  torch::manual_seed(11);
  auto r = [](std::vector<int64_t> s) { return torch::randn(s) * 0.3; };
  t.w = {{"embeddings.cls_token", r({1, 1, D})},
         {"embeddings.mask_token", torch::zeros({1, D})},
         {"embeddings.register_tokens", r({1, 1, D})},
         {"embeddings.position_embeddings", r({1, 17, D})},
         {"embeddings.patch_embeddings.projection.weight", r({D, 3, 2, 2})},
         {"embeddings.patch_embeddings.projection.bias", r({D})},
         {"layernorm.weight", 1 + r({D})},
         {"layernorm.bias", r({D})}};
  const std::string L = "encoder.layer.0.";
  for (const char* n : {"attention.attention.query", "attention.attention.key",
                        "attention.attention.value", "attention.output.dense"}) {
    t.w[L + n + ".weight"] = r({D, D});
    t.w[L + n + ".bias"] = r({D});
  }
  t.w[L + "norm1.weight"] = 1 + r({D});
  t.w[L + "norm1.bias"] = r({D});
  t.w[L + "norm2.weight"] = 1 + r({D});
  t.w[L + "norm2.bias"] = r({D});
  t.w[L + "mlp.fc1.weight"] = r({H, D});
  t.w[L + "mlp.fc1.bias"] = r({H});
  t.w[L + "mlp.fc2.weight"] = r({D, H});
  t.w[L + "mlp.fc2.bias"] = r({D});
  t.w[L + "layer_scale1.lambda1"] = r({D});
  t.w[L + "layer_scale2.lambda1"] = r({D});
  safetensors::File f;
  for (const auto& [k, v] : t.w) f.tensors["dinov2." + k] = to_safetensor(v.to(torch::kFloat));
  safetensors::write_safetensors(t.dir + "/model.safetensors", f);
  std::ofstream(t.dir + "/config.json") << nlohmann::json({{"model_type", "dinov2"},
                                                           {"hidden_size", D},
                                                           {"num_hidden_layers", 1},
                                                           {"num_attention_heads", 2},
                                                           {"patch_size", 2},
                                                           {"image_size", 8},
                                                           {"mlp_ratio", 4},
                                                           {"layer_norm_eps", 1e-6},
                                                           {"layerscale_value", 1.0},
                                                           {"num_register_tokens", 1},
                                                           {"use_swiglu_ffn", false}})
                                               .dump();
  return t;
}

torch::Tensor ln(const torch::Tensor& x, const torch::Tensor& w, const torch::Tensor& b) {
  const auto m = x.mean(-1, true), v = (x - m).pow(2).mean(-1, true);
  return (x - m) / (v + 1e-6).sqrt() * w + b;
}

TEST(DinoV2, LoadsHuggingFaceLayoutAndMatchesAReferenceBlock) {
  const auto t = write_tiny();
  auto m = load_dinov2(t.dir);
  for (const auto& p : m->parameters()) EXPECT_FALSE(p.requires_grad());
  // A non-square 6 x 10 image: a 3 x 5 patch grid, positional embeddings interpolated from 4 x 4.
  const auto img = torch::randn({2, 3, 6, 10});
  const auto out = m->forward(img);
  ASSERT_EQ(out.sizes(), (std::vector<int64_t>{2, 15, 8}));
  EXPECT_EQ(m->patch_position_embeddings(3, 5).sizes(), (std::vector<int64_t>{1, 15, 8}));
  EXPECT_TRUE(
      torch::allclose(m->patch_position_embeddings(4, 4),
                      t.w.at("embeddings.position_embeddings").narrow(1, 1, 16).to(torch::kFloat)));

  // Reference: patchify by hand, one pre-norm block with LayerScale, final LayerNorm.
  auto W = [&](const std::string& k) { return t.w.at(k).to(torch::kFloat); };
  const auto P = img.unfold(2, 2, 2).unfold(3, 2, 2);  // [2, 3, 3, 5, 2, 2]
  const auto patches = P.permute({0, 2, 3, 1, 4, 5}).reshape({2, 15, 12});
  auto x = patches.matmul(W("embeddings.patch_embeddings.projection.weight").reshape({8, 12}).t()) +
           W("embeddings.patch_embeddings.projection.bias");
  x = x + m->patch_position_embeddings(3, 5);
  const auto cls = W("embeddings.cls_token") + W("embeddings.position_embeddings").narrow(1, 0, 1);
  x = torch::cat({cls.expand({2, 1, 8}), W("embeddings.register_tokens").expand({2, 1, 8}), x},
                 1);  // [2, 17, 8]
  const std::string L = "encoder.layer.0.";
  auto lin = [&](const torch::Tensor& a, const std::string& n) {
    return a.matmul(W(L + n + ".weight").t()) + W(L + n + ".bias");
  };
  const auto h = ln(x, W(L + "norm1.weight"), W(L + "norm1.bias"));
  std::vector<torch::Tensor> heads;
  for (int hd = 0; hd < 2; ++hd) {
    auto sl = [&](const torch::Tensor& a) { return a.narrow(2, hd * 4, 4); };
    const auto q = sl(lin(h, "attention.attention.query")),
               k = sl(lin(h, "attention.attention.key")),
               v = sl(lin(h, "attention.attention.value"));
    heads.push_back(torch::softmax(q.matmul(k.transpose(1, 2)) / 2.0, -1).matmul(v));
  }
  x = x + lin(torch::cat(heads, 2), "attention.output.dense") * W(L + "layer_scale1.lambda1");
  const auto u = lin(ln(x, W(L + "norm2.weight"), W(L + "norm2.bias")), "mlp.fc1");
  const auto g = 0.5 * u * (1 + torch::erf(u / std::sqrt(2.0)));
  x = x + (g.matmul(W(L + "mlp.fc2.weight").t()) + W(L + "mlp.fc2.bias")) *
              W(L + "layer_scale2.lambda1");
  const auto ref = ln(x, W("layernorm.weight"), W("layernorm.bias")).narrow(1, 2, 15);
  EXPECT_LT((out - ref).abs().max().item<float>(), 1e-5);

  EXPECT_THROW(m->forward(torch::randn({1, 3, 7, 8})), Error);  // not a multiple of the patch
}

TEST(DinoV2, MissingOrMisShapedWeightsAndBadConfigsAreNamed) {
  const auto t = write_tiny();
  auto f = safetensors::read_safetensors(t.dir + "/model.safetensors");
  f.tensors.erase("dinov2.layernorm.bias");
  const auto bad = t.dir + "_bad";
  sfs::create_directories(bad);
  sfs::copy_file(t.dir + "/config.json", bad + "/config.json",
                 sfs::copy_options::overwrite_existing);
  safetensors::write_safetensors(bad + "/model.safetensors", f);
  try {
    load_dinov2(bad);
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("layernorm.bias"), std::string::npos) << e.what();
  }
  EXPECT_THROW(DinoV2Config::from_hf({{"hidden_size", 10}, {"num_attention_heads", 3}}, "c.json"),
               Error);
  EXPECT_THROW(DinoV2Config::from_hf({{"use_swiglu_ffn", true}}, "c.json"), Error);
  // As the perception backbone (frozen): its tokens flow into the adapter; gradients stop there.
  PerceptionOptions po;
  po.dim = 16;
  po.backbone.kind = "dinov2";
  po.backbone.path = t.dir;
  po.backbone.image_size = 8;
  Perception p(po);
  const auto out = p->forward(torch::randn({2, 55}), torch::randn({2, 3, 12, 12}));
  EXPECT_EQ(out.y.sizes(), (std::vector<int64_t>{2, 16}));
  out.class_logits.sum().backward();
  for (const auto& kv : p->named_parameters())
    if (kv.key().rfind("dino.", 0) == 0) {
      EXPECT_FALSE(kv.value().grad().defined()) << kv.key();
    }
  po.backbone.image_size = 13;
  EXPECT_THROW(Perception{po}, Error);
}

TEST(DinoV2, CachedFeaturesEqualTheBackboneAndTrainingUsesThem) {
  const auto t = write_tiny();
  const auto data =
      (sfs::temp_directory_path() / ("hgf_dino_data_" + std::to_string(::getpid()))).string();
  sfs::remove_all(data);
  data::SynthOptions so;
  so.crop_size = 16;
  so.antipodal.num_points = 100;
  so.antipodal.approaches = 8;
  data::SynthRunOptions r;
  r.samples = 10;
  r.shard_size = 6;
  data::run_synth(data, so, r);
  BackboneOptions b;
  b.kind = "dinov2";
  b.path = t.dir;
  b.image_size = 8;
  EXPECT_EQ(train::compute_features(data, b, 4, true), 10);
  EXPECT_EQ(train::compute_features(data, b, 4, true), 0);  // both shards kept
  const data::Dataset ds(data, "train");
  const train::FeatureStore store(ds, train::feature_key(b));
  PerceptionOptions po;
  po.dim = 16;
  po.backbone = b;
  Perception p(po);
  torch::NoGradGuard g;
  for (int64_t i = 0; i < ds.size(); ++i) {
    const auto img = train::normalized_image(ds.get(i), ds.crop_size()).unsqueeze(0);
    EXPECT_TRUE(torch::allclose(store.tokens(i), p->backbone_tokens(img)[0], 1e-6, 1e-6)) << i;
  }
  const auto withimg = train::make_batch(ds, {0, 1}, 1, 2, true);
  const auto cached = train::make_batch(ds, {0, 1}, 1, 2, true, &store);
  EXPECT_FALSE(cached.image.defined());
  const auto o1 = p->forward(withimg.hand, withimg.image),
             o2 = p->forward(cached.hand, {}, {}, cached.tokens);
  EXPECT_TRUE(torch::allclose(o1.y, o2.y, 1e-5, 1e-5));
  // A different backbone key is refused with a message naming the fix.
  EXPECT_THROW(train::FeatureStore(ds, "dinov2:elsewhere@224"), Error);
  // Cached tokens cannot be augmented: a run that would read them refuses either augmentation,
  // naming it, before it trains.
  for (const char* name : {"background_augment", "photometric_augment"}) {
    train::TrainConfig cfg;
    cfg.model.perception.backbone = b;
    cfg.steps = 1;
    cfg.batch = 2;
    (std::string(name) == "background_augment" ? cfg.background_augment : cfg.photometric_augment) =
        0.5;
    const auto out = data + "_run_" + name;
    sfs::remove_all(out);
    try {
      train::train(cfg, data, out, true);
      ADD_FAILURE() << name << " was accepted with cached tokens";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(std::string(name) + " needs the images"),
                std::string::npos)
          << e.what();
    }
    sfs::remove_all(out);
  }
}

}  // namespace
}  // namespace hgf::model
