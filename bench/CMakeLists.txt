find_package(benchmark REQUIRED)
# One binary per pipeline stage, all sharing main.cpp (the project's start-up, then Google Benchmark).
foreach(name geometry hand labels data train sample)
  add_executable(bench_${name} bench_${name}.cpp main.cpp)
  target_link_libraries(bench_${name} PRIVATE hgf hgf_warnings benchmark::benchmark)
  target_precompile_headers(bench_${name} REUSE_FROM hgf)
endforeach()
