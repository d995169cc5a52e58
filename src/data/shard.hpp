// Dataset shards: HDF5 files holding a run of Samples, readable with h5py (docs/dataset.md has the
// schema). A dataset is a folder of shards plus `manifest.json`; the reader gives random access to
// the samples of one split across all shards.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "data/sample.hpp"

namespace hgf::data {

inline constexpr const char* kShardSchema = "hograspflow-shard";
inline constexpr int kShardVersion = 3;  // 3 added the estimated hand, 2 object_shape; all read

struct ShardInfo {
  std::string source = "synth";  // "synth" | "hograspnet"
  int crop_size = 224;
  std::string options_json = "{}";  // generator settings, for provenance
  // What a resumed run compares before it keeps this shard instead of remaking it (optional
  // attribute `resume`; empty: none stored). label-hograspnet stores its block's identity and
  // counts here (data/hograspnet_label.cpp); synth compares options and size instead.
  std::string resume;
};

// Writes all samples to `path` atomically (temp file + rename). Validates every sample first.
void write_shard(const std::string& path, const std::vector<Sample>& samples,
                 const ShardInfo& info);

// Per-sample float tensors stored next to a shard (e.g. cached backbone tokens): HDF5 with a
// `schema = "hograspflow-features"` attribute, `key` (what produced them) and `tokens` [N, P, C]
// float32. Written atomically; read one row at a time.
void write_feature_shard(const std::string& path, const std::vector<float>& tokens, int64_t N,
                         int64_t P, int64_t C, const std::string& key);
class FeatureShard {
 public:
  explicit FeatureShard(const std::string& path);  // validates schema and shape
  ~FeatureShard();
  int64_t size() const { return n_; }
  int64_t tokens() const { return p_; }
  int64_t dim() const { return c_; }
  const std::string& key() const { return key_; }
  std::vector<float> read(int64_t row) const;  // P * C values; thread-safe

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  int64_t n_ = 0, p_ = 0, c_ = 0;
  std::string key_;
};

// One shard, opened for random access. Checks the schema attribute, version and every dataset's
// shape when opened; a truncated or foreign file is an hgf::Error naming it.
class ShardReader {
 public:
  explicit ShardReader(const std::string& path);
  ~ShardReader();
  ShardReader(const ShardReader&) = delete;
  ShardReader& operator=(const ShardReader&) = delete;

  int64_t size() const;
  const ShardInfo& info() const;
  const std::string& path() const;
  Sample read(int64_t i) const;  // thread-safe
  // Light fields only (no images, vertices or grasps), for indexing and statistics.
  SplitTag split(int64_t i) const;
  int class_id(int64_t i) const;
  ObjectId object_id(int64_t i) const;   // Sample::object_id
  int object_instance(int64_t i) const;  // Sample::object_instance

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// A dataset folder being written (by `synth` and `label-hograspnet` alike): shards named
// shard-00000.h5, shard-00001.h5, ... in order, and DIR/manifest.json rewritten atomically after
// every shard with "complete": false until finish(), so a killed run leaves a readable prefix.
class ShardSetWriter {
 public:
  // `source` ("synth", "hograspnet") and `options` (the run's provenance) go into the manifest.
  ShardSetWriter(std::string dir, std::string source, nlohmann::json options);
  static std::string shard_name(int64_t k);
  std::string next_name() const { return shard_name(static_cast<int64_t>(shards_.size())); }
  std::string next_path() const;
  // Writes `samples` as the next shard and records it; `entry` adds fields to its manifest entry.
  void write(const std::vector<Sample>& samples, const ShardInfo& info,
             nlohmann::json entry = nlohmann::json::object());
  // Records the next shard as already on disk (a resumed run kept it).
  void keep(int64_t samples, nlohmann::json entry = nlohmann::json::object());
  void finish();  // the manifest says "complete": true
  std::vector<std::string> names() const;

 private:
  void record(int64_t samples, nlohmann::json entry, bool complete);
  std::string dir_, source_;
  nlohmann::json options_, shards_ = nlohmann::json::array();
};

// All shards listed in DIR/manifest.json (or every *.h5 in DIR, sorted, if there is none).
class Dataset {
 public:
  Dataset(const std::string& dir, const std::string& split = "all");
  int64_t size() const { return static_cast<int64_t>(rows_.size()); }
  Sample get(int64_t i) const;
  int class_id(int64_t i) const;
  ObjectId object_id(int64_t i) const;  // light fields, no sample read
  int object_instance(int64_t i) const;
  const std::string& dir() const { return dir_; }
  int crop_size() const;
  // Which shard file (name within dir) and row sample i comes from (e.g. for feature caches).
  std::pair<std::string, int64_t> location(int64_t i) const;
  std::vector<std::string> shard_files() const;  // names within dir, in order
  // Where the samples come from ("synth" | "hograspnet", ShardInfo::source of the first shard):
  // it says which hand model their vertices and regions are of.
  std::string source() const;

 private:
  // The shard and row of sample i; an error naming the dataset when i is out of range.
  std::pair<const ShardReader*, int64_t> at(int64_t i) const;
  std::string dir_;
  std::vector<std::shared_ptr<ShardReader>> shards_;
  std::vector<std::pair<int32_t, int64_t>> rows_;  // (shard, row)
  std::vector<int> class_ids_;
};

}  // namespace hgf::data
