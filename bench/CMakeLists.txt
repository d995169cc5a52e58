find_package(benchmark REQUIRED)
# One binary per pipeline stage, all sharing main.cpp (the project's start-up, then Google Benchmark).
foreach(name geometry hand labels data train sample infer sim)
  add_executable(bench_${name} bench_${name}.cpp main.cpp)
  target_link_libraries(bench_${name} PRIVATE hgf hgf_warnings benchmark::benchmark)
  target_precompile_headers(bench_${name} REUSE_FROM hgf_core)
endforeach()
# The deployment benchmark reads the bundled model and example frame from the source tree.
target_compile_definitions(bench_infer PRIVATE HGF_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
find_package(ZLIB REQUIRED)
target_link_libraries(bench_infer PRIVATE ZLIB::ZLIB)
