#include "core/limits.hpp"

#include <cstdio>

#include "core/error.hpp"

namespace hgf::limits {

std::string format_bytes(double bytes) {
  const char* units[] = {"bytes", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"};
  int u = 0;
  while (bytes >= 1024 && u < 6) {
    bytes /= 1024;
    ++u;
  }
  char buf[64];
  if (u == 0)
    std::snprintf(buf, sizeof buf, "%.0f bytes", bytes);
  else
    std::snprintf(buf, sizeof buf, "%.1f %s", bytes, units[u]);
  return buf;
}

void check_memory(double bytes, const std::string& where, const std::string& what) {
  check(bytes <= static_cast<double>(kMemoryBudget), where,
        what + " needs " + format_bytes(bytes) + ", above the " +
            format_bytes(static_cast<double>(kMemoryBudget)) +
            " memory budget (docs/robustness.md, \"Limits\")");
}

}  // namespace hgf::limits
