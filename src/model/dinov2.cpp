#include "model/dinov2.hpp"

#include <cmath>
#include <fstream>

#include "core/error.hpp"
#include "core/json_io.hpp"
#include "core/safetensors.hpp"
#include "model/grasp_model.hpp"
#include "model/networks.hpp"
#include "model/state_dict.hpp"

namespace hgf::model {

namespace nn = torch::nn;

DinoV2Config DinoV2Config::from_hf(const nlohmann::json& j, const std::string& where) {
  check(j.is_object(), where, "config must be a JSON object");
  DinoV2Config c;
  auto get = [&](const char* key, auto& v) { json_get(j, key, v, where); };
  get("hidden_size", c.hidden);
  get("num_hidden_layers", c.layers);
  get("num_attention_heads", c.heads);
  get("patch_size", c.patch);
  get("image_size", c.image_size);
  get("mlp_ratio", c.mlp_ratio);
  get("layer_norm_eps", c.ln_eps);
  get("layerscale_value", c.layerscale);
  get("num_register_tokens", c.registers);
  bool swiglu = false;
  get("use_swiglu_ffn", swiglu);
  check(!swiglu, where,
        "field 'use_swiglu_ffn': SwiGLU (ViT-g) is not supported; use ViT-S/14 or ViT-B/14");
  check(c.hidden > 0 && c.heads > 0 && c.hidden % c.heads == 0, where,
        "field 'hidden_size' must be a positive multiple of 'num_attention_heads'");
  check(c.layers >= 1 && c.patch >= 1 && c.image_size >= c.patch && c.image_size % c.patch == 0,
        where, "fields 'num_hidden_layers', 'patch_size', 'image_size' are inconsistent");
  check(c.registers >= 0 && c.mlp_ratio > 0, where,
        "fields 'num_register_tokens', 'mlp_ratio' out of range");
  return c;
}

namespace {

struct LayerScaleImpl : nn::Module {
  explicit LayerScaleImpl(int64_t d, double v) {
    lambda1 = register_parameter("lambda1", torch::full({d}, v));
  }
  torch::Tensor lambda1;
};
TORCH_MODULE(LayerScale);

struct HfSelfAttentionImpl : nn::Module {  // HF: attention.attention.{query,key,value}
  explicit HfSelfAttentionImpl(int64_t d) {
    query = register_module("query", nn::Linear(d, d));
    key = register_module("key", nn::Linear(d, d));
    value = register_module("value", nn::Linear(d, d));
  }
  nn::Linear query{nullptr}, key{nullptr}, value{nullptr};
};
TORCH_MODULE(HfSelfAttention);

struct HfOutputImpl : nn::Module {  // HF: attention.output.dense
  explicit HfOutputImpl(int64_t d) { dense = register_module("dense", nn::Linear(d, d)); }
  nn::Linear dense{nullptr};
};
TORCH_MODULE(HfOutput);

struct HfAttentionImpl : nn::Module {
  explicit HfAttentionImpl(int64_t d) {
    attention = register_module("attention", HfSelfAttention(d));
    output = register_module("output", HfOutput(d));
  }
  HfSelfAttention attention{nullptr};
  HfOutput output{nullptr};
};
TORCH_MODULE(HfAttention);

struct HfMlpImpl : nn::Module {
  HfMlpImpl(int64_t d, int64_t h) {
    fc1 = register_module("fc1", nn::Linear(d, h));
    fc2 = register_module("fc2", nn::Linear(h, d));
  }
  nn::Linear fc1{nullptr}, fc2{nullptr};
};
TORCH_MODULE(HfMlp);

struct BlockImpl : nn::Module {
  BlockImpl(const DinoV2Config& c) : heads(c.heads) {
    norm1 = register_module("norm1", nn::LayerNorm(nn::LayerNormOptions({c.hidden}).eps(c.ln_eps)));
    attention = register_module("attention", HfAttention(c.hidden));
    layer_scale1 = register_module("layer_scale1", LayerScale(c.hidden, c.layerscale));
    norm2 = register_module("norm2", nn::LayerNorm(nn::LayerNormOptions({c.hidden}).eps(c.ln_eps)));
    mlp = register_module(
        "mlp", HfMlp(c.hidden, static_cast<int64_t>(std::llround(c.hidden * c.mlp_ratio))));
    layer_scale2 = register_module("layer_scale2", LayerScale(c.hidden, c.layerscale));
  }
  torch::Tensor forward(const torch::Tensor& x) {
    const int64_t B = x.size(0), T = x.size(1), D = x.size(2), hd = D / heads;
    const auto h = norm1->forward(x);
    auto split = [&](nn::Linear& l) {
      return l->forward(h).reshape({B, T, heads, hd}).transpose(1, 2);
    };
    const auto q = split(attention->attention->query), k = split(attention->attention->key),
               v = split(attention->attention->value);
    const auto a =
        torch::softmax(q.matmul(k.transpose(-2, -1)) / std::sqrt(static_cast<double>(hd)), -1);
    const auto o =
        attention->output->dense->forward(a.matmul(v).transpose(1, 2).reshape({B, T, D}));
    auto y = x + o * layer_scale1->lambda1;
    const auto m = mlp->fc2->forward(Gelu()->forward(mlp->fc1->forward(norm2->forward(y))));
    return y + m * layer_scale2->lambda1;
  }
  int64_t heads;
  nn::LayerNorm norm1{nullptr}, norm2{nullptr};
  HfAttention attention{nullptr};
  LayerScale layer_scale1{nullptr}, layer_scale2{nullptr};
  HfMlp mlp{nullptr};
};
TORCH_MODULE(Block);

struct PatchEmbeddingsImpl : nn::Module {
  PatchEmbeddingsImpl(int64_t d, int64_t p) {
    projection = register_module("projection", nn::Conv2d(nn::Conv2dOptions(3, d, p).stride(p)));
  }
  nn::Conv2d projection{nullptr};
};
TORCH_MODULE(PatchEmbeddings);

struct EmbeddingsImpl : nn::Module {
  explicit EmbeddingsImpl(const DinoV2Config& c) {
    const int64_t g = c.image_size / c.patch;
    cls_token = register_parameter("cls_token", torch::randn({1, 1, c.hidden}) * 0.02);
    mask_token = register_parameter("mask_token", torch::zeros({1, c.hidden}));
    position_embeddings =
        register_parameter("position_embeddings", torch::randn({1, 1 + g * g, c.hidden}) * 0.02);
    if (c.registers > 0)
      register_tokens =
          register_parameter("register_tokens", torch::zeros({1, c.registers, c.hidden}));
    patch_embeddings = register_module("patch_embeddings", PatchEmbeddings(c.hidden, c.patch));
  }
  torch::Tensor cls_token, mask_token, position_embeddings, register_tokens;
  PatchEmbeddings patch_embeddings{nullptr};
};
TORCH_MODULE(Embeddings);

struct EncoderImpl : nn::Module {
  explicit EncoderImpl(const DinoV2Config& c) {
    layer = register_module("layer", nn::ModuleList());
    for (int64_t i = 0; i < c.layers; ++i) layer->push_back(Block(c));
  }
  nn::ModuleList layer{nullptr};
};
TORCH_MODULE(Encoder);

}  // namespace

DinoV2Impl::DinoV2Impl(const DinoV2Config& c) : cfg_(c) {
  auto emb = register_module("embeddings", Embeddings(c));
  auto enc = register_module("encoder", Encoder(c));
  norm_ =
      register_module("layernorm", nn::LayerNorm(nn::LayerNormOptions({c.hidden}).eps(c.ln_eps)));
  cls_token_ = emb->cls_token;
  mask_token_ = emb->mask_token;
  pos_ = emb->position_embeddings;
  registers_ = emb->register_tokens;
  proj_ = emb->patch_embeddings->projection;
  layers_ = enc->layer;
}

torch::Tensor DinoV2Impl::patch_position_embeddings(int64_t gh, int64_t gw) const {
  const int64_t n = pos_.size(1) - 1,
                g = static_cast<int64_t>(std::llround(std::sqrt(static_cast<double>(n))));
  check(g * g == n, "DinoV2", "position_embeddings do not hold a square grid");
  auto patch = pos_.narrow(1, 1, n);
  if (gh == g && gw == g) return patch;
  const auto grid = patch.reshape({1, g, g, cfg_.hidden}).permute({0, 3, 1, 2});
  const auto r =
      torch::nn::functional::interpolate(grid, torch::nn::functional::InterpolateFuncOptions()
                                                   .size(std::vector<int64_t>{gh, gw})
                                                   .mode(torch::kBicubic)
                                                   .align_corners(false));
  return r.permute({0, 2, 3, 1}).reshape({1, gh * gw, cfg_.hidden});
}

torch::Tensor DinoV2Impl::forward(const torch::Tensor& image) {
  check(image.dim() == 4 && image.size(1) == 3, "DinoV2", "image must be [B, 3, H, W]");
  const int64_t B = image.size(0), p = cfg_.patch;
  check(image.size(2) % p == 0 && image.size(3) % p == 0, "DinoV2",
        "image height and width must be multiples of the patch size " + std::to_string(p));
  const int64_t gh = image.size(2) / p, gw = image.size(3) / p;
  const auto patches = proj_->forward(image).flatten(2).transpose(1, 2);  // [B, gh*gw, D]
  const auto cls = cls_token_.expand({B, 1, cfg_.hidden}) + pos_.narrow(1, 0, 1);
  std::vector<torch::Tensor> parts = {cls};
  if (cfg_.registers > 0) parts.push_back(registers_.expand({B, cfg_.registers, cfg_.hidden}));
  parts.push_back(patches + patch_position_embeddings(gh, gw));
  auto x = torch::cat(parts, 1);  // HF order: CLS, registers, patches
  for (const auto& l : *layers_) x = l->as<Block>()->forward(x);
  x = norm_->forward(x);
  return x.narrow(1, 1 + cfg_.registers, gh * gw);
}

DinoV2 load_dinov2(const std::string& dir) {
  const std::string cfg_path = dir + "/config.json", w = dir + "/model.safetensors";
  const auto j = read_json_file(cfg_path, "DINOv2 config (expected a Hugging Face model folder)");
  DinoV2 m(DinoV2Config::from_hf(j, cfg_path));
  auto f = safetensors::read_safetensors(w);
  safetensors::File g;
  for (auto& [name, t] : f.tensors) {
    std::string n = name.rfind("dinov2.", 0) == 0 ? name.substr(7) : name;
    if (n.rfind("pooler.", 0) == 0) continue;
    g.tensors[n] = std::move(t);
  }
  // Checkpoints store F16/BF16 or F32; the model computes in F32.
  for (auto& [name, t] : g.tensors)
    if (t.dtype == safetensors::DType::F16 || t.dtype == safetensors::DType::BF16)
      t = to_safetensor(from_safetensor(t, w + ": tensor '" + name + "'").to(torch::kFloat));
  load_state_dict(*m, g, w);
  m->eval();
  for (auto& p : m->parameters()) p.set_requires_grad(false);
  return m;
}

}  // namespace hgf::model
