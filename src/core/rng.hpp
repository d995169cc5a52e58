// A small counter-based random source for data generation: each (seed, stream) pair gives an
// independent, platform-independent sequence (SplitMix64), so sample i of a run is the same no
// matter which thread makes it or whether the run was resumed.
#pragma once

#include <cmath>
#include <cstdint>
#include <numbers>

namespace hgf {

class Rng {
 public:
  Rng(uint64_t seed, uint64_t stream) : state_(mix(seed ^ mix(stream + 0x632be59bd9b4e019ULL))) {}
  uint64_t next() {
    state_ += 0x9e3779b97f4a7c15ULL;
    return mix(state_);
  }
  double uniform() { return static_cast<double>(next() >> 11) * 0x1.0p-53; }  // [0, 1)
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  int64_t integer(int64_t n) { return static_cast<int64_t>(uniform() * static_cast<double>(n)); }
  double normal() {  // Box-Muller; one value per call keeps the stream position simple
    const double u1 = 1.0 - uniform(), u2 = uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
  }
  // The one derivation of a random stream from a user's seed: `stream` names the purpose (one
  // tag per purpose, below), `index` the item within it (a sample, a step, a batch, a trial).
  // Distinct (stream, index) pairs give independent sequences for the same seed.
  static Rng of(uint64_t seed, uint64_t stream, uint64_t index) {
    return Rng(seed ^ stream, index);
  }
  // The same derivation when a consumer wants a seed (a LibTorch generator, an options struct).
  static uint64_t derive(uint64_t seed, uint64_t stream, uint64_t index) {
    return of(seed, stream, index).next();
  }
  static uint64_t mix(uint64_t z) {
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
  }

 private:
  uint64_t state_;
};

// Stream tags for Rng::of / Rng::derive: a short name in ASCII, so no two purposes share one.
// Datasets are frozen: a synthetic sample is stream 0 at index i + 1 and its estimated hand
// "handnois" at the same index, so the same seed keeps giving the same shards.
namespace stream {
inline constexpr uint64_t kSynthSample = 0;
inline constexpr uint64_t kHandNoise = 0x68616e646e6f6973ULL;        // "handnois"
inline constexpr uint64_t kTrainIndices = 0x747261696e696478ULL;     // "trainidx"
inline constexpr uint64_t kTrainBatch = 0x747261696e626174ULL;       // "trainbat": per step
inline constexpr uint64_t kTrainNoise = 0x747261696e6e6f69ULL;       // "trainnoi": flow/score noise
inline constexpr uint64_t kValIndices = 0x76616c5f69647873ULL;       // "val_idxs"
inline constexpr uint64_t kValBatch = 0x76616c5f62617463ULL;         // "val_batc"
inline constexpr uint64_t kValNoise = 0x76616c5f6e6f6973ULL;         // "val_nois"
inline constexpr uint64_t kBatchGrasps = 0x6261745f67727370ULL;      // "bat_grsp": labels drawn
inline constexpr uint64_t kBatchBackground = 0x6261745f626b6772ULL;  // "bat_bkgr": augmentation
inline constexpr uint64_t kBatchPhotometric = 0x6261745f70686f74ULL;  // "bat_phot": augmentation
inline constexpr uint64_t kSampler = 0x73616d706c657220ULL;           // "sampler "
inline constexpr uint64_t kEvalHands = 0x6576616c68616e64ULL;         // "evalhand": per batch
inline constexpr uint64_t kEvalPrior = 0x6576616c70726972ULL;         // "evalprir"
inline constexpr uint64_t kDepthNoise = 0x64657074686e6f69ULL;        // "depthnoi": per sample
inline constexpr uint64_t kPeer = 0x706565725f677270ULL;              // "peer_grp"
inline constexpr uint64_t kSimTrial = 0x73696d5f7472696cULL;          // "sim_tril": per trial
inline constexpr uint64_t kSimSurface = 0x73696d5f73757266ULL;        // "sim_surf"
}  // namespace stream

}  // namespace hgf
