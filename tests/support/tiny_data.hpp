// The small synthetic dataset the training tests share: 24 samples of 32-pixel crops, seed 1,
// written once per test binary into `dir` (the caller's scratch folder).
#pragma once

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

}  // namespace hgf::test
