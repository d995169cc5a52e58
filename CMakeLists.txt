cmake_minimum_required(VERSION 3.25)
project(hograspflow VERSION 0.1.0 DESCRIPTION "HOGraspFlow: hand-object retargeting to SE(3) grasps"
        LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(HGF_BUILD_TESTS "Build the GoogleTest suite" ON)
option(HGF_BUILD_BENCH "Build the Google Benchmark binaries under bench/" ON)
option(HGF_WERROR "Treat warnings in our code as errors" OFF)
# Sanitizers for our code (the `asan` preset: AddressSanitizer + UndefinedBehaviorSanitizer).
# LibTorch, HDF5, Embree etc. stay uninstrumented; docs/robustness.md lists the run-time options
# and suppressions (tests/sanitizers/) with their reasons.
set(HGF_SANITIZE "" CACHE STRING "Sanitizers for our targets, e.g. address,undefined")
if(HGF_SANITIZE)
  # vptr checks need RTTI of every polymorphic class, including LibTorch's uninstrumented ones.
  add_compile_options(-fsanitize=${HGF_SANITIZE} -fno-sanitize=vptr -fno-omit-frame-pointer)
  add_link_options(-fsanitize=${HGF_SANITIZE} -fno-sanitize=vptr)
  message(STATUS "hgf: sanitizers ${HGF_SANITIZE}")
endif()

# ccache: precompiled headers need the pch_defines/time_macros sloppiness to be cacheable.
find_program(HGF_CCACHE ccache)
if(HGF_CCACHE)
  set(CMAKE_CXX_COMPILER_LAUNCHER
      ${CMAKE_COMMAND} -E env CCACHE_SLOPPINESS=pch_defines,time_macros,include_file_mtime,include_file_ctime
      ${HGF_CCACHE})
  message(STATUS "hgf: using ccache ${HGF_CCACHE}")
endif()

# LibTorch: Debian's libtorch-dev (1.13.1, CPU) by default; an official LibTorch 2.x (CUDA)
# via -DTorch_DIR=/path/to/libtorch/share/cmake/Torch.
find_package(Torch REQUIRED)
message(STATUS "hgf: LibTorch ${Torch_VERSION} from ${Torch_DIR}")
# c10d's ProcessGroupGloo.hpp (src/train/distributed.cpp) includes Gloo's headers, which Debian's
# libtorch-dev does not ship: without them the build would stop deep inside c10d.
find_path(HGF_GLOO_INCLUDE_DIR gloo/algorithm.h HINTS ${TORCH_INCLUDE_DIRS})
if(NOT HGF_GLOO_INCLUDE_DIR)
  message(FATAL_ERROR "hgf: Gloo's headers (gloo/algorithm.h) not found: install libgloo-dev "
                      "(scripts/setup does), or point HGF_GLOO_INCLUDE_DIR at them")
endif()
include(cmake/nccl.cmake)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(libzip REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(embree 3 REQUIRED)
find_package(fcl REQUIRED)
find_package(tinyobjloader REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS CXX)
find_package(ZLIB REQUIRED)
find_package(LEMON REQUIRED NAMES lemon)  # network simplex for the exact EMD
find_package(nanoflann 1.4 REQUIRED)       # k-d tree of the ICP (1.4: SkipInitialBuildIndex)
find_package(mujoco REQUIRED)              # simulated grasp execution (src/sim)
find_package(PkgConfig REQUIRED)
pkg_check_modules(CAIRO REQUIRED IMPORTED_TARGET cairo)
# The grasp server (src/serve). Debian builds the library with TLS, zlib and brotli support,
# which change its class layouts: the .pc file's defines must reach every file including it.
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)

# Warnings for our targets only (third-party headers come in as system includes).
add_library(hgf_warnings INTERFACE)
target_compile_options(hgf_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow=local
                                              -Wno-unused-parameter)
if(HGF_WERROR)
  target_compile_options(hgf_warnings INTERFACE -Werror)
endif()

add_subdirectory(src)
add_subdirectory(tools)  # the grasp server's C++ example client

if(HGF_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
  add_subdirectory(fuzz)  # replay of the fuzz corpora (fuzz/README.md)
endif()
if(HGF_BUILD_BENCH)
  add_subdirectory(bench)
endif()
