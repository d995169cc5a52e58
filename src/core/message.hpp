// What a user is shown of an error: the CLI prints it after "error: ", the grasp server returns
// it in a 400 reply, so both show the same line for the same input.
#pragma once

#include <string>

namespace hgf {

// An error message as one readable line: a library's multi-line message (LibTorch appends its
// C++ backtrace) keeps its first line, and a message longer than 1000 characters (one that
// quotes a whole input) is cut at a UTF-8 boundary with the count of what was left out.
std::string one_line(const std::string& what);

// A piece of input quoted in a message: 'text', or, beyond `max` bytes, its first ones (cut at a
// UTF-8 boundary) and its length: 'xxxx…' (1000 bytes). Control bytes (a NUL, an escape
// sequence, a newline) are shown as \xNN, so they neither cut the message nor reach the terminal.
// Every message that quotes a token of a file (a key, a number, an index) goes through it, so an
// error line stays readable.
std::string quoted_input(const std::string& text, size_t max = 40);

}  // namespace hgf
