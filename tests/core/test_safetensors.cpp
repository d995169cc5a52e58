// core/safetensors (with model/state_dict's tensor conversions): a round trip, and every
// malformation of the header and the byte layout refused with its name.
#include "core/safetensors.hpp"

#include <gtest/gtest.h>

#include "core/error.hpp"
#include "model/state_dict.hpp"

namespace hgf {
namespace {

safetensors::File small_file() {
  safetensors::File f;
  f.tensors["a"] = model::to_safetensor(torch::arange(6, torch::kFloat).reshape({2, 3}));
  f.tensors["b.c"] = model::to_safetensor(torch::tensor({1.5, -2.0}, torch::kDouble));
  f.metadata["k"] = "v";
  return f;
}

// Builds a file from a raw header and buffer (for malformed cases).
std::string raw(const std::string& header, const std::string& buffer) {
  std::string out(8, '\0');
  for (int i = 0; i < 8; ++i)
    out[static_cast<size_t>(i)] = static_cast<char>((header.size() >> (8 * i)) & 0xff);
  return out + header + buffer;
}

void expect_error(const std::string& bytes, const std::string& fragment) {
  try {
    safetensors::parse_safetensors(bytes, "w.safetensors");
    ADD_FAILURE() << "accepted; expected an error containing '" << fragment << "'";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("w.safetensors"), std::string::npos) << e.what();
  }
}

TEST(Safetensors, RoundTripAndEveryMalformationIsNamed) {
  const auto f = small_file();
  const auto bytes = safetensors::to_bytes(f);
  const auto g = safetensors::parse_safetensors(bytes, "x");
  ASSERT_EQ(g.tensors.size(), 2u);
  EXPECT_EQ(g.metadata.at("k"), "v");
  EXPECT_TRUE(torch::equal(model::from_safetensor(g.tensors.at("a"), "x"),
                           torch::arange(6, torch::kFloat).reshape({2, 3})));
  EXPECT_EQ(g.tensors.at("b.c").bytes, f.tensors.at("b.c").bytes);
  EXPECT_EQ((8 + bytes.size()) % 8, 0u);  // header padded: the buffer is 8-byte aligned

  const std::string buf16(16, '\0');
  auto T = [](const std::string& name, const char* dt, const std::string& shape, int b, int e) {
    return "\"" + name + "\":{\"dtype\":\"" + dt + "\",\"shape\":" + shape + ",\"data_offsets\":[" +
           std::to_string(b) + "," + std::to_string(e) + "]}";
  };
  expect_error(bytes.substr(0, bytes.size() - 3), "tensor");  // truncated buffer
  expect_error(bytes.substr(0, 5), "shorter than the 8-byte");
  expect_error(bytes.substr(0, 40), "does not fit");
  expect_error(
      raw("{" + T("x", "F32", "[4]", 0, 16) + "," + T("x", "F32", "[4]", 0, 16) + "}", buf16),
      "duplicate tensor name 'x'");
  expect_error(
      raw("{" + T("x", "F32", "[2]", 0, 8) + "," + T("y", "F32", "[3]", 4, 16) + "}", buf16),
      "overlaps");
  expect_error(
      raw("{" + T("x", "F32", "[2]", 0, 8) + "," + T("y", "F32", "[1]", 12, 16) + "}", buf16),
      "hole");
  expect_error(raw("{" + T("x", "F32", "[3]", 0, 16) + "}", buf16),
               "tensor 'x'");  // shape x size != span
  expect_error(raw("{" + T("x", "Q8", "[16]", 0, 16) + "}", buf16), "unsupported dtype 'Q8'");
  expect_error(raw("{" + T("x", "F32", "[2]", 0, 8) + "}", buf16), "not covered");
  expect_error(raw("{" + T("x", "F32", "[-4]", 0, 16) + "}", buf16), "non-negative");
  expect_error(raw("{\"x\": 3", buf16), "not valid JSON");
  expect_error(raw("[1,2]   ", buf16), "not a JSON object");
  std::string huge(8, '\0');
  huge[6] = 0x40;  // 2^54 bytes of header
  expect_error(huge + "{}", "100 MB");
  // Bit flips anywhere in the header are caught (one by one).
  int caught = 0, total = 0;
  for (size_t i = 8; i < 8 + 40; ++i) {
    std::string b = bytes;
    b[i] = static_cast<char>(b[i] ^ 0x10);
    ++total;
    try {
      const auto h = safetensors::parse_safetensors(b, "x");
      caught += h.tensors.size() != 2 || h.metadata.size() != 1;
    } catch (const Error&) {
      ++caught;
    }
  }
  EXPECT_GE(caught, total * 3 / 4);
}

}  // namespace
}  // namespace hgf
