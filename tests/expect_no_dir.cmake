# ctest -P helper: DIR must not exist or be empty (failed runs leave no output behind).
file(GLOB_RECURSE left "${DIR}/*")
if(left)
  message(FATAL_ERROR "failed runs left files behind: ${left}")
endif()
