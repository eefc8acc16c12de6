cmake_minimum_required(VERSION 3.16)
project(hexmesh CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(HEXMESH_TESTS "Build the GoogleTest suites (native only)" ON)
option(HEXMESH_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(HEXMESH_FUZZ "Build the libFuzzer targets (clang only)" OFF)
option(HEXMESH_TOOLS "Build the CLI and the benchmarks (tools/; native only)" ON)

# Same floating-point contraction rules natively and in WebAssembly, so both builds give
# the same numbers (geogram's Emscripten settings do the same).
add_compile_options(-ffp-contract=off -Wall -Wextra)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  # GCC 12 false positives on std::vector inserts at -O3 (GCC bugs 105329, 105651).
  add_compile_options(-Wno-restrict -Wno-stringop-overflow)
endif()
if(HEXMESH_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=address,undefined)
endif()

set(EIGEN3_INCLUDE_DIR /usr/include/eigen3 CACHE PATH "Eigen 3 headers (Debian libeigen3-dev)")
if(NOT EXISTS ${EIGEN3_INCLUDE_DIR}/Eigen/Core)
  message(FATAL_ERROR "Eigen not found in ${EIGEN3_INCLUDE_DIR}: run tools/bootstrap")
endif()

# Pipeline stages, in data-flow order; each is a folder of core/ and a library hexmesh_<stage>.
set(HEXMESH_STAGES util io quality geometry features field grid mesh match smooth pipeline)
add_subdirectory(core)
if(EMSCRIPTEN)
  add_subdirectory(wasm)
else()
  if(HEXMESH_TOOLS)
    add_subdirectory(tools)
  endif()
  if(HEXMESH_TESTS)
    enable_testing()
    add_subdirectory(tests)
  endif()
endif()
