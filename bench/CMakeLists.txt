# Benchmarks: built with the project, run by bench/run (not by ctest).
add_executable(fluid_cost fluid_cost.cpp)
target_link_libraries(fluid_cost PRIVATE vgl_engine vgl_warnings)
add_executable(speed_error speed_error.cpp)
target_link_libraries(speed_error PRIVATE vgl_engine vgl_warnings)
add_executable(stage_cost stage_cost.cpp)
target_link_libraries(stage_cost PRIVATE vgl_engine vgl_warnings)
