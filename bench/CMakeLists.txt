find_package(benchmark REQUIRED)
add_executable(bench_geometry bench_geometry.cpp)
target_link_libraries(bench_geometry PRIVATE hgf hgf_warnings benchmark::benchmark)
target_precompile_headers(bench_geometry REUSE_FROM hgf)
