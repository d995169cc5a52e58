# cmake -P helper of src/CMakeLists.txt's hgf_layer(): fails when a source of folder LAYER
# includes a header of a src/ folder outside ALLOWED (the folder itself and the folders its
# library depends on, transitively). Touches STAMP on success so the check reruns only when a
# source of the folder changes.
#   -DLAYER=<folder> -DALLOWED=<folders> -DROOT=<src dir> -DFILES=<files> [-DSTAMP=<file>]
cmake_minimum_required(VERSION 3.25)
file(GLOB entries RELATIVE ${ROOT} ${ROOT}/*)
set(layers)
foreach(e ${entries})
  if(IS_DIRECTORY ${ROOT}/${e})
    list(APPEND layers ${e})
  endif()
endforeach()

set(violations)
foreach(f ${FILES})
  if(NOT EXISTS ${f})
    continue()
  endif()
  file(STRINGS ${f} lines REGEX "^[ \t]*#[ \t]*include[ \t]*\"[^\"]+\"")
  foreach(line ${lines})
    string(REGEX REPLACE "^[^\"]*\"([^\"]+)\".*$" "\\1" inc "${line}")
    if(inc MATCHES "^([^/]+)/")
      set(top ${CMAKE_MATCH_1})
      if(top IN_LIST layers AND NOT top IN_LIST ALLOWED)
        file(RELATIVE_PATH rel ${ROOT} ${f})
        list(APPEND violations "  src/${rel} includes \"${inc}\"")
      endif()
    endif()
  endforeach()
endforeach()

if(violations)
  list(JOIN violations "\n" text)
  list(JOIN ALLOWED ", " allowed_text)
  message(FATAL_ERROR
    "layering: src/${LAYER}/ may include only ${allowed_text} (its dependencies in "
    "src/CMakeLists.txt), but\n${text}\nMove the code to the folder that owns it, or, if the "
    "dependency is right, add it to hgf_layer(${LAYER} ... DEPS ...).")
endif()
if(STAMP)
  file(TOUCH ${STAMP})
endif()
