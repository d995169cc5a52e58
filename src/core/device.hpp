// Where a command's tensors live (--device). Kept as a string ("cpu", "cuda:N") so that headers
// stay free of LibTorch; torch::Device(string) reads it where tensors are made.
#pragma once

#include <string>

namespace hgf {

// Resolves --device: "cpu"; "cuda:N"; "cuda" = the process's own GPU, cuda:<local_rank> (one
// rank per device, as torchrun and srun start them); "auto" = that GPU when this LibTorch has
// CUDA and a device is visible, else "cpu". Asking for CUDA where there is none, or for a device
// index that is not visible, is an hgf::Error naming `what` and the way out (a CUDA LibTorch
// through -DTorch_DIR, README "Newer LibTorch"). Returns "cpu" or "cuda:N".
std::string resolve_device(const std::string& spec, int local_rank, const std::string& what);

// Whether this LibTorch can run CUDA here, and how many devices it sees (0 without CUDA).
int cuda_devices();

}  // namespace hgf
