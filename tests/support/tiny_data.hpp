// The small synthetic dataset the training tests share: 24 samples of 32-pixel crops, seed 1,
// written once per test binary into `dir` (the caller's scratch folder).
#pragma once

#include <cstdint>
#include <string>

#include "data/synth.hpp"

namespace hgf::test {

inline std::string write_tiny_dataset(const std::string& dir) {
  data::SynthOptions o;
  o.crop_size = 32;
  o.antipodal.num_points = 120;
  o.antipodal.approaches = 8;
  data::SynthRunOptions r;
  r.samples = 24;
  r.seed = 1;
  r.quiet = true;
  data::run_synth(dir, o, r);
  return dir;
}

// Rendered synthetic frames for the deployment tests (ICP, infer on a sample's crop): `samples`
// samples of `crop_size`-pixel crops from `seed`, written into `dir`.
inline std::string write_rendered_frames(const std::string& dir, int64_t samples, uint64_t seed,
                                         int crop_size) {
  data::SynthOptions o;
  o.crop_size = crop_size;
  data::SynthRunOptions r;
  r.samples = samples;
  r.seed = seed;
  r.quiet = true;
  data::run_synth(dir, o, r);
  return dir;
}

}  // namespace hgf::test
