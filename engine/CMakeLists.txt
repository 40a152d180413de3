add_library(vgl_engine
  src/version.cpp
  src/lab/request.cpp
  src/lab/presets.cpp)
target_include_directories(vgl_engine PUBLIC include)
target_link_libraries(vgl_engine
  PUBLIC Eigen3::Eigen OpenMP::OpenMP_CXX nlohmann_json::nlohmann_json
  PRIVATE vgl_warnings vgl_version)
