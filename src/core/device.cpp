#include "core/device.hpp"

#include <torch/cuda.h>

#include "core/error.hpp"

namespace hgf {

int cuda_devices() {
  return torch::cuda::is_available() ? static_cast<int>(torch::cuda::device_count()) : 0;
}

std::string resolve_device(const std::string& spec, int local_rank, const std::string& what) {
  const std::string field = what + " --device";
  if (spec == "cpu") return "cpu";
  const int n = cuda_devices();
  if (spec == "auto") return n > 0 ? "cuda:" + std::to_string(local_rank % n) : "cpu";
  int index = local_rank;
  if (spec != "cuda") {
    const std::string digits = spec.rfind("cuda:", 0) == 0 ? spec.substr(5) : "";
    bool ok = !digits.empty() && digits.size() <= 4;
    for (char c : digits) ok = ok && c >= '0' && c <= '9';
    check(ok, field, "must be cpu, cuda, cuda:N or auto, got '" + spec + "'");
    index = std::stoi(digits);
  }
  check(n > 0, field,
        "'" + spec +
            "' asks for CUDA, but this LibTorch has none usable here (built without CUDA, as "
            "Debian's libtorch-dev is, or no GPU visible): build against a CUDA LibTorch with "
            "-DTorch_DIR (README, \"Newer LibTorch\"), or use --device cpu");
  check(index < n, field,
        "'" + spec + "' is GPU " + std::to_string(index) + (spec == "cuda" ? " (LOCAL_RANK)" : "") +
            ", but " + std::to_string(n) + " CUDA device" + (n == 1 ? " is" : "s are") +
            " visible (CUDA_VISIBLE_DEVICES?)");
  return "cuda:" + std::to_string(index);
}

}  // namespace hgf
