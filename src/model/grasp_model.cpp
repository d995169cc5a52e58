#include "model/grasp_model.hpp"

#include <cstring>
#include <filesystem>
#include <fstream>
#include <set>

#include "core/error.hpp"
#include "core/fs.hpp"
#include "core/json_io.hpp"
#include "model/state_dict.hpp"

namespace hgf::model {

GraspModelImpl::GraspModelImpl(const ModelConfig& cfg) : cfg_(cfg) {
  cfg_.dit.cond_dim = cfg.perception.dim;
  cfg_.dit.use_gamma = cfg.perception.variant == Variant::ImageCodebook ||
                       cfg.perception.variant == Variant::ContactOracle;
  perception = register_module("perception", Perception(cfg_.perception));
  dit = register_module("dit", DiT(cfg_.dit));
  p_mean = register_buffer("norm_p_mean", torch::zeros({3}));
  p_std = register_buffer("norm_p_std", torch::ones({1}));
}

void save_model(const GraspModel& m, const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  check(!ec, dir, "cannot create the model folder: " + ec.message());
  auto f = state_dict(*m);
  f.metadata["format"] = "hograspflow-model";
  f.metadata["config"] = m->config().to_json().dump();
  f.metadata["crc32"] = std::to_string(tensors_crc32(f));
  safetensors::write_safetensors(dir + "/model.safetensors", f);
  fs::write_file_atomic(dir + "/config.json", m->config().to_json().dump(2) + "\n");
}

GraspModel load_model(const std::string& dir) {
  const std::string cfg_path = dir + "/config.json", w_path = dir + "/model.safetensors";
  const auto j = read_json_file(
      cfg_path, "the model config (expected a folder with config.json + model.safetensors)");
  GraspModel m(ModelConfig::from_json(j, cfg_path));
  const auto f = safetensors::read_safetensors(w_path);
  const auto it = f.metadata.find("crc32");
  check(it != f.metadata.end(), w_path,
        "metadata 'crc32' is missing (not written by hograspflow?)");
  check(it->second == std::to_string(tensors_crc32(f)), w_path,
        "tensor data fails its CRC-32 check (corrupt or modified file)");
  load_state_dict(*m, f, w_path);
  m->eval();
  return m;
}

}  // namespace hgf::model
