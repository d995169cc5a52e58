// safetensors (Hugging Face): an 8-byte little-endian header length N, N bytes of UTF-8 JSON
// {name: {dtype, shape, data_offsets: [begin, end]}, "__metadata__": {str: str}}, then the byte
// buffer. Torch-free byte-level reader/writer, so its fuzz target builds without LibTorch; the
// reader checks everything the format promises (see read_safetensors) and names file and tensor.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace hgf::safetensors {

enum class DType { F64, F32, F16, BF16, I64, I32, I16, I8, U8, BOOL };
size_t dtype_size(DType d);
const char* dtype_name(DType d);  // "F32", ...

struct Tensor {
  DType dtype = DType::F32;
  std::vector<int64_t> shape;
  std::string bytes;  // little-endian, row-major
  int64_t numel() const;
};

struct File {
  std::map<std::string, Tensor> tensors;
  std::map<std::string, std::string> metadata;
};

inline constexpr uint64_t kMaxHeader = 100u << 20;  // the reference implementation's cap

// Validates: header length within the file and the 100 MB cap; JSON object; unique keys; known
// dtypes; non-negative shapes whose element count x dtype size equals the byte range; offsets
// inside the buffer, sorted, contiguous, non-overlapping and covering it exactly; string metadata.
File parse_safetensors(const std::string& bytes, const std::string& where);
File read_safetensors(const std::string& path);
std::string to_bytes(const File& f);
void write_safetensors(const std::string& path, const File& f);  // atomic

}  // namespace hgf::safetensors
