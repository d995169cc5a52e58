// The model's configuration (config.json of a model folder, the "model" block of a training
// config): method, perception variant, backbone, DiT and path options. Torch-free, so the parser
// is fuzzed alone (fuzz/targets/fuzz_model_config.cpp); the modules live in networks.hpp.
#pragma once

#include <nlohmann/json.hpp>

#include <cstdint>
#include <string>
#include <vector>

#include "generative/options.hpp"
#include "hand/layout.hpp"

namespace hgf::model {

enum class Variant { HandOnly, Image, ImageCodebook, ContactOracle };
// hand-only | image | image+codebook | contact-oracle; `where` names the field in the error.
Variant parse_variant(const std::string& s, const std::string& where = "variant");
std::string variant_name(Variant v);

struct BackboneOptions {
  std::string kind = "small-cnn";  // small-cnn (trainable from scratch) | dinov2 (frozen)
  int64_t image_size = 112;        // crops are resized to this before the backbone
  std::string path;                // dinov2: Hugging Face folder (config.json + model.safetensors)
  std::vector<int64_t> channels{32, 64, 96, 128};  // small-cnn: one stride-2 stage each
  // small-cnn: "group" puts a GroupNorm (gcd(C, 8) groups) after every convolution; "none" (every
  // model before the switch, the default of a config without the key) has none, and at
  // LibTorch's default initialisation its tokens are mostly the biases' response: they differ
  // between images by ~4 % of their size (tests/model/test_model.cpp; docs/results/image-probe).
  std::string norm = "none";
};

struct PerceptionOptions {
  Variant variant = Variant::ImageCodebook;
  int64_t dim = 128;  // D
  int64_t heads = 4;  // fusion self-attention heads
  int64_t num_vertices = hand::kNumVerts;
  int64_t num_classes = 33;
  BackboneOptions backbone;
  // The taxonomy head f_gr: "mlp" (the paper: Linear(D, 2D), GELU, Linear(2D, K)) or "linear"
  // (one Linear(D, K), this project's first choice).
  // Default = what a config without the key means (model folders written before the switch):
  // one value whichever way a config is built; configs/small.json states the paper's.
  std::string taxonomy_head = "linear";
  // The contact oracle's conditioning: "paper" (y = f_enc(θ, β, c), the image branch removed, as
  // the paper defines it) or "image" (c concatenated to [θ, β] and the image branch kept).
  std::string oracle_conditioning = "image";  // default: as taxonomy_head's
  bool uses_image() const {  // whether the perception reads the image (or cached tokens)
    return variant != Variant::HandOnly &&
           !(variant == Variant::ContactOracle && oracle_conditioning == "paper");
  }
};

struct DiTOptions {
  int64_t dim = 128;
  int64_t depth = 4;
  int64_t heads = 4;
  int64_t mlp_ratio = 4;
  int64_t cond_dim = 128;     // D of y and γ̂
  bool use_gamma = true;      // condition on γ̂ (image+codebook, contact-oracle)
  static DiTOptions small();  // CPU inference: dim 128, depth 4, heads 4
  static DiTOptions base();   // GPU training: dim 384, depth 8, heads 6
};

enum class Method { Flow, Diffusion };  // HOGraspFlow | HOGraspDiff
Method parse_method(const std::string& s, const std::string& where = "method");  // flow | diffusion
std::string method_name(Method m);

struct ModelConfig {
  Method method = Method::Flow;
  PerceptionOptions perception;
  DiTOptions dit;
  generative::PriorOptions prior;
  generative::FlowOptions flow;        // HOGraspFlow's path (decoupled; or the SE(3)-coupled test)
  generative::ScoreOptions score;      // HOGraspDiff's noise, target and coupling
  std::string t_schedule = "uniform";  // flow training times: uniform | logit-normal (σ = 1)
  nlohmann::json to_json() const;
  // Every key optional with the defaults above; unknown keys and wrong types are errors naming
  // the key (`where` is the file).
  static ModelConfig from_json(const nlohmann::json& j, const std::string& where);
};

}  // namespace hgf::model
