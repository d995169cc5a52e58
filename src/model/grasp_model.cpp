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

GraspModel load_model(const std::string& dir, const std::string& device) {
  const std::string cfg_path = dir + "/config.json", w_path = dir + "/model.safetensors";
  const auto j = read_json_file(
      cfg_path, "the model config (expected a folder with config.json + model.safetensors)");
  const auto cfg = ModelConfig::from_json(j, cfg_path);
  const auto f = safetensors::read_safetensors(w_path);
  // config.json must describe the network the weights were saved from: a method or variant
  // edited in the folder would otherwise load (the shapes agree) and sample the wrong maths.
  if (const auto meta = f.metadata.find("config"); meta != f.metadata.end()) {
    auto embedded = ModelConfig::from_json(parse_json(meta->second, w_path + ": metadata 'config'"),
                                           w_path + ": metadata 'config'")
                        .to_json();
    auto folder = cfg.to_json();
    // The DINOv2 folder is a path on the machine that trained; moving the model and editing it
    // is legitimate.
    embedded["backbone"].erase("path");
    folder["backbone"].erase("path");
    if (embedded != folder) {
      const auto diff = nlohmann::json::diff(embedded, folder);
      const std::string field = diff.empty() ? "" : diff[0].value("path", std::string());
      const nlohmann::json::json_pointer ptr(field);
      throw Error(cfg_path + ": disagrees with the config embedded in " + w_path + " (at '" +
                  field + "': the weights were saved with " +
                  (embedded.contains(ptr) ? embedded.at(ptr).dump() : std::string("nothing")) +
                  ", config.json says " +
                  (folder.contains(ptr) ? folder.at(ptr).dump() : std::string("nothing")) +
                  "); restore config.json or export the model again");
    }
  }
  GraspModel m(cfg);
  const auto it = f.metadata.find("crc32");
  check(it != f.metadata.end(), w_path,
        "metadata 'crc32' is missing (not written by hograspflow?)");
  check(it->second == std::to_string(tensors_crc32(f)), w_path,
        "tensor data fails its CRC-32 check (corrupt or modified file)");
  load_state_dict(*m, f, w_path);
  if (device != "cpu") m->to(torch::Device(device));
  m->eval();
  return m;
}

}  // namespace hgf::model
