add_library(vgl_test_main OBJECT test_main.cpp)
target_link_libraries(vgl_test_main PUBLIC Catch2::Catch2)

# Foundation: the CLI and the service answer.
add_executable(test_foundation test_foundation.cpp $<TARGET_OBJECTS:vgl_test_main>)
target_link_libraries(test_foundation PRIVATE vgl_server vgl_version vgl_warnings Catch2::Catch2 Boost::headers Threads::Threads nlohmann_json::nlohmann_json)
target_compile_definitions(test_foundation PRIVATE VGL_BINARY="$<TARGET_FILE:vgl>")
add_dependencies(test_foundation vgl)
add_test(NAME foundation COMMAND test_foundation)

# Engine: contact law, walls, neighbour search, guards.
add_executable(test_engine test_engine_contacts.cpp test_engine_scene.cpp test_engine_thread_shares.cpp test_engine_time_step.cpp $<TARGET_OBJECTS:vgl_test_main>)
target_link_libraries(test_engine PRIVATE vgl_lab vgl_warnings Catch2::Catch2)
add_test(NAME engine COMMAND test_engine)
# One engine thread per test process: ctest runs suites side by side on a 2-core machine.
set_tests_properties(engine PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=1")

# Triaxial procedure: drained, constant volume, cyclic.
add_executable(test_triaxial test_triaxial.cpp $<TARGET_OBJECTS:vgl_test_main>)
target_link_libraries(test_triaxial PRIVATE vgl_lab vgl_warnings Catch2::Catch2)
add_test(NAME triaxial COMMAND test_triaxial)
set_tests_properties(triaxial PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=1")

# The request contract: parsing, refusals, presets, `vgl validate` / `vgl presets`, docs/request.md.
add_executable(test_request test_request.cpp $<TARGET_OBJECTS:vgl_test_main>)
target_link_libraries(test_request PRIVATE vgl_lab vgl_warnings Catch2::Catch2 nlohmann_json::nlohmann_json)
target_compile_definitions(test_request PRIVATE VGL_BINARY="$<TARGET_FILE:vgl>" VGL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(test_request vgl)
add_test(NAME request COMMAND test_request)

# Pore fluid: diffusion, Skempton's B, coupled undrained against constant volume.
add_executable(test_fluid test_fluid.cpp $<TARGET_OBJECTS:vgl_test_main>)
target_link_libraries(test_fluid PRIVATE vgl_lab vgl_warnings Catch2::Catch2)
add_test(NAME fluid COMMAND test_fluid)
set_tests_properties(fluid PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=1")

# The lab service: units, the REST API in-process, restarts as a child process.
foreach(suite units api restart hostile)
  add_executable(test_server_${suite} test_server_${suite}.cpp $<TARGET_OBJECTS:vgl_test_main>)
  target_link_libraries(test_server_${suite} PRIVATE vgl_server vgl_lab vgl_render vgl_version vgl_warnings Catch2::Catch2
                        Boost::headers Threads::Threads nlohmann_json::nlohmann_json SQLite::SQLite3)
  target_compile_definitions(test_server_${suite} PRIVATE VGL_BINARY="$<TARGET_FILE:vgl>" VGL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  add_dependencies(test_server_${suite} vgl)
  add_test(NAME server_${suite} COMMAND test_server_${suite})
  set_tests_properties(server_${suite} PROPERTIES TIMEOUT 600 LABELS server ENVIRONMENT "OMP_NUM_THREADS=1")
endforeach()
set_tests_properties(server_restart PROPERTIES RUN_SERIAL TRUE)

# Hard cases: requests at the edges of the model end sensibly or with a clear error.
add_executable(test_hard_cases test_hard_cases.cpp $<TARGET_OBJECTS:vgl_test_main>)
target_link_libraries(test_hard_cases PRIVATE vgl_lab vgl_warnings Catch2::Catch2)
add_test(NAME hard_cases COMMAND test_hard_cases)
set_tests_properties(hard_cases PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=1")

# Pinned results: a short drained and a short coupled test hash to the values in the test.
add_executable(test_pinned_results test_pinned_results.cpp $<TARGET_OBJECTS:vgl_test_main>)
target_link_libraries(test_pinned_results PRIVATE vgl_lab vgl_warnings Catch2::Catch2)
target_compile_definitions(test_pinned_results PRIVATE VGL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_test(NAME pinned_results COMMAND test_pinned_results)
set_tests_properties(pinned_results PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=1")

# The command line: exit codes, --out checks, no progress bar off a terminal.
add_executable(test_cli test_cli.cpp $<TARGET_OBJECTS:vgl_test_main>)
target_link_libraries(test_cli PRIVATE vgl_warnings Catch2::Catch2 nlohmann_json::nlohmann_json)
target_compile_definitions(test_cli PRIVATE VGL_BINARY="$<TARGET_FILE:vgl>" VGL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(test_cli vgl)
add_test(NAME cli COMMAND test_cli)
set_tests_properties(cli PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=1")

# Installed: cmake --install, vgl serve from another folder, cpack -G DEB with its dependencies.
add_test(NAME install COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/install/test_install.sh ${CMAKE_BINARY_DIR})
set_tests_properties(install PROPERTIES TIMEOUT 120 RUN_SERIAL TRUE)

# Sweeps (expansion, vgl sweep, /api/sweeps) and the Slurm executor's pure parts.
add_executable(test_sweep test_sweep.cpp $<TARGET_OBJECTS:vgl_test_main>)
target_link_libraries(test_sweep PRIVATE vgl_server vgl_lab vgl_version vgl_warnings Catch2::Catch2 Boost::headers
                      Threads::Threads nlohmann_json::nlohmann_json)
target_compile_definitions(test_sweep PRIVATE VGL_BINARY="$<TARGET_FILE:vgl>" VGL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(test_sweep vgl)
add_test(NAME sweep COMMAND test_sweep)
set_tests_properties(sweep PROPERTIES TIMEOUT 300 ENVIRONMENT "OMP_NUM_THREADS=1")

# The Slurm executor end to end on a one-node cluster this test starts (slurm-wlm, munge).
find_package(Python3 REQUIRED COMPONENTS Interpreter)
add_test(NAME slurm COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/slurm/test_slurm_executor.py
                              $<TARGET_FILE:vgl> ${PROJECT_SOURCE_DIR})
set_tests_properties(slurm PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE)

# The renderer and the snapshot state: known scenes, round trips, VTK XML, force chains.
add_executable(test_render test_render.cpp $<TARGET_OBJECTS:vgl_test_main>)
target_link_libraries(test_render PRIVATE vgl_render vgl_lab vgl_warnings Catch2::Catch2)
add_test(NAME render COMMAND test_render)
set_tests_properties(render PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=1;LP_NUM_THREADS=1")

# The browser laboratory in Debian's chromium (playwright-core and axe-core from web/'s lock file;
# scripts/install-deps installs them). Screenshots: build/web-artifacts/.
find_program(VGL_NODE node)
if(VGL_NODE)
  add_test(NAME web COMMAND ${VGL_NODE} --test ${PROJECT_SOURCE_DIR}/tests/web/ui.test.mjs)
  set_tests_properties(web PROPERTIES TIMEOUT 300 LABELS web
    ENVIRONMENT "VGL_BINARY=$<TARGET_FILE:vgl>;VGL_SOURCE_DIR=${PROJECT_SOURCE_DIR};VGL_ARTIFACTS=${CMAKE_BINARY_DIR}/web-artifacts;OMP_NUM_THREADS=1")
else()
  message(WARNING "node not found: the browser tests (tests/web) are not registered; run scripts/install-deps")
endif()

# The specimen's state: targets, refusals, reuse bit for bit, the teaching presets; the sweep
# over grain sets, seeds and stresses is a test of its own (the slowest of these).
add_executable(test_specimen test_specimen.cpp $<TARGET_OBJECTS:vgl_test_main>)
target_link_libraries(test_specimen PRIVATE vgl_lab vgl_warnings Catch2::Catch2 nlohmann_json::nlohmann_json)
add_test(NAME specimen COMMAND test_specimen)
add_test(NAME specimen_sweep COMMAND test_specimen "[.sweep]")
add_test(NAME preset_bonded COMMAND test_specimen "[.bonded_preset]")
set_tests_properties(preset_bonded PROPERTIES COST 1000)  # the longest: start it first
set_tests_properties(specimen specimen_sweep preset_bonded PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=1;VGL_PRESETS_DIR=${PROJECT_SOURCE_DIR}/presets")
