// Process-wide start-up: LibTorch picks one intra-op thread on this kind of machine, so every
// entry point (CLI, tests, benchmarks) calls hgf::init_runtime() first.
#pragma once

#include <string>

namespace hgf {

struct RuntimeInfo {
  int threads = 1;          // torch intra-op threads actually in use
  std::string threads_src;  // "HGF_THREADS" or "hardware_concurrency"
  std::string blas;         // the BLAS library mapped into this process, e.g. "OpenBLAS 0.3.21 ..."
  std::string torch;        // LibTorch version string
};

// Sets torch's intra-op thread count to HGF_THREADS if set (a positive integer, else
// hgf::Error), otherwise to the number of hardware threads. Idempotent.
RuntimeInfo init_runtime();

// Describes the BLAS that the dynamic loader actually mapped (not the one torch was built
// against): Debian's libblas.so.3 is an alternative that may point at reference BLAS, which
// is ~20x slower than OpenBLAS.
std::string describe_blas();

}  // namespace hgf
