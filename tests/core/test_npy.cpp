// .npy/.npz: hand-built byte streams for every header variant, and the errors for broken ones.
#include "core/npy.hpp"

#include <gtest/gtest.h>
#include <zip.h>

#include <cstring>
#include <filesystem>
#include <fstream>

#include "core/error.hpp"

namespace hgf {
namespace {

std::string tmpdir() {
  auto d = std::filesystem::temp_directory_path() / ("hgf_npy_" + std::to_string(::getpid()));
  std::filesystem::create_directories(d);
  return d.string();
}

// A .npy v1 byte stream with the given header dict and raw payload.
std::string npy_bytes(const std::string& dict, const std::string& payload, int version = 1) {
  std::string h = dict;
  const size_t pre = version == 1 ? 10 : 12;
  while ((pre + h.size() + 1) % 64) h += ' ';
  h += '\n';
  std::string out = "\x93NUMPY";
  out += static_cast<char>(version);
  out += '\0';
  if (version == 1) {
    out += static_cast<char>(h.size() & 0xff);
    out += static_cast<char>(h.size() >> 8);
  } else {
    for (int k = 0; k < 4; ++k) out += static_cast<char>((h.size() >> (8 * k)) & 0xff);
  }
  return out + h + payload;
}

template <class T>
std::string raw(std::initializer_list<T> v, bool big_endian = false) {
  std::string s;
  for (T x : v) {
    char b[sizeof(T)];
    std::memcpy(b, &x, sizeof(T));
    if (big_endian) std::reverse(b, b + sizeof(T));
    s.append(b, sizeof(T));
  }
  return s;
}

void expect_error(const std::string& bytes, const std::string& fragment) {
  try {
    npy::parse(bytes, "test.npy");
    FAIL() << "expected an error containing '" << fragment << "'";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("test.npy"), std::string::npos) << e.what();
  }
}

TEST(Npy, ParsesDtypesOrdersAndVersions) {
  auto a = npy::parse(npy_bytes("{'descr': '<f8', 'fortran_order': False, 'shape': (2, 3), }",
                                raw<double>({1, 2, 3, 4, 5, 6})),
                      "a");
  EXPECT_EQ(a.shape, (std::vector<int64_t>{2, 3}));
  EXPECT_EQ(a.data, (std::vector<double>{1, 2, 3, 4, 5, 6}));
  // Fortran order: the file holds columns first.
  auto f = npy::parse(npy_bytes("{'descr': '<f4', 'fortran_order': True, 'shape': (2, 3), }",
                                raw<float>({1, 4, 2, 5, 3, 6})),
                      "f");
  EXPECT_EQ(f.data, (std::vector<double>{1, 2, 3, 4, 5, 6}));
  // Big-endian int32, version 2 header, 1-D shape with trailing comma.
  auto b = npy::parse(npy_bytes("{'descr': '>i4', 'fortran_order': False, 'shape': (3,), }",
                                raw<int32_t>({-7, 0, 4294967}, true), 2),
                      "b");
  EXPECT_EQ(b.data, (std::vector<double>{-7, 0, 4294967}));
  EXPECT_EQ(b.dtype, "i4");
  // uint32 sentinel as used by MANO's kintree_table, and a 0-d array.
  auto u = npy::parse(npy_bytes("{'descr': '<u4', 'fortran_order': False, 'shape': (1,), }",
                                raw<uint32_t>({4294967295u})),
                      "u");
  EXPECT_EQ(u.data[0], 4294967295.0);
  auto s = npy::parse(
      npy_bytes("{'descr': '<f8', 'fortran_order': False, 'shape': (), }", raw<double>({2.5})),
      "s");
  EXPECT_EQ(s.numel(), 1);
  EXPECT_EQ(s.data[0], 2.5);
}

TEST(Npy, RejectsMalformedInput) {
  const std::string ok = "{'descr': '<f8', 'fortran_order': False, 'shape': (2,), }";
  expect_error("hello", "not a .npy file");
  expect_error(npy_bytes(ok, raw<double>({1})), "truncated data");
  expect_error(npy_bytes(ok, raw<double>({1, 2})).substr(0, 30), "truncated .npy header");
  expect_error(
      npy_bytes("{'descr': '|O', 'fortran_order': False, 'shape': (2,), }", "xxxxxxxxxxxxxxxx"),
      "object arrays");
  expect_error(npy_bytes("{'descr': [('a', '<f8')], 'fortran_order': False, 'shape': (2,), }", ""),
               "structured dtypes");
  expect_error(npy_bytes("{'descr': '<c16', 'fortran_order': False, 'shape': (2,), }", ""),
               "unsupported dtype");
  expect_error(npy_bytes("{'descr': '<f8', 'shape': (2,), }", raw<double>({1, 2})), "missing");
  expect_error(npy_bytes("{'descr': '<f8', 'fortran_order': Maybe, 'shape': (2,), }", ""),
               "True or False");
  expect_error(npy_bytes("{'descr': '<f8', 'fortran_order': False, 'shape': (99999999999,), }", ""),
               "too large");
  auto bad_version = npy_bytes(ok, raw<double>({1, 2}));
  bad_version[6] = 9;
  expect_error(bad_version, "unsupported .npy version");
}

TEST(Npz, RoundTripStoredAndDeflated) {
  const auto dir = tmpdir();
  std::map<std::string, npy::Array> m;
  m["x"] = {"f8", {2, 2}, {1.5, -2, 3e-9, 4}};
  m["ids"] = {"i8", {3}, {0, 7, -1}};
  for (bool z : {false, true}) {
    const auto path = dir + (z ? "/d.npz" : "/s.npz");
    npy::write_npz(path, m, z);
    const auto back = npy::read_npz(path);
    ASSERT_EQ(back.size(), 2u);
    EXPECT_EQ(back.at("x").data, m["x"].data);
    EXPECT_EQ(back.at("x").shape, m["x"].shape);
    EXPECT_EQ(back.at("ids").data, m["ids"].data);
    EXPECT_EQ(back.at("ids").dtype, "i8");
  }
}

TEST(Npz, RejectsMissingTruncatedAndGarbage) {
  const auto dir = tmpdir();
  EXPECT_THROW(npy::read_npz(dir + "/nope.npz"), Error);
  std::map<std::string, npy::Array> m;
  m["x"] = {"f8", {64}, std::vector<double>(64, 1.0)};
  const auto path = dir + "/t.npz";
  npy::write_npz(path, m, false);
  const auto size = std::filesystem::file_size(path);
  std::filesystem::resize_file(path, size / 2);
  try {
    npy::read_npz(path);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
  }
  std::ofstream(dir + "/g.npz") << "this is not a zip file at all";
  EXPECT_THROW(npy::read_npz(dir + "/g.npz"), Error);
  // Writing into a missing directory fails cleanly and leaves nothing behind.
  EXPECT_THROW(npy::write_npz(dir + "/missing/dir/x.npz", m), Error);
}

}  // namespace
}  // namespace hgf
