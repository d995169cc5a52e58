#include "core/npy.hpp"

#include <zip.h>

#include <algorithm>
#include <bit>
#include <cctype>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>

#include "core/error.hpp"
#include "core/fs.hpp"
#include "core/limits.hpp"

namespace hgf::npy {

int64_t Array::numel() const {
  int64_t n = 1;
  for (const int64_t s : shape) n *= s;
  return n;
}

namespace {

constexpr int64_t kMaxElements = int64_t{1} << 31;

// Minimal reader for the header dict: keys are quoted strings, values are quoted strings,
// True/False or tuples of non-negative integers. Anything else is an error.
struct HeaderParser {
  std::string_view s;
  size_t i = 0;
  const std::string& where;

  [[noreturn]] void fail(const std::string& what) const {
    throw Error(where + ": malformed .npy header (" + what + "): " + std::string(s));
  }
  void ws() {
    while (i < s.size() && std::isspace(static_cast<unsigned char>(s[i]))) ++i;
  }
  bool eat(char c) {
    ws();
    if (i < s.size() && s[i] == c) {
      ++i;
      return true;
    }
    return false;
  }
  std::string str() {
    ws();
    if (i >= s.size() || (s[i] != '\'' && s[i] != '"')) fail("expected a quoted string");
    const char q = s[i++];
    const size_t start = i;
    while (i < s.size() && s[i] != q) ++i;
    if (i >= s.size()) fail("unterminated string");
    return std::string(s.substr(start, i++ - start));
  }
  bool boolean() {
    ws();
    if (s.substr(i, 4) == "True") return i += 4, true;
    if (s.substr(i, 5) == "False") return i += 5, false;
    fail("expected True or False");
  }
  std::vector<int64_t> tuple() {
    if (!eat('(')) fail("expected a shape tuple");
    std::vector<int64_t> out;
    while (true) {
      ws();
      if (eat(')')) break;
      if (i >= s.size() || !std::isdigit(static_cast<unsigned char>(s[i])))
        fail("expected a dimension");
      int64_t v = 0;
      while (i < s.size() && std::isdigit(static_cast<unsigned char>(s[i]))) {
        v = v * 10 + (s[i++] - '0');
        if (v > kMaxElements) fail("dimension too large");
      }
      out.push_back(v);
      ws();
      if (eat(')')) break;
      if (!eat(',')) fail("expected ',' in shape");
    }
    return out;
  }
};

struct Header {
  std::string descr;
  bool fortran = false;
  std::vector<int64_t> shape;
};

Header parse_header(std::string_view text, const std::string& where) {
  HeaderParser p{text, 0, where};
  Header h;
  bool have_descr = false, have_order = false, have_shape = false;
  if (!p.eat('{')) p.fail("expected '{'");
  while (!p.eat('}')) {
    const std::string key = p.str();
    if (!p.eat(':')) p.fail("expected ':'");
    if (key == "descr") {
      p.ws();
      if (p.i < text.size() && text[p.i] == '[')
        throw Error(where + ": structured dtypes are not supported");
      h.descr = p.str();
      have_descr = true;
    } else if (key == "fortran_order") {
      h.fortran = p.boolean();
      have_order = true;
    } else if (key == "shape") {
      h.shape = p.tuple();
      have_shape = true;
    } else {
      p.fail("unknown key '" + key + "'");
    }
    p.eat(',');
  }
  if (!have_descr || !have_order || !have_shape) p.fail("missing descr, fortran_order or shape");
  return h;
}

template <class T>
T load(const char* p, bool swap) {
  T v;
  std::memcpy(&v, p, sizeof(T));
  if (swap) {
    auto* b = reinterpret_cast<unsigned char*>(&v);
    for (size_t k = 0; k < sizeof(T) / 2; ++k) std::swap(b[k], b[sizeof(T) - 1 - k]);
  }
  return v;
}

std::string read_file(const std::string& path) {
  // The header is at most a few KB beyond the array's bytes.
  return fs::read_input_file(path, "the .npy file",
                             limits::kMaxArrayBytes + (std::size_t{1} << 20));
}

}  // namespace

Array parse(std::string_view b, const std::string& where) {
  check(b.size() >= 10 && b.substr(0, 6) == "\x93NUMPY", where,
        "not a .npy file (missing \\x93NUMPY magic)");
  const int major = static_cast<unsigned char>(b[6]);
  check(major >= 1 && major <= 3, where, "unsupported .npy version " + std::to_string(major));
  size_t hlen = 0, off = 0;
  if (major == 1) {
    hlen = static_cast<unsigned char>(b[8]) | (static_cast<unsigned char>(b[9]) << 8);
    off = 10;
  } else {
    check(b.size() >= 12, where, "truncated .npy header");
    hlen = 0;
    for (int k = 3; k >= 0; --k) hlen = (hlen << 8) | static_cast<unsigned char>(b[8 + k]);
    off = 12;
  }
  check(hlen <= b.size() - off, where,
        "truncated .npy header (header length " + std::to_string(hlen) + " exceeds the file)");
  const Header h = parse_header(b.substr(off, hlen), where);
  const std::string_view payload = b.substr(off + hlen);

  // descr: byte order ('<', '>', '|', '='), kind, size.
  const std::string& d = h.descr;
  check(d.find('O') == std::string::npos, where,
        "object arrays (pickled data) are not supported: dtype '" + d + "'");
  check(d.size() >= 3, where, "unsupported dtype '" + d + "'");
  const char order = d[0], kind = d[1];
  const std::string size_str = d.substr(2);
  check(order == '<' || order == '>' || order == '|' || order == '=', where,
        "unsupported dtype '" + d + "'");
  check(kind == 'f' || kind == 'i' || kind == 'u' || kind == 'b', where,
        "unsupported dtype '" + d + "' (expected a numeric dtype)");
  const bool valid_size = size_str == "1" || size_str == "2" || size_str == "4" || size_str == "8";
  check(valid_size, where, "unsupported dtype '" + d + "'");
  const int item = std::stoi(size_str);
  check(kind != 'f' || item == 4 || item == 8, where, "unsupported float dtype '" + d + "'");
  const bool swap = (order == '>' && std::endian::native == std::endian::little) ||
                    (order == '<' && std::endian::native == std::endian::big);

  Array a;
  a.dtype = std::string(1, kind) + size_str;
  a.shape = h.shape;
  int64_t n = 1;
  for (const int64_t s : a.shape) {
    check(s <= kMaxElements && (s == 0 || n <= kMaxElements / s), where, "array too large");
    n *= s;
  }
  const uint64_t need = static_cast<uint64_t>(n) * static_cast<uint64_t>(item);
  check(payload.size() >= need, where,
        "truncated data: shape needs " + std::to_string(need) + " bytes, file has " +
            std::to_string(payload.size()));
  a.data.resize(static_cast<size_t>(n));
  const char* p = payload.data();
  for (int64_t k = 0; k < n; ++k, p += item) {
    double v = 0;
    if (kind == 'f') {
      v = item == 4 ? static_cast<double>(load<float>(p, swap)) : load<double>(p, swap);
    } else if (kind == 'i') {
      switch (item) {
        case 1:
          v = load<int8_t>(p, false);
          break;
        case 2:
          v = load<int16_t>(p, swap);
          break;
        case 4:
          v = load<int32_t>(p, swap);
          break;
        default:
          v = static_cast<double>(load<int64_t>(p, swap));
          break;
      }
    } else {  // 'u' and 'b'
      switch (item) {
        case 1:
          v = load<uint8_t>(p, false);
          break;
        case 2:
          v = load<uint16_t>(p, swap);
          break;
        case 4:
          v = load<uint32_t>(p, swap);
          break;
        default:
          v = static_cast<double>(load<uint64_t>(p, swap));
          break;
      }
    }
    a.data[static_cast<size_t>(k)] = v;
  }
  if (h.fortran && a.shape.size() > 1) {
    // Column-major -> row-major: element with C index (i0..ik) sits at Fortran offset
    // Σ i_j Π_{m<j} s_m.
    std::vector<double> c(a.data.size());
    const size_t r = a.shape.size();
    std::vector<int64_t> idx(r, 0);
    for (int64_t k = 0; k < n; ++k) {
      int64_t f = 0, stride = 1;
      for (size_t j = 0; j < r; ++j) {
        f += idx[j] * stride;
        stride *= a.shape[j];
      }
      c[static_cast<size_t>(k)] = a.data[static_cast<size_t>(f)];
      for (size_t j = r; j-- > 0;) {
        if (++idx[j] < a.shape[j]) break;
        idx[j] = 0;
      }
    }
    a.data.swap(c);
  }
  return a;
}

Array read_npy(const std::string& path) {
  return parse(read_file(path), path);
}

std::map<std::string, Array> read_npz(const std::string& path) {
  check(std::filesystem::exists(path), path, "file not found");
  int err = 0;
  fs::check_regular_file(path, "the .npz file");
  zip_t* z = zip_open(path.c_str(), ZIP_RDONLY | ZIP_CHECKCONS, &err);
  if (z == nullptr) {
    zip_error_t ze;
    zip_error_init_with_code(&ze, err);
    const std::string msg = zip_error_strerror(&ze);
    zip_error_fini(&ze);
    throw Error(path + ": not a readable .npz (zip) archive: " + msg);
  }
  std::map<std::string, Array> out;
  try {
    const zip_int64_t n = zip_get_num_entries(z, 0);
    for (zip_int64_t k = 0; k < n; ++k) {
      zip_stat_t st;
      check(zip_stat_index(z, static_cast<zip_uint64_t>(k), 0, &st) == 0, path,
            "cannot stat archive member " + std::to_string(k));
      std::string name = st.name;
      if (name.size() < 4 || name.substr(name.size() - 4) != ".npy") continue;
      // The sizes a zip header declares are checked against the limit and against what the
      // archive really stores before the member's buffer is allocated: a 243-byte file must not
      // make us allocate the 4 GB its header claims.
      check(st.size <= limits::kMaxArrayBytes, path + ":" + name,
            "declares " + std::to_string(st.size) + " bytes, above the limit of " +
                std::to_string(limits::kMaxArrayBytes) + " per array");
      constexpr zip_uint64_t kNeed = ZIP_STAT_SIZE | ZIP_STAT_COMP_SIZE | ZIP_STAT_COMP_METHOD;
      check((st.valid & kNeed) == kNeed, path + ":" + name,
            "the archive does not state the member's sizes");
      check(st.comp_method == ZIP_CM_STORE || st.comp_method == ZIP_CM_DEFLATE, path + ":" + name,
            "compression method " + std::to_string(st.comp_method) +
                " (numpy writes stored or deflate members)");
      const bool stored = st.comp_method == ZIP_CM_STORE;
      check(stored ? st.comp_size == st.size
                   : static_cast<double>(st.size) <=
                         limits::kMaxDeflateRatio * static_cast<double>(st.comp_size) + 1024,
            path + ":" + name,
            "declares " + std::to_string(st.size) + " bytes but stores " +
                std::to_string(st.comp_size) + " (corrupt archive)");
      std::string buf(static_cast<size_t>(st.size), '\0');
      zip_file_t* f = zip_fopen_index(z, static_cast<zip_uint64_t>(k), 0);
      check(f != nullptr, path + ":" + name, std::string("cannot open member: ") + zip_strerror(z));
      const zip_int64_t got = zip_fread(f, buf.data(), st.size);
      zip_fclose(f);
      check(got == static_cast<zip_int64_t>(st.size), path + ":" + name,
            "truncated or corrupt archive member");
      const std::string key = name.substr(0, name.size() - 4);
      out.emplace(key, parse(buf, path + ":" + key));
    }
  } catch (...) {
    zip_discard(z);
    throw;
  }
  zip_discard(z);
  return out;
}

std::string to_npy_bytes(const Array& a) {
  check(static_cast<size_t>(a.numel()) == a.data.size(), "npy::to_npy_bytes",
        "data size does not match shape");
  const bool integer = !a.dtype.empty() && a.dtype[0] == 'i';
  const bool boolean = a.dtype == "b1";
  std::string shape = "(";
  for (size_t k = 0; k < a.shape.size(); ++k)
    shape += std::to_string(a.shape[k]) +
             (a.shape.size() == 1 ? "," : (k + 1 < a.shape.size() ? ", " : ""));
  shape += ")";
  std::string header = std::string("{'descr': '") + (boolean ? "|b1" : (integer ? "<i8" : "<f8")) +
                       "', 'fortran_order': False, 'shape': " + shape + ", }";
  // Pad so that magic + len + header + '\n' is a multiple of 64.
  while ((10 + header.size() + 1) % 64 != 0) header += ' ';
  header += '\n';
  std::string out = "\x93NUMPY";
  out += '\x01';
  out += '\x00';
  out += static_cast<char>(header.size() & 0xff);
  out += static_cast<char>((header.size() >> 8) & 0xff);
  out += header;
  for (const double v : a.data) {
    if (boolean) {
      out += static_cast<char>(v != 0);
      continue;
    }
    char b[8];
    if (integer) {
      const auto i = static_cast<int64_t>(v);
      std::memcpy(b, &i, 8);
    } else {
      std::memcpy(b, &v, 8);
    }
    if (std::endian::native == std::endian::big) std::reverse(b, b + 8);
    out.append(b, 8);
  }
  return out;
}

void write_npz(const std::string& path, const std::map<std::string, Array>& arrays, bool compress) {
  fs::atomic_write(path, [&](const std::string& tmp) {
    int err = 0;
    zip_t* z = zip_open(tmp.c_str(), ZIP_CREATE | ZIP_TRUNCATE, &err);
    check(z != nullptr, tmp, "cannot create zip archive");
    std::vector<std::string> blobs;
    blobs.reserve(arrays.size());
    for (const auto& [name, arr] : arrays) {
      blobs.push_back(to_npy_bytes(arr));
      zip_source_t* src = zip_source_buffer(z, blobs.back().data(), blobs.back().size(), 0);
      const zip_int64_t idx =
          src ? zip_file_add(z, (name + ".npy").c_str(), src, ZIP_FL_OVERWRITE) : -1;
      if (idx < 0) {
        if (src) zip_source_free(src);
        zip_discard(z);
        throw Error(path + ": cannot add member '" + name + "'");
      }
      zip_set_file_compression(z, static_cast<zip_uint64_t>(idx),
                               compress ? ZIP_CM_DEFLATE : ZIP_CM_STORE, 0);
    }
    check(zip_close(z) == 0, tmp, std::string("cannot write zip archive: ") + zip_strerror(z));
  });
}

}  // namespace hgf::npy
