// The whole trained artifact: configuration, perception, denoiser and the translation
// normalisation, saved as `config.json` + `model.safetensors` in one folder (the only thing
// inference loads). Parameter names in the safetensors file are the module paths
// ("perception.enc.0.weight", "dit.blocks.0.ada.1.weight", ...) plus "norm.p_mean", "norm.p_std".
#pragma once

#include <torch/torch.h>
#include <nlohmann/json.hpp>

#include <string>

#include "model/config.hpp"
#include "model/networks.hpp"

namespace hgf::model {

struct Condition {
  torch::Tensor y, gamma;  // [B, D] each (gamma undefined without codebook)
};

class GraspModelImpl : public torch::nn::Module {
 public:
  explicit GraspModelImpl(const ModelConfig& cfg);
  const ModelConfig& config() const { return cfg_; }
  Perception perception{nullptr};
  DiT dit{nullptr};
  // Translation normalisation p_n = (p - p_mean) / p_std (wrist frame, metres).
  torch::Tensor p_mean, p_std;  // buffers [3], [1]
  torch::Tensor normalize(const torch::Tensor& p) const { return (p - p_mean) / p_std; }
  torch::Tensor denormalize(const torch::Tensor& p) const { return p * p_std + p_mean; }
  // Where the weights live (--device moves the whole model; core/device.hpp).
  torch::Device device() const { return p_mean.device(); }

 private:
  ModelConfig cfg_;
};
TORCH_MODULE(GraspModel);

void save_model(const GraspModel& m, const std::string& dir);  // config.json + model.safetensors
// `device`: "cpu" or a resolved "cuda:N" (core/device.hpp resolve_device); the weights are read
// on the host and moved there.
GraspModel load_model(const std::string& dir, const std::string& device = "cpu");

}  // namespace hgf::model
