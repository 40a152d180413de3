add_library(vgl_engine
  src/engine/grains.cpp
  src/engine/walls.cpp
  src/engine/neighbour_search.cpp
  src/engine/scene.cpp
  src/engine/pair_kernel_avx512.cpp
  src/engine/integrate_avx512.cpp
  src/engine/packing.cpp
  src/engine/pore_fluid.cpp
  src/lab/triaxial_cell.cpp
  src/lab/run.cpp
  src/lab/request.cpp
  src/lab/presets.cpp
  src/lab/output.cpp)
target_include_directories(vgl_engine PUBLIC include)
# The step's sqrt without the errno branch; the results are the same bits (IEEE sqrt either way).
set_source_files_properties(src/engine/scene.cpp PROPERTIES COMPILE_OPTIONS -fno-math-errno)
target_link_libraries(vgl_engine
  PUBLIC Eigen3::Eigen OpenMP::OpenMP_CXX nlohmann_json::nlohmann_json
  PRIVATE vgl_warnings vgl_version)
