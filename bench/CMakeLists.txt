# Benchmarks: built with the project (VGL_BENCH), run by hand or by bench/run_all.sh (not by ctest).
add_executable(fluid_cost fluid_cost.cpp)
target_link_libraries(fluid_cost PRIVATE vgl_lab vgl_warnings)
add_executable(speed_error speed_error.cpp)
target_link_libraries(speed_error PRIVATE vgl_lab vgl_warnings)
add_executable(stage_cost stage_cost.cpp)
target_link_libraries(stage_cost PRIVATE vgl_lab vgl_warnings)
# The contacts' time step against the stability limit (docs/benchmarks.md, "How large a time step").
add_executable(time_step_bound time_step_bound.cpp)
target_link_libraries(time_step_bound PRIVATE vgl_lab vgl_warnings)

# Engine throughput: particle-steps per second of Scene::step() on a settled dense packing.
add_executable(engine_throughput engine_throughput.cpp)
target_link_libraries(engine_throughput PRIVATE vgl_lab vgl_warnings nlohmann_json::nlohmann_json)

# The same benchmark on an engine built with -DVGL_STAGE_TIMERS: the time split per stage of
# the step (a clock read per stage; the ordinary engine above carries none).
vgl_add_engine_library(vgl_engine_timed)
set_target_properties(vgl_engine_timed PROPERTIES EXCLUDE_FROM_ALL ON)
target_compile_definitions(vgl_engine_timed PUBLIC VGL_STAGE_TIMERS)
vgl_add_lab_library(vgl_lab_timed vgl_engine_timed)
set_target_properties(vgl_lab_timed PROPERTIES EXCLUDE_FROM_ALL ON)
add_executable(engine_stage_times EXCLUDE_FROM_ALL engine_throughput.cpp)
target_link_libraries(engine_stage_times PRIVATE vgl_lab_timed vgl_warnings nlohmann_json::nlohmann_json)

# Reference solutions for the standard tests (bench/run_all.sh runs it).
add_executable(reference reference.cpp)
target_link_libraries(reference PRIVATE vgl_lab vgl_server vgl_warnings nlohmann_json::nlohmann_json)

# Milliseconds per frame of the off-screen renderer (docs/benchmarks.md, "How fast is a picture").
add_executable(render_cost render_cost.cpp)
target_link_libraries(render_cost PRIVATE vgl_render vgl_warnings)

# The coupled test at real soils' permeability: cost against k and the coupling interval.
add_executable(fluid_permeability fluid_permeability.cpp)
target_link_libraries(fluid_permeability PRIVATE vgl_lab vgl_warnings nlohmann_json::nlohmann_json)

# Preparation and consolidation to a state: steps, seconds and the landing error per size.
add_executable(preparation_cost preparation_cost.cpp)
target_link_libraries(preparation_cost PRIVATE vgl_lab vgl_warnings)
