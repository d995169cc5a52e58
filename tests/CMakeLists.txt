find_package(GTest REQUIRED)
include(GoogleTest)

add_executable(hgf_tests
  main.cpp
  geometry/test_rotation.cpp
  geometry/test_so3.cpp
  geometry/test_se3.cpp
  geometry/test_r3so3.cpp
  geometry/test_igso3.cpp
  core/test_runtime.cpp
  hand/test_procedural.cpp
)
target_include_directories(hgf_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(hgf_tests PRIVATE hgf hgf_warnings GTest::gtest)
target_precompile_headers(hgf_tests REUSE_FROM hgf)
# One CTest test per GoogleTest case, discovered at build time; each gets a generous timeout
# so a hang fails loudly instead of eating the CI budget.
gtest_discover_tests(hgf_tests DISCOVERY_TIMEOUT 120 PROPERTIES TIMEOUT 300)

# The CLI's contract: exit codes and error messages.
add_test(NAME cli.version COMMAND hograspflow --version)
set_tests_properties(cli.version PROPERTIES PASS_REGULAR_EXPRESSION "threads +[0-9]+")
function(hgf_expect_error name regex)
  add_test(NAME ${name} COMMAND ${CMAKE_COMMAND} "-DCMD=${ARGN}" "-DREGEX=${regex}"
                                -P ${CMAKE_CURRENT_SOURCE_DIR}/expect_error.cmake)
endfunction()
hgf_expect_error(cli.bad_eps "--eps" $<TARGET_FILE:hograspflow> igso3 --eps -1)
hgf_expect_error(cli.bad_threads "HGF_THREADS: expected a positive integer"
                 ${CMAKE_COMMAND} -E env HGF_THREADS=abc $<TARGET_FILE:hograspflow> --version)
hgf_expect_error(cli.unknown_command "unknown|Extras|not expected" $<TARGET_FILE:hograspflow> frobnicate)
