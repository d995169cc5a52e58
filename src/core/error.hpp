// hgf::Error: the one exception type of the project. Every message names what was wrong and
// where (file, field, index), so the CLI can print it and exit non-zero without a stack trace.
#pragma once

#include <stdexcept>
#include <string>

namespace hgf {

class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Throws hgf::Error("<where>: <what>") when `ok` is false. `where` is a function, file or
// field name; keep `what` a full sentence that says what was expected and what was found.
void check(bool ok, const std::string& where, const std::string& what);

// A number for a message: six significant digits ("1e+308", "0.0001", "1.5"), never the 309
// digits of std::to_string(1e308) nor the "0.000000" of a small value.
std::string format_number(double v);

}  // namespace hgf
