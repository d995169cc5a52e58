// Mixed precision for training's forward passes (DataParallelOptions::precision): PyTorch's
// autocast, which runs the matrix products and convolutions in bfloat16 and keeps reductions,
// losses and the normalisations it lists in float32; the weights, their gradients and the
// optimiser state stay float32. This file's .cpp is the only one that calls autocast, whose
// C++ API changed in LibTorch 2.4 (per-device setters).
#pragma once

#include <string>

namespace hgf::train {

enum class Precision { FP32, BF16 };

// "fp32" or "bf16"; anything else is an error naming `where` and the choices.
Precision parse_precision(const std::string& name, const std::string& where);
const char* precision_name(Precision p);

// While alive, the calling thread's forward operations on the CPU (`cuda` false) or on CUDA
// devices run under bf16 autocast; FP32 does nothing. Restores the previous state and frees
// autocast's cast cache (the weights' bf16 copies) when the outermost scope ends.
class AutocastScope {
 public:
  AutocastScope(Precision p, bool cuda);
  ~AutocastScope();
  AutocastScope(const AutocastScope&) = delete;
  AutocastScope& operator=(const AutocastScope&) = delete;

 private:
  bool active_ = false, cuda_ = false, was_enabled_ = false;
  int was_dtype_ = 0;
};

}  // namespace hgf::train
