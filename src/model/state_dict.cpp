#include "model/state_dict.hpp"

#include <zlib.h>

#include <cstring>
#include <set>

#include "core/error.hpp"

namespace hgf::model {

safetensors::Tensor to_safetensor(const torch::Tensor& t0) {
  const auto t = t0.detach().cpu().contiguous();
  safetensors::Tensor s;
  if (t.scalar_type() == at::kFloat)
    s.dtype = safetensors::DType::F32;
  else if (t.scalar_type() == at::kDouble)
    s.dtype = safetensors::DType::F64;
  else if (t.scalar_type() == at::kLong)
    s.dtype = safetensors::DType::I64;
  else
    throw Error("to_safetensor: unsupported dtype " + std::string(c10::toString(t.scalar_type())));
  s.shape.assign(t.sizes().begin(), t.sizes().end());
  s.bytes.assign(static_cast<const char*>(t.data_ptr()),
                 static_cast<size_t>(t.numel()) * t.element_size());
  return s;
}

torch::Tensor from_safetensor(const safetensors::Tensor& s, const std::string& where) {
  at::ScalarType st;
  switch (s.dtype) {
    case safetensors::DType::F32:
      st = at::kFloat;
      break;
    case safetensors::DType::F64:
      st = at::kDouble;
      break;
    case safetensors::DType::I64:
      st = at::kLong;
      break;
    case safetensors::DType::F16:
      st = at::kHalf;
      break;
    case safetensors::DType::BF16:
      st = at::kBFloat16;
      break;
    default:
      throw Error(where + ": dtype " + safetensors::dtype_name(s.dtype) + " is not used by models");
  }
  auto t = torch::empty(s.shape, torch::TensorOptions().dtype(st));
  std::memcpy(t.data_ptr(), s.bytes.data(), s.bytes.size());
  return t;
}

safetensors::File state_dict(const torch::nn::Module& m) {
  safetensors::File f;
  for (const auto& p : m.named_parameters(true)) f.tensors[p.key()] = to_safetensor(p.value());
  for (const auto& b : m.named_buffers(true)) f.tensors[b.key()] = to_safetensor(b.value());
  return f;
}

void load_state_dict(torch::nn::Module& m, const safetensors::File& f, const std::string& where) {
  torch::NoGradGuard g;
  std::set<std::string> used;
  auto load = [&](const std::string& name, torch::Tensor& dst) {
    auto it = f.tensors.find(name);
    check(it != f.tensors.end(), where,
          "tensor '" + name + "' is missing (a different model config?)");
    const auto src = from_safetensor(it->second, where + ": tensor '" + name + "'");
    check(
        src.sizes() == dst.sizes(), where + ": tensor '" + name + "'",
        "shape " + c10::str(src.sizes()) + " does not match the model's " + c10::str(dst.sizes()));
    check(torch::isfinite(src.to(at::kDouble)).all().item<bool>(),
          where + ": tensor '" + name + "'", "holds NaN or Inf values (corrupt weights)");
    dst.copy_(src);
    used.insert(name);
  };
  for (auto& p : m.named_parameters(true)) load(p.key(), p.value());
  for (auto& b : m.named_buffers(true)) load(b.key(), b.value());
  for (const auto& [name, t] : f.tensors)
    check(used.count(name) != 0, where,
          "tensor '" + name + "' is not part of this model (a different config?)");
}

uint32_t tensors_crc32(const safetensors::File& f) {
  uLong c = ::crc32(0L, Z_NULL, 0);
  for (const auto& [name, t] : f.tensors) {
    c = ::crc32(c, reinterpret_cast<const Bytef*>(name.data()), static_cast<uInt>(name.size()));
    c = ::crc32(c, reinterpret_cast<const Bytef*>(t.bytes.data()),
                static_cast<uInt>(t.bytes.size()));
  }
  return static_cast<uint32_t>(c);
}

}  // namespace hgf::model
