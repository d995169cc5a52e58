// Cached backbone features: a frozen backbone (DINOv2) is run once per sample and its patch tokens
// are stored next to the dataset (DATA/features/<shard name>), so training does not recompute them.
// `hograspflow features --data DATA --dinov2 HF_DIR` writes them; training uses them when the
// model's backbone is dinov2 and their key (backbone folder + image size) matches.
#pragma once

#include <torch/torch.h>

#include <map>
#include <memory>
#include <string>

#include "data/shard.hpp"
#include "model/networks.hpp"

namespace hgf::train {

std::string feature_key(const model::BackboneOptions& b);  // "dinov2:<path>@<image_size>"

// Writes DIR/features/<shard>.h5 for every shard of the dataset (all splits); existing files with
// the same key and size are kept (resumable). Returns the number of samples encoded.
// `device`: where the backbone runs ("cpu" or a resolved "cuda:N"); the tokens come back to the
// host and are stored as float32 either way.
int64_t compute_features(const std::string& data_dir, const model::BackboneOptions& backbone,
                         int batch = 16, bool quiet = false, const std::string& device = "cpu");

class FeatureStore {
 public:
  // Opens DATA/features/<shard> for every shard of `ds`; each must carry `key`.
  FeatureStore(const data::Dataset& ds, const std::string& key);
  torch::Tensor tokens(int64_t i) const;  // [P, C] for dataset index i

 private:
  const data::Dataset& ds_;
  std::map<std::string, std::shared_ptr<data::FeatureShard>> shards_;
};

// ImageNet-normalised crop of a sample, [3, S, S] float.
torch::Tensor normalized_image(const data::Sample& s, int S);

}  // namespace hgf::train
