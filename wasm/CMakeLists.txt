# WebAssembly build of the core (Emscripten only; the top level adds this directory when
# EMSCRIPTEN). Output: ${CMAKE_BINARY_DIR}/hexmesh.mjs (ES6 module exporting
# createHexmeshModule) + hexmesh.wasm, loadable from a page, a module Web Worker and
# Node 20 (web/lib/hexmesher.js and tools/hexmesh.mjs show how).
#
# tools/build-wasm.sh configures and builds this; it sets NODE_PATH=/usr/share/nodejs, which
# em++ -O3 needs for its JS optimizer (TOOLCHAIN.md).

option(HEXMESH_WASM_SIMD "Compile the WebAssembly build with -msimd128" OFF)
set(HEXMESH_WASM_EXTRA_FLAGS "" CACHE STRING
    "Extra compile+link flags for the core and the module (experiments, e.g. --profiling-funcs)")

add_executable(hexmesh_wasm bindings.cpp)
target_link_libraries(hexmesh_wasm PRIVATE hexmesh_core)
target_include_directories(hexmesh_wasm PRIVATE ${PROJECT_SOURCE_DIR})

if(HEXMESH_WASM_SIMD)
  foreach(stage ${HEXMESH_STAGES})
    get_target_property(_type hexmesh_${stage} TYPE)
    if(NOT _type STREQUAL "INTERFACE_LIBRARY")
      target_compile_options(hexmesh_${stage} PRIVATE -msimd128)
    endif()
  endforeach()
  target_compile_options(hexmesh_wasm PRIVATE -msimd128)
  target_link_options(hexmesh_wasm PRIVATE -msimd128)
endif()

if(HEXMESH_WASM_EXTRA_FLAGS)
  separate_arguments(_extra UNIX_COMMAND "${HEXMESH_WASM_EXTRA_FLAGS}")
  foreach(stage ${HEXMESH_STAGES})
    get_target_property(_type hexmesh_${stage} TYPE)
    if(NOT _type STREQUAL "INTERFACE_LIBRARY")
      target_compile_options(hexmesh_${stage} PRIVATE ${_extra})
    endif()
  endforeach()
  target_compile_options(hexmesh_wasm PRIVATE ${_extra})
  target_link_options(hexmesh_wasm PRIVATE ${_extra})
endif()

target_compile_options(hexmesh_wasm PRIVATE -O3 -fexceptions)
target_link_options(hexmesh_wasm PRIVATE
  -O3
  -fexceptions
  --bind
  -sMODULARIZE=1
  -sEXPORT_ES6=1
  -sEXPORT_NAME=createHexmeshModule
  -sENVIRONMENT=web,worker,node
  -sALLOW_MEMORY_GROWTH=1
  -sMAXIMUM_MEMORY=4GB
  -sINITIAL_MEMORY=32MB
  # Do not install process-wide 'uncaughtException'/'unhandledRejection' handlers in node.
  -sNODEJS_CATCH_EXIT=0
  -sNODEJS_CATCH_REJECTION=0
  --pre-js ${CMAKE_CURRENT_SOURCE_DIR}/node_compat.js
)
set_property(TARGET hexmesh_wasm APPEND PROPERTY LINK_DEPENDS
  ${CMAKE_CURRENT_SOURCE_DIR}/node_compat.js)
set_target_properties(hexmesh_wasm PROPERTIES
  OUTPUT_NAME hexmesh
  SUFFIX ".mjs"
  RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
