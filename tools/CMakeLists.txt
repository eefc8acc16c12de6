add_executable(hexmesh hexmesh_cli.cpp)
target_link_libraries(hexmesh PRIVATE hexmesh_core)

add_executable(hexmesh_bench_stl bench_stl.cpp)
target_link_libraries(hexmesh_bench_stl PRIVATE hexmesh_core)

if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/bench_bvh.cpp)
  add_executable(hexmesh_bench_bvh bench_bvh.cpp)
  target_link_libraries(hexmesh_bench_bvh PRIVATE hexmesh_core)
endif()

# The CLI sits at the top of the build tree: build/native/hexmesh.
set_target_properties(hexmesh PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})

add_executable(hexmesh_bench_smooth bench_smooth.cpp)
target_link_libraries(hexmesh_bench_smooth PRIVATE hexmesh_core)
