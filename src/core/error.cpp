#include "core/error.hpp"

#include "core/message.hpp"

#include <cstdio>

namespace hgf {

void check(bool ok, const std::string& where, const std::string& what) {
  if (!ok) throw Error(where + ": " + what);
}

std::string format_number(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

namespace {
// The largest cut <= max that does not split a UTF-8 character of s.
size_t utf8_cut(const std::string& s, size_t max) {
  size_t cut = max;
  while (cut > 0 && cut < s.size() && (static_cast<unsigned char>(s[cut]) & 0xC0) == 0x80) --cut;
  return cut;
}
}  // namespace

std::string one_line(const std::string& what) {
  std::string s = what.substr(0, what.find('\n'));
  constexpr size_t kMax = 1000;
  if (s.size() > kMax) {
    const size_t cut = utf8_cut(s, kMax);
    s = s.substr(0, cut) + "… (" + std::to_string(s.size() - cut) + " more characters)";
  }
  return s;
}

namespace {

void append_escaped(std::string& out, const std::string& text, size_t n) {
  static const char* kHex = "0123456789abcdef";
  for (size_t i = 0; i < n; ++i) {
    const auto c = static_cast<unsigned char>(text[i]);
    if (c < 0x20 || c == 0x7f) {
      out += "\\x";
      out += kHex[c >> 4];
      out += kHex[c & 15];
    } else {
      out += static_cast<char>(c);
    }
  }
}

}  // namespace

std::string quoted_input(const std::string& text, size_t max) {
  std::string q = "'";
  if (text.size() <= max) {
    append_escaped(q, text, text.size());
    return q.append("'");
  }
  append_escaped(q, text, utf8_cut(text, max));
  return q.append("…' (").append(std::to_string(text.size())).append(" bytes)");
}

}  // namespace hgf
