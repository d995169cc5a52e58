// Enumerations spelt as words in configs, options and the CLI: one table of (name, value) pairs
// per enum gives both directions, so the parser, the writer and the error's list of allowed
// names cannot drift apart.
#pragma once

#include <array>
#include <string>
#include <utility>

#include "core/error.hpp"
#include "core/message.hpp"

namespace hgf {

template <class E, std::size_t N>
using NameTable = std::array<std::pair<const char*, E>, N>;

// The value named `s`, or hgf::Error "<where>: unknown <what> '<s>' (expected a, b or c)", `s`
// quoted as quoted_input shows input (cut beyond 100 bytes, control bytes escaped).
template <class E, std::size_t N>
E parse_name(const std::string& s, const NameTable<E, N>& names, const std::string& where,
             const std::string& what) {
  std::string expected;
  for (std::size_t i = 0; i < N; ++i) {
    if (s == names[i].first) return names[i].second;
    expected += (i == 0 ? "" : i + 1 == N ? " or " : ", ") + std::string(names[i].first);
  }
  throw Error(where + ": unknown " + what + " " + quoted_input(s, 100) + " (expected " + expected +
              ")");
}

// The name of `v` (every value of the enum is in its table; a static string).
template <class E, std::size_t N>
const char* name_of(E v, const NameTable<E, N>& names) {
  for (const auto& [n, e] : names)
    if (e == v) return n;
  return "?";
}

}  // namespace hgf
