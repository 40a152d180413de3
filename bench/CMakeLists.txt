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

# One neighbour build (cell grid, candidates, history, incidence) on one and two threads.
add_executable(neighbour_build neighbour_build.cpp)
target_link_libraries(neighbour_build PRIVATE vgl_lab vgl_warnings)

# Engine throughput: particle-steps per second of Scene::step() on a settled dense packing.
add_executable(engine_throughput engine_throughput.cpp)
target_link_libraries(engine_throughput PRIVATE vgl_lab vgl_warnings nlohmann_json::nlohmann_json)

# The engine keeps its stage clock always (StageSeconds); engine_throughput prints the split.
# This name stays for bench/run_engine_bench.sh and run_all.sh: the same program.
add_executable(engine_stage_times EXCLUDE_FROM_ALL engine_throughput.cpp)
target_link_libraries(engine_stage_times PRIVATE vgl_lab vgl_warnings nlohmann_json::nlohmann_json)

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

# The run-time estimate's speed probe on each kernel of this CPU.
add_executable(speed_probe speed_probe.cpp)
target_link_libraries(speed_probe PRIVATE vgl_lab vgl_warnings)

# One fluid step's grain-side cost (spreading, solve, forces) on one and two threads.
add_executable(fluid_update fluid_update.cpp)
target_link_libraries(fluid_update PRIVATE vgl_lab vgl_warnings)

# The eigenvalue bound's cost per build (the operator's build, its product, a power iteration)
# on one and two threads (docs/benchmarks.md, "Session 19").
add_executable(eigen_bound_cost eigen_bound_cost.cpp)
target_link_libraries(eigen_bound_cost PRIVATE vgl_lab vgl_warnings)

# The paper's main claim (coupled undrained at k = 1e-14 against constant volume) over seeds, on
# the specimen of tests/test_fluid.cpp (docs/model.md, "The cylinder's axis").
add_executable(main_claim_seeds main_claim_seeds.cpp)
target_include_directories(main_claim_seeds PRIVATE ${PROJECT_SOURCE_DIR}/tests)
target_link_libraries(main_claim_seeds PRIVATE vgl_lab vgl_warnings)

# A range end's consolidation step by step: porosity, unbalanced force and wall stress error.
add_executable(range_end_trace range_end_trace.cpp)
target_link_libraries(range_end_trace PRIVATE vgl_lab vgl_warnings nlohmann_json::nlohmann_json)
