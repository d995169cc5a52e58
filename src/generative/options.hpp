// Options of the probability paths (generative/paths.hpp), torch-free so model configs can be
// parsed (and fuzzed) without LibTorch.
#pragma once

namespace hgf::generative {

struct PriorOptions {
  double sigma_p = 1.0;  // std of the translation prior in normalised units
  double rot_eps = 0.0;  // 0: Haar-uniform rotations; > 0: IGSO(3)(rot_eps) around identity
};

struct ScoreOptions {
  double alpha_p = 1.0;  // σ_t² = α_p t (normalised units)
  double alpha_q = 2.0;  // ε_t = α_q t / 2
  double t_min = 1e-3;
};

}  // namespace hgf::generative
