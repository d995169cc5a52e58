// DINOv2 ViT (Oquab et al. 2023) in LibTorch, with the module names of Hugging Face's
// `Dinov2Model`, so a published `model.safetensors` loads by name:
//   embeddings.{cls_token, mask_token, position_embeddings, register_tokens?,
//               patch_embeddings.projection.{weight, bias}}
//   encoder.layer.<i>.{norm1, attention.attention.{query, key, value}, attention.output.dense,
//                      layer_scale1.lambda1, norm2, mlp.fc1, mlp.fc2, layer_scale2.lambda1}
//   layernorm
// Pre-norm blocks with LayerScale; the positional embeddings (trained on a square grid) are
// interpolated bicubically to the input's patch grid (any H x W divisible by the patch size).
// ViT-S/14: hidden 384, 12 layers, 6 heads; ViT-B/14: 768, 12, 12. Frozen by default.
#pragma once

#include <torch/torch.h>
#include <nlohmann/json.hpp>

#include <string>

namespace hgf::model {

struct DinoV2Config {
  int64_t hidden = 384, layers = 12, heads = 6, patch = 14, image_size = 518, registers = 0;
  double mlp_ratio = 4.0, ln_eps = 1e-6, layerscale = 1.0;
  // Hugging Face config.json keys: hidden_size, num_hidden_layers, num_attention_heads,
  // patch_size, image_size, mlp_ratio, layer_norm_eps, layerscale_value, num_register_tokens;
  // use_swiglu_ffn must be false (ViT-S/B). Errors name the file and key.
  static DinoV2Config from_hf(const nlohmann::json& j, const std::string& where);
};

class DinoV2Impl : public torch::nn::Module {
 public:
  explicit DinoV2Impl(const DinoV2Config& c);
  // image [B, 3, H, W] ImageNet-normalised, H and W multiples of the patch size ->
  // patch tokens [B, (H/p)(W/p), hidden] after the final LayerNorm (CLS and registers dropped).
  torch::Tensor forward(const torch::Tensor& image);
  // The positional embeddings of the patch tokens for a gh x gw grid, [1, gh*gw, hidden].
  torch::Tensor patch_position_embeddings(int64_t gh, int64_t gw) const;
  const DinoV2Config& config() const { return cfg_; }

 private:
  DinoV2Config cfg_;
  torch::Tensor cls_token_, mask_token_, pos_, registers_;
  torch::nn::Conv2d proj_{nullptr};
  torch::nn::ModuleList layers_{nullptr};
  torch::nn::LayerNorm norm_{nullptr};
};
TORCH_MODULE(DinoV2);

// Reads DIR/config.json + DIR/model.safetensors (HF layout; a "dinov2." prefix is accepted),
// loads every weight by name and freezes the model (eval mode, no gradients).
DinoV2 load_dinov2(const std::string& dir);

}  // namespace hgf::model
