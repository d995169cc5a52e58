// Crash-safe file writes: everything the project writes (checkpoints, datasets, meshes, reports)
// goes through atomic_write, so a kill leaves either the old file or the new one, never half.
#pragma once

#include <functional>
#include <string>

namespace hgf::fs {

// Calls write(tmp_path) to produce the file at a temporary path in the same directory, then
// renames it over `path`. On any exception the temporary file is removed and the error is
// rethrown with `path` named; an existing file at `path` is left untouched.
void atomic_write(const std::string& path, const std::function<void(const std::string&)>& write);

// atomic_write of a byte string.
void write_file_atomic(const std::string& path, const std::string& bytes);

}  // namespace hgf::fs
