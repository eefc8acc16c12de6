find_package(GTest REQUIRED)
include(GoogleTest)

# One test binary per stage: tests/unit/<stage>_*test.cpp -> hexmesh_<stage>_tests.
# Default: $HEXMESH_SHARED_DIR when set at configure time (as tools/test and tools/sanitize
# read it), else ../shared next to the checkout.
if(DEFINED ENV{HEXMESH_SHARED_DIR})
  set(_shared_default "$ENV{HEXMESH_SHARED_DIR}")
else()
  set(_shared_default "${PROJECT_SOURCE_DIR}/../shared")
endif()
set(HEXMESH_SHARED_DIR "${_shared_default}" CACHE PATH "the read-only shared/ folder (corpus, judge)")
foreach(stage ${HEXMESH_STAGES})
  file(GLOB _tsrc CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/${stage}_*test.cpp)
  if(_tsrc)
    add_executable(hexmesh_${stage}_tests ${_tsrc})
    target_link_libraries(hexmesh_${stage}_tests PRIVATE hexmesh_${stage} GTest::gtest_main)
    target_compile_definitions(hexmesh_${stage}_tests PRIVATE
      HEXMESH_SHARED_DIR="${HEXMESH_SHARED_DIR}" HEXMESH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
    gtest_discover_tests(hexmesh_${stage}_tests DISCOVERY_TIMEOUT 60)
  endif()
endforeach()
# The staged-fit test builds its folded input with the grid, core and matching stages.
target_link_libraries(hexmesh_smooth_tests PRIVATE hexmesh_match hexmesh_grid hexmesh_mesh)
