// A tiny HOGraspFlow (32-wide perception, one 32-wide DiT block, 32-pixel crops) with N(0, 0.2)
// weights from a fixed seed: big enough that its outputs depend on every input, small enough
// that the deployment and server tests run the whole pipeline in milliseconds.
#pragma once

#include <torch/torch.h>

#include "model/grasp_model.hpp"

namespace hgf::test {

inline model::GraspModel random_tiny_model() {
  model::ModelConfig c;
  c.perception.dim = 32;
  c.perception.heads = 2;
  c.perception.backbone.image_size = 32;
  c.perception.backbone.channels = {8, 16};
  c.dit.dim = 32;
  c.dit.depth = 1;
  c.dit.heads = 2;
  c = model::ModelConfig::from_json(c.to_json(), "test");
  torch::manual_seed(0);
  model::GraspModel m(c);
  torch::NoGradGuard g;
  for (auto& p : m->parameters()) p.normal_(0, 0.2);
  return m;
}

}  // namespace hgf::test
