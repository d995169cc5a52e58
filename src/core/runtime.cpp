#include "core/runtime.hpp"

#include <dlfcn.h>
#include <malloc.h>

#include <algorithm>
#include <cstdlib>
#include <fstream>
#include <thread>

#include <ATen/Parallel.h>
#include <torch/version.h>

#include "core/error.hpp"
#include "core/limits.hpp"

namespace hgf {

namespace {

int threads_from_env(std::string& source) {
  const char* env = std::getenv("HGF_THREADS");
  if (env != nullptr && *env != '\0') {
    char* end = nullptr;
    const long n = std::strtol(env, &end, 10);
    check(end != nullptr && *end == '\0' && n > 0 && n <= limits::kMaxThreads, "HGF_THREADS",
          std::string("expected a thread count in 1..") + std::to_string(limits::kMaxThreads) +
              ", got '" + env + "'");
    // Threads beyond the hardware's only wait on each other, and OpenMP's spinning barriers
    // then turn a 1 s frame into minutes (measured on 2 cores: 16 threads 1.5 s, 32 2 s, 48
    // minutes). A few times the hardware is allowed (a cgroup may hide cores); beyond that it
    // is refused.
    const unsigned hw = std::max(1u, std::thread::hardware_concurrency());
    check(n <= static_cast<long>(limits::kMaxThreadsPerCore * hw), "HGF_THREADS",
          "asks for " + std::to_string(n) + " threads; this machine has " + std::to_string(hw) +
              " hardware threads and at most " + std::to_string(limits::kMaxThreadsPerCore) +
              " per hardware thread are allowed (more only wait on each other)");
    source = "HGF_THREADS";
    return static_cast<int>(n);
  }
  source = "hardware_concurrency";
  const unsigned hw = std::thread::hardware_concurrency();
  return hw == 0 ? 1 : static_cast<int>(hw);
}

}  // namespace

std::string describe_blas() {
  // OpenBLAS exports its build configuration; reference BLAS and others do not.
  using ConfigFn = char* (*)();
  if (auto fn = reinterpret_cast<ConfigFn>(dlsym(RTLD_DEFAULT, "openblas_get_config"))) {
    return std::string(fn());
  }
  std::ifstream maps("/proc/self/maps");
  std::string line;
  while (std::getline(maps, line)) {
    const auto pos = line.find('/');
    if (pos == std::string::npos) continue;
    const std::string path = line.substr(pos);
    if (path.find("mkl") != std::string::npos) return "MKL (" + path + ")";
    if (path.find("libblas") != std::string::npos) return "reference BLAS (" + path + ")";
  }
  return "unknown (no BLAS library mapped yet)";
}

RuntimeInfo init_runtime() {
  // glibc serves blocks above its mmap threshold (128 KiB at start) with fresh mmap'd pages, so
  // every forward pass of a batched model page-faults its tens of MB of temporaries anew
  // (measured: 256-hand LBS 49 ms -> 7 ms once the threshold is raised). Keep such blocks in
  // the heap and do not return freed memory to the kernel on every free.
  if (!std::getenv("HGF_DEFAULT_MALLOC")) mallopt(M_MMAP_THRESHOLD, 256 << 20);
  mallopt(M_TRIM_THRESHOLD, 512 << 20);
  RuntimeInfo info;
  info.threads = threads_from_env(info.threads_src);
  if (at::get_num_threads() != info.threads) at::set_num_threads(info.threads);
  info.threads = at::get_num_threads();
  info.blas = describe_blas();
  info.torch = TORCH_VERSION;
  return info;
}

}  // namespace hgf
