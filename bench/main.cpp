// Shared entry point of the bench/ binaries: the project's start-up (threads, allocator
// settings) before Google Benchmark runs, so timings match the CLI's.
#include <benchmark/benchmark.h>

#include "core/runtime.hpp"

int main(int argc, char** argv) {
  hgf::init_runtime();
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
