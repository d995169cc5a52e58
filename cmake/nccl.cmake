# NCCL for the gradient all-reduce of CUDA ranks (src/train/distributed.cpp, train
# --dist-backend). HGF_WITH_NCCL:
#   AUTO (default)  on when this LibTorch has CUDA (libtorch_cuda beside libtorch), nccl.h is
#                   found, and distributed.cpp itself compiles with it against this LibTorch (a
#                   configure-time compile of that file); otherwise off, with the reason printed;
#   ON              the same checks, each failure an error;
#   OFF             never (Gloo reduces CUDA tensors too, by copying them through the host).
# Sets HGF_NCCL (ON/OFF) and HGF_NCCL_INCLUDE_DIR.
set(HGF_WITH_NCCL AUTO CACHE STRING "NCCL for CUDA gradient all-reduce: AUTO, ON or OFF")
set_property(CACHE HGF_WITH_NCCL PROPERTY STRINGS AUTO ON OFF)

# Compiles SOURCE (distributed.cpp) as a static library with HGF_WITH_NCCL defined, against
# LibTorch and the include folders given; RESULT is TRUE when it compiles, OUTPUT the log.
function(hgf_nccl_compiles RESULT OUTPUT SOURCE)
  set(CMAKE_TRY_COMPILE_TARGET_TYPE STATIC_LIBRARY)
  try_compile(HGF_NCCL_TRY_OK ${CMAKE_BINARY_DIR}/hgf_nccl_check
    SOURCES ${SOURCE}
    CMAKE_FLAGS "-DINCLUDE_DIRECTORIES=${ARGN}"
    COMPILE_DEFINITIONS -DHGF_WITH_NCCL=1 ${TORCH_CXX_FLAGS}
    LINK_LIBRARIES torch
    CXX_STANDARD 20
    OUTPUT_VARIABLE log)
  set(${RESULT} ${HGF_NCCL_TRY_OK} PARENT_SCOPE)
  set(${OUTPUT} "${log}" PARENT_SCOPE)
endfunction()

set(HGF_NCCL OFF)
if(NOT HGF_WITH_NCCL STREQUAL "OFF")
  set(_hgf_nccl_why "")
  get_filename_component(_hgf_torch_prefix "${TORCH_LIBRARY}" DIRECTORY)
  find_library(HGF_TORCH_CUDA_LIBRARY torch_cuda HINTS "${_hgf_torch_prefix}" NO_DEFAULT_PATH)
  find_path(HGF_NCCL_INCLUDE_DIR nccl.h
            HINTS ${TORCH_INCLUDE_DIRS} ENV NCCL_INCLUDE_DIR ENV NCCL_HOME ENV CUDA_HOME
            PATH_SUFFIXES include)
  if(NOT HGF_TORCH_CUDA_LIBRARY)
    set(_hgf_nccl_why "this LibTorch has no CUDA (no libtorch_cuda beside ${TORCH_LIBRARY})")
  elseif(NOT HGF_NCCL_INCLUDE_DIR)
    set(_hgf_nccl_why "nccl.h not found (set NCCL_HOME or HGF_NCCL_INCLUDE_DIR)")
  else()
    hgf_nccl_compiles(_hgf_nccl_ok _hgf_nccl_log ${CMAKE_SOURCE_DIR}/src/train/distributed.cpp
                      ${CMAKE_SOURCE_DIR}/src ${HGF_GLOO_INCLUDE_DIR} ${HGF_NCCL_INCLUDE_DIR})
    if(_hgf_nccl_ok)
      set(HGF_NCCL ON)
    else()
      file(WRITE ${CMAKE_BINARY_DIR}/hgf_nccl_check.log "${_hgf_nccl_log}")
      set(_hgf_nccl_why "src/train/distributed.cpp does not compile with NCCL against this "
                        "LibTorch (log: ${CMAKE_BINARY_DIR}/hgf_nccl_check.log)")
    endif()
  endif()
  if(HGF_NCCL)
    message(STATUS "hgf: NCCL on (${HGF_NCCL_INCLUDE_DIR}): CUDA ranks reduce gradients over it")
  elseif(HGF_WITH_NCCL STREQUAL "ON")
    message(FATAL_ERROR "hgf: HGF_WITH_NCCL=ON, but ${_hgf_nccl_why}")
  else()
    message(STATUS "hgf: NCCL off: ${_hgf_nccl_why}; ranks reduce over Gloo")
  endif()
endif()
