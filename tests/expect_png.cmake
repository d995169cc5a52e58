# ctest -P helper: FILE must exist, start with the PNG signature and be SIZE (width and height as
# 16 hex digits of the IHDR chunk; default 960x640, the hand poses picture: 3 poses x 2 views).
if(NOT EXISTS "${FILE}")
  message(FATAL_ERROR "${FILE} was not written")
endif()
file(READ "${FILE}" head LIMIT 24 HEX)
if(NOT head MATCHES "^89504e470d0a1a0a")
  message(FATAL_ERROR "${FILE} is not a PNG: ${head}")
endif()
string(SUBSTRING "${head}" 32 16 size)
if(NOT DEFINED SIZE)
  set(SIZE "000003c000000280")  # 960x640, the hand poses picture
endif()
if(NOT size STREQUAL "${SIZE}")
  message(FATAL_ERROR "${FILE}: expected width x height ${SIZE} (hex), header says ${size}")
endif()
