# The coupled DEM: grains, contacts, walls, neighbour search, pore fluid. Physics only.
# A function, so that bench/ can build the same sources once more with stage timers.
function(vgl_add_engine_library name)
  add_library(${name}
    ${PROJECT_SOURCE_DIR}/engine/src/grains.cpp
    ${PROJECT_SOURCE_DIR}/engine/src/walls.cpp
    ${PROJECT_SOURCE_DIR}/engine/src/neighbour_search.cpp
    ${PROJECT_SOURCE_DIR}/engine/src/scene.cpp
    ${PROJECT_SOURCE_DIR}/engine/src/stability.cpp
    ${PROJECT_SOURCE_DIR}/engine/src/thread_shares.cpp
    ${PROJECT_SOURCE_DIR}/engine/src/pair_kernel_avx512.cpp
    ${PROJECT_SOURCE_DIR}/engine/src/integrate_avx512.cpp
    ${PROJECT_SOURCE_DIR}/engine/src/fluid_kernels_avx512.cpp
    ${PROJECT_SOURCE_DIR}/engine/src/pair_kernel_avx2.cpp
    ${PROJECT_SOURCE_DIR}/engine/src/integrate_avx2.cpp
    ${PROJECT_SOURCE_DIR}/engine/src/packing.cpp
    ${PROJECT_SOURCE_DIR}/engine/src/pore_fluid.cpp)
  target_include_directories(${name} PUBLIC ${PROJECT_SOURCE_DIR}/engine/include)
  target_link_libraries(${name} PUBLIC Eigen3::Eigen OpenMP::OpenMP_CXX PRIVATE vgl_warnings)
  # The step's sqrt without the errno branch; the results are the same bits (IEEE sqrt either way).
  set_source_files_properties(${PROJECT_SOURCE_DIR}/engine/src/scene.cpp TARGET_DIRECTORY ${name}
                              PROPERTIES COMPILE_OPTIONS -fno-math-errno)
endfunction()

vgl_add_engine_library(vgl_engine)
