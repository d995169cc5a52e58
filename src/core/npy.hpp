// NumPy .npy / .npz files, read and written without torch (so the parser can be fuzzed alone).
// Format: "\x93NUMPY", version (1|2|3).0, a little-endian header length (2 bytes for v1, 4 for
// v2/3), then a Python-literal dict {'descr': '<f8', 'fortran_order': False, 'shape': (3, 4)}
// and the raw data. Numeric dtypes of either byte order are accepted ('b1', 'u1'-'u8',
// 'i1'-'i8', 'f4', 'f8'); object arrays (pickles) and structured dtypes are refused.
// .npz is a zip archive (stored or deflated) of "<name>.npy" members, read through libzip.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <string_view>
#include <vector>

namespace hgf::npy {

struct Array {
  std::string dtype;           // canonical kind+size as read from the file, e.g. "f8", "i4"
  std::vector<int64_t> shape;  // C order
  std::vector<double> data;    // values in C (row-major) order, converted to double
  int64_t numel() const;
};

// Parses .npy bytes. `where` names the source in error messages ("MANO_RIGHT.npz:shapedirs").
Array parse(std::string_view bytes, const std::string& where);
Array read_npy(const std::string& path);
// Every "<name>.npy" member of an .npz, keyed by name without the ".npy".
std::map<std::string, Array> read_npz(const std::string& path);

// Serialises as little-endian '<f8' ('<i8' when dtype starts with 'i', '|b1' for "b1"), C
// order, version 1.
std::string to_npy_bytes(const Array& a);
// Writes an .npz atomically (temp file + rename); `compress` selects deflate.
void write_npz(const std::string& path, const std::map<std::string, Array>& arrays,
               bool compress = false);

}  // namespace hgf::npy
