// The smallest model configuration the network and training tests build (32-wide, two DiT
// blocks, 32-pixel crops), passed through the strict config parser like a user's file.
#pragma once

#include "model/config.hpp"

namespace hgf::test {

inline model::ModelConfig tiny_config(model::Variant v, model::Method m = model::Method::Flow) {
  model::ModelConfig c;
  c.method = m;
  c.perception.variant = v;
  c.perception.dim = 32;
  c.perception.heads = 4;
  c.perception.backbone.image_size = 32;
  c.perception.backbone.channels = {8, 16};
  c.dit.dim = 32;
  c.dit.depth = 2;
  c.dit.heads = 4;
  return model::ModelConfig::from_json(c.to_json(), "tiny");
}

}  // namespace hgf::test
