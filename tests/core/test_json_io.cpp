// core/json_io: the one JSON reader. Each rule is checked on a hand-written input whose answer is
// known: malformed text, NaN, duplicate keys, nesting depth, non-regular files, size limits, and
// the strict field reader's unknown / wrongly typed fields (flat and nested).
#include "core/json_io.hpp"

#include <gtest/gtest.h>
#include <sys/stat.h>

#include <fstream>

#include "core/message.hpp"
#include "core/names.hpp"
#include "support/errors.hpp"
#include "support/scratch.hpp"

namespace hgf {
namespace {

using test::error_of;

bool has(const std::string& msg, const std::string& part) {
  return msg.find(part) != std::string::npos;
}

// Input quoted in a message shows its control bytes as \xNN: a NUL would cut the message (what()
// is a C string) and an escape sequence would reach the terminal.
TEST(JsonIo, QuotedInputEscapesControlBytes) {
  EXPECT_EQ(quoted_input(std::string("uni\0form", 8)), "'uni\\x00form'");
  EXPECT_EQ(quoted_input("\x1b[31mred\n"), "'\\x1b[31mred\\x0a'");
  EXPECT_EQ(quoted_input("plain é"), "'plain é'");
  // And the unknown-name message of every enum table, whole past the NUL.
  enum class Two { A, B };
  constexpr NameTable<Two, 2> names = {{{"a", Two::A}, {"b", Two::B}}};
  const auto e =
      test::error_of([&] { parse_name(std::string("a\0b", 3), names, "f.json", "kind"); });
  EXPECT_EQ(e, "f.json: unknown kind 'a\\x00b' (expected a or b)");
}

TEST(JsonIo, ParsesValidTextAndNamesTheProblemOfBrokenText) {
  EXPECT_EQ(parse_json("{\"a\": [1, 2.5, \"x\"]}", "t").at("a").at(1).get<double>(), 2.5);
  EXPECT_TRUE(
      has(error_of([] { parse_json("{\"a\": 1", "cam.json"); }), "cam.json: not valid JSON"));
  EXPECT_TRUE(has(error_of([] { parse_json("", "e.json"); }), "e.json: not valid JSON"));
  const auto nan = error_of([] { parse_json("{\"fx\": NaN}", "k.json"); });
  EXPECT_TRUE(has(nan, "k.json: not valid JSON: NaN or Infinity is not a JSON number")) << nan;
}

TEST(JsonIo, DuplicateKeysAreErrorsAtEveryLevel) {
  EXPECT_EQ(error_of([] { parse_json("{\"fx\": 1, \"fx\": 2}", "k.json"); }),
            "k.json: duplicate key 'fx'");
  EXPECT_EQ(error_of([] { parse_json("{\"a\": {\"b\": 1, \"b\": 1}}", "k.json"); }),
            "k.json: duplicate key 'b'");
  // The same key in sibling objects is not a duplicate.
  EXPECT_NO_THROW(parse_json("[{\"b\": 1}, {\"b\": 2}, {\"a\": {\"b\": 3}, \"b\": 4}]", "k"));
}

TEST(JsonIo, NestingIsBoundedWithoutRecursion) {
  const auto nested = [](int n) { return std::string(n, '[') + std::string(n, ']'); };
  JsonLimits lim;
  lim.max_depth = 8;
  EXPECT_NO_THROW(parse_json(nested(8), "d", lim));
  EXPECT_EQ(error_of([&] { parse_json(nested(9), "d.json", lim); }),
            "d.json: nested deeper than 8 levels");
  // 100 000 levels (the hostile hands.json): refused by the default bound, no stack overflow.
  EXPECT_TRUE(has(error_of([&] { parse_json(nested(100000), "h.json"); }),
                  "h.json: nested deeper than 64 levels"));
}

TEST(JsonIo, FilesMustBeRegularAndWithinTheSizeLimit) {
  const auto dir = test::scratch_dir("json_io", "files");
  const auto path = dir + "/ok.json";
  std::ofstream(path) << "{\"a\": 1}";
  EXPECT_EQ(read_json_file(path, "the file").at("a").get<int>(), 1);
  EXPECT_EQ(error_of([&] { read_json_file(dir + "/none.json", "the hands file"); }),
            dir + "/none.json: the hands file does not exist");
  EXPECT_EQ(error_of([&] { read_json_file(dir, "the config"); }),
            dir + ": the config is not a regular file (a folder, device or FIFO?)");
  EXPECT_EQ(error_of([] { read_json_file("/dev/zero", "the config"); }),
            "/dev/zero: the config is not a regular file (a folder, device or FIFO?)");
  const auto fifo = dir + "/fifo.json";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  EXPECT_EQ(error_of([&] { read_json_file(fifo, "x"); }),
            fifo + ": x is not a regular file (a folder, device or FIFO?)");
  JsonLimits lim;
  lim.max_bytes = 4;
  EXPECT_EQ(error_of([&] { read_json_file(path, "the file", lim); }),
            path + ": the file is 8 bytes, above the limit of 4 (docs/robustness.md, Limits)");
}

TEST(JsonIo, StrictFieldsNameUnknownAndMistypedFields) {
  const auto j = parse_json(R"({"steps": 3, "opt": {"lr": 0.1, "betas": [0.9, 0.99]}})", "c");
  int steps = 0;
  double lr = 0;
  std::vector<double> betas;
  JsonFields f(j, "cfg.json", "training config");
  f.get("steps", steps);
  auto o = f.child("opt");
  o.get("lr", lr).get("betas", betas);
  EXPECT_NO_THROW(o.finish());
  EXPECT_NO_THROW(f.finish());
  EXPECT_EQ(steps, 3);
  EXPECT_EQ(lr, 0.1);
  EXPECT_EQ(betas.size(), 2u);

  int absent = 7;
  JsonFields(j, "c").get("nothing", absent);
  EXPECT_EQ(absent, 7);  // absent keeps the default
  EXPECT_EQ(error_of([&] {
              JsonFields g(j, "cfg.json");
              g.get("steps", steps).finish();
            }),
            "cfg.json: unknown field 'opt' (expected steps)");
  EXPECT_EQ(error_of([&] {
              JsonFields g(j, "cfg.json");
              g.get("steps", steps).child("opt").get("lr", lr).finish();
            }),
            "cfg.json: unknown field 'opt.betas' (expected opt.lr)");
  EXPECT_EQ(error_of([&] {
              std::string s;
              JsonFields(j, "cfg.json").get("steps", s);
            }),
            "cfg.json: field 'steps' has the wrong type");
  EXPECT_EQ(error_of([&] {
              std::string s;
              JsonFields(j, "cfg.json").child("opt").get("lr", s);
            }),
            "cfg.json: field 'opt.lr' has the wrong type");
  // Integers: nlohmann alone would truncate 1.5 to 1 and wrap -1 to 2^64 - 1.
  const auto n = parse_json(
      R"({"half": 1.5, "neg": -1, "big": 1099511627776, "sci": 1e3, "str": "7", "inf": 1e308})",
      "c");
  int32_t i32 = 0;
  uint64_t u64 = 0;
  int64_t i64 = 0;
  JsonFields(n, "n.json").get("sci", i32);
  EXPECT_EQ(i32, 1000);  // an integral float is an integer
  JsonFields(n, "n.json").get("big", i64);
  EXPECT_EQ(i64, int64_t{1} << 40);
  JsonFields(n, "n.json").get("neg", i64);
  EXPECT_EQ(i64, -1);
  EXPECT_EQ(error_of([&] { JsonFields(n, "n.json").get("half", i32); }),
            "n.json: field 'half' must be an integer, got 1.5");
  EXPECT_EQ(error_of([&] { JsonFields(n, "n.json").get("neg", u64); }),
            "n.json: field 'neg' must be a non-negative integer, got -1");
  EXPECT_EQ(error_of([&] { JsonFields(n, "n.json").get("big", i32); }),
            "n.json: field 'big' is too large, got 1099511627776");
  EXPECT_EQ(error_of([&] { JsonFields(n, "n.json").get("inf", i64); }),
            "n.json: field 'inf' is too large, got 1e+308");
  EXPECT_EQ(error_of([&] { JsonFields(n, "n.json").get("str", i32); }),
            "n.json: field 'str' has the wrong type (expected an integer, got string)");
  EXPECT_EQ(error_of([&] { json_get(n, "half", u64, "n.json"); }),
            "n.json: field 'half' must be a non-negative integer, got 1.5");
  EXPECT_EQ(error_of([] { JsonFields(nlohmann::json::array(), "cfg.json", "training config"); }),
            "cfg.json: training config must be a JSON object");
  EXPECT_EQ(error_of([] { JsonFields(parse_json(R"({"opt": 3})", "c"), "cfg.json").child("opt"); }),
            "cfg.json: field 'opt' must be an object");
}

}  // namespace
}  // namespace hgf
