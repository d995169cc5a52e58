// The message of the hgf::Error a call throws ("" when it throws none), for checking what users
// see on bad input.
#pragma once

#include <functional>
#include <string>

#include "core/error.hpp"

namespace hgf::test {

inline std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

}  // namespace hgf::test
