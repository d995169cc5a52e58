// Torch tensors <-> safetensors records: the one conversion every artifact writer uses (the model,
// DINOv2 weights, training checkpoints with optimiser and EMA state).
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <string>

#include "core/safetensors.hpp"

namespace hgf::model {

// Named tensors <-> safetensors (float32/float64/int64 tensors; contiguous little-endian copies).
safetensors::Tensor to_safetensor(const torch::Tensor& t);
torch::Tensor from_safetensor(const safetensors::Tensor& t, const std::string& where);
safetensors::File state_dict(const torch::nn::Module& m);
// Copies every parameter and buffer of `m` from `f`; a missing, extra or mis-shaped tensor is an
// error naming it.
void load_state_dict(torch::nn::Module& m, const safetensors::File& f, const std::string& where);

// CRC-32 over tensor names and bytes (in name order); stored as metadata "crc32" so a flipped bit
// anywhere in the weights is caught on load.
uint32_t tensors_crc32(const safetensors::File& f);

}  // namespace hgf::model
