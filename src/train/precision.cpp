#include "train/precision.hpp"

#include <ATen/autocast_mode.h>
#include <torch/version.h>

#include "core/error.hpp"

namespace hgf::train {

Precision parse_precision(const std::string& name, const std::string& where) {
  if (name == "fp32") return Precision::FP32;
  if (name == "bf16") return Precision::BF16;
  throw Error(where + ": precision '" + name + "' is not one of fp32, bf16");
}

const char* precision_name(Precision p) {
  return p == Precision::BF16 ? "bf16" : "fp32";
}

namespace {

#if TORCH_VERSION_MAJOR > 2 || (TORCH_VERSION_MAJOR == 2 && TORCH_VERSION_MINOR >= 4)
// LibTorch 2.4 and later: one setter per device type (the old ones are deprecated there).
at::DeviceType type(bool cuda) {
  return cuda ? at::kCUDA : at::kCPU;
}
bool enabled(bool cuda) {
  return at::autocast::is_autocast_enabled(type(cuda));
}
void set_enabled(bool cuda, bool on) {
  at::autocast::set_autocast_enabled(type(cuda), on);
}
at::ScalarType dtype(bool cuda) {
  return at::autocast::get_autocast_dtype(type(cuda));
}
void set_dtype(bool cuda, at::ScalarType t) {
  at::autocast::set_autocast_dtype(type(cuda), t);
}
#else
// LibTorch 1.13 to 2.3: separate CPU and CUDA ("gpu") setters.
bool enabled(bool cuda) {
  return cuda ? at::autocast::is_enabled() : at::autocast::is_cpu_enabled();
}
void set_enabled(bool cuda, bool on) {
  cuda ? at::autocast::set_enabled(on) : at::autocast::set_cpu_enabled(on);
}
at::ScalarType dtype(bool cuda) {
  return cuda ? at::autocast::get_autocast_gpu_dtype() : at::autocast::get_autocast_cpu_dtype();
}
void set_dtype(bool cuda, at::ScalarType t) {
  cuda ? at::autocast::set_autocast_gpu_dtype(t) : at::autocast::set_autocast_cpu_dtype(t);
}
#endif

}  // namespace

AutocastScope::AutocastScope(Precision p, bool cuda) : active_(p == Precision::BF16), cuda_(cuda) {
  if (!active_) return;
  was_enabled_ = enabled(cuda_);
  was_dtype_ = static_cast<int>(dtype(cuda_));
  set_enabled(cuda_, true);
  set_dtype(cuda_, at::kBFloat16);
  at::autocast::increment_nesting();
}

AutocastScope::~AutocastScope() {
  if (!active_) return;
  // The cast cache holds a bf16 copy of each weight for the scope's lifetime (the weights change
  // every step, so it must not outlive the step's forward pass).
  if (at::autocast::decrement_nesting() == 0) at::autocast::clear_cache();
  set_enabled(cuda_, was_enabled_);
  set_dtype(cuda_, static_cast<at::ScalarType>(was_dtype_));
}

}  // namespace hgf::train
