# Benchmarks: built with the project, run by hand or by bench/run_engine_bench.sh (not by ctest).
add_executable(fluid_cost fluid_cost.cpp)
target_link_libraries(fluid_cost PRIVATE vgl_engine vgl_warnings)
add_executable(speed_error speed_error.cpp)
target_link_libraries(speed_error PRIVATE vgl_engine vgl_warnings)
add_executable(stage_cost stage_cost.cpp)
target_link_libraries(stage_cost PRIVATE vgl_engine vgl_warnings)

# Engine throughput: particle-steps per second of Scene::step() on a settled dense packing.
add_executable(engine_throughput engine_throughput.cpp)
target_link_libraries(engine_throughput PRIVATE vgl_engine vgl_warnings nlohmann_json::nlohmann_json)

# The same benchmark on an engine built with -DVGL_STAGE_TIMERS: the time split per stage of
# the step (a clock read per stage; the ordinary engine above carries none).
get_target_property(vgl_engine_sources vgl_engine SOURCES)
list(TRANSFORM vgl_engine_sources PREPEND ${PROJECT_SOURCE_DIR}/engine/)
add_library(vgl_engine_timed STATIC EXCLUDE_FROM_ALL ${vgl_engine_sources})
target_include_directories(vgl_engine_timed PUBLIC ${PROJECT_SOURCE_DIR}/engine/include)
target_compile_definitions(vgl_engine_timed PUBLIC VGL_STAGE_TIMERS)
set_source_files_properties(${PROJECT_SOURCE_DIR}/engine/src/engine/scene.cpp PROPERTIES COMPILE_OPTIONS -fno-math-errno)
target_link_libraries(vgl_engine_timed
  PUBLIC Eigen3::Eigen OpenMP::OpenMP_CXX nlohmann_json::nlohmann_json
  PRIVATE vgl_warnings vgl_version)
add_executable(engine_stage_times EXCLUDE_FROM_ALL engine_throughput.cpp)
target_link_libraries(engine_stage_times PRIVATE vgl_engine_timed vgl_warnings nlohmann_json::nlohmann_json)

# Reference solutions for the standard tests (bench/run_references.sh).
add_executable(reference reference.cpp)
target_link_libraries(reference PRIVATE vgl_engine vgl_server vgl_warnings nlohmann_json::nlohmann_json)
