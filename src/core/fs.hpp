// Crash-safe file writes: everything the project writes (checkpoints, datasets, meshes, reports)
// goes through atomic_write, so a kill leaves either the old file or the new one, never half.
#pragma once

#include <cstddef>
#include <functional>
#include <string>
#include <vector>

namespace hgf::fs {

// Calls write(tmp_path) to produce the file at a temporary path in the same directory, then
// renames it over `path`. On any exception the temporary file is removed and the error is
// rethrown with `path` named; an existing file at `path` is left untouched.
void atomic_write(const std::string& path, const std::function<void(const std::string&)>& write);

// atomic_write of a byte string.
void write_file_atomic(const std::string& path, const std::string& bytes);

// The outputs of one run, committed together: every file is first written to its temporary name
// in `dir` (created if needed); only when all succeeded are they renamed into place, in the
// order given — put the file that refers to the others (e.g. grasps.json) last, so a reader who
// finds the new one finds the new others beside it. If any write fails, every temporary is
// removed and the folder keeps the previous run's files untouched. Temporaries left by killed
// runs (".<name>.tmp.<pid>" of a process that no longer exists) are removed first.
struct OutputFile {
  std::string name;                               // file name inside dir
  std::function<void(const std::string&)> write;  // writes the file at the given path
};
void write_files_together(const std::string& dir, const std::vector<OutputFile>& files);

// Removes the temporaries of atomic_write in `dir` whose writing process no longer exists;
// returns how many were removed. Files of other naming are never touched.
int clean_stale_temporaries(const std::string& dir);

// What atomic_write checks before it writes, for callers that must know before a long run:
// the folder of `path` exists and is a folder, and `path` is absent or a regular file.
void check_output_target(const std::string& path);

// Refuses, before anything is opened, an input path that is missing ("<path>: <what> does not
// exist") or not a regular file ("<path>: <what> is not a regular file (a folder, device or
// FIFO?)"): reading a FIFO blocks forever and a link to /dev/zero never ends.
void check_regular_file(const std::string& path, const std::string& what);

// The whole of an input file: check_regular_file, then its size against `max_bytes` ("<path>:
// <what> is N bytes, above the limit of M"), both before a byte is read, then the bytes. Every
// reader of a user's file that reads it whole goes through here.
std::string read_input_file(const std::string& path, const std::string& what,
                            std::size_t max_bytes);

}  // namespace hgf::fs
