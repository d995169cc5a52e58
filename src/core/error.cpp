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

std::string one_line(const std::string& what) {
  std::string s = what.substr(0, what.find('\n'));
  constexpr size_t kMax = 1000;
  size_t cut = kMax;
  while (cut > 0 && cut < s.size() && (static_cast<unsigned char>(s[cut]) & 0xC0) == 0x80) --cut;
  if (s.size() > kMax)
    s = s.substr(0, cut) + "… (" + std::to_string(s.size() - cut) + " more characters)";
  return s;
}

}  // namespace hgf
