#include "train/features.hpp"

#include <filesystem>

#include "core/error.hpp"
#include "core/progress.hpp"

namespace hgf::train {

namespace sfs = std::filesystem;

std::string feature_key(const model::BackboneOptions& b) {
  return b.kind + ":" + b.path + "@" + std::to_string(b.image_size);
}

torch::Tensor normalized_image(const data::Sample& s, int S) {
  check(static_cast<int64_t>(s.rgb.size()) == 3LL * S * S, "normalized_image",
        "crop size mismatch");
  return model::normalize_rgb(s.rgb.data(), S);
}

int64_t compute_features(const std::string& data_dir, const model::BackboneOptions& backbone,
                         int batch, bool quiet, const std::string& device) {
  check(backbone.kind == "dinov2", "features",
        "only a frozen dinov2 backbone has cacheable features");
  check(batch >= 1, "features", "batch must be >= 1");
  const data::Dataset ds(data_dir, "all");
  model::PerceptionOptions po;
  po.backbone = backbone;
  model::Perception perception(po);
  const torch::Device dev(device);
  perception->to(dev);
  perception->eval();
  const auto key = feature_key(backbone);
  const auto out_dir = sfs::path(data_dir) / "features";
  std::error_code ec;
  sfs::create_directories(out_dir, ec);
  check(!ec, out_dir.string(), "cannot create the feature folder: " + ec.message());
  // Group dataset rows by shard.
  std::map<std::string, std::vector<int64_t>> by_shard;
  for (int64_t i = 0; i < ds.size(); ++i) by_shard[ds.location(i).first].push_back(i);
  Progress bar("features", ds.size(), "samples");
  int64_t done = 0;
  torch::NoGradGuard g;
  for (const auto& [shard, idx] : by_shard) {
    const auto path = (out_dir / shard).string();
    if (sfs::exists(path)) {
      try {
        const data::FeatureShard f(path);
        if (f.key() == key && f.size() == static_cast<int64_t>(idx.size())) {
          bar.advance(f.size(), "kept " + shard);
          continue;
        }
      } catch (const Error&) {
        // unreadable leftover: recomputed
      }
    }
    std::vector<float> all;
    int64_t P = 0, C = 0;
    for (size_t b = 0; b < idx.size(); b += static_cast<size_t>(batch)) {
      std::vector<torch::Tensor> imgs;
      for (size_t k = b; k < std::min(idx.size(), b + static_cast<size_t>(batch)); ++k)
        imgs.push_back(normalized_image(ds.get(idx[k]), ds.crop_size()));
      const auto t =
          perception->backbone_tokens(torch::stack(imgs).to(dev)).to(torch::kCPU).contiguous();
      P = t.size(1);
      C = t.size(2);
      all.insert(all.end(), t.data_ptr<float>(), t.data_ptr<float>() + t.numel());
      bar.advance(static_cast<int64_t>(imgs.size()));
    }
    // Rows follow the dataset's order within the shard, which is the shard's own row order.
    data::write_feature_shard(path, all, static_cast<int64_t>(idx.size()), P, C, key);
    done += static_cast<int64_t>(idx.size());
  }
  bar.finish();
  return done;
}

FeatureStore::FeatureStore(const data::Dataset& ds, const std::string& key) : ds_(ds) {
  const auto dir = sfs::path(ds.dir()) / "features";
  for (const auto& shard : ds.shard_files()) {
    auto f = std::make_shared<data::FeatureShard>((dir / shard).string());
    check(f->key() == key, (dir / shard).string(),
          "features were computed with '" + f->key() + "' but the model uses '" + key +
              "'; rerun `hograspflow features`");
    shards_[shard] = f;
  }
}

torch::Tensor FeatureStore::tokens(int64_t i) const {
  const auto [shard, row] = ds_.location(i);
  const auto& f = *shards_.at(shard);
  auto v = f.read(row);
  return torch::from_blob(v.data(), {f.tokens(), f.dim()}, torch::kFloat).clone();
}

}  // namespace hgf::train
