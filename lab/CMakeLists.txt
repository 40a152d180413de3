# The laboratory: request contract, specimen preparation, the triaxial procedure, presets,
# result writers. A test runs from a request (a value) to records and events (a sink).
# A function, so that bench/ can build it once more over the engine with stage timers.
function(vgl_add_lab_library name engine)
  add_library(${name}
    ${PROJECT_SOURCE_DIR}/lab/src/triaxial_cell.cpp
    ${PROJECT_SOURCE_DIR}/lab/src/run.cpp
    ${PROJECT_SOURCE_DIR}/lab/src/estimate.cpp
    ${PROJECT_SOURCE_DIR}/lab/src/specimen.cpp
    ${PROJECT_SOURCE_DIR}/lab/src/request.cpp
    ${PROJECT_SOURCE_DIR}/lab/src/json_text.cpp
    ${PROJECT_SOURCE_DIR}/lab/src/presets.cpp
    ${PROJECT_SOURCE_DIR}/lab/src/output.cpp
    ${PROJECT_SOURCE_DIR}/lab/src/sweep.cpp
    ${PROJECT_SOURCE_DIR}/lab/src/snapshot.cpp)
  target_include_directories(${name} PUBLIC ${PROJECT_SOURCE_DIR}/lab/include)
  target_link_libraries(${name} PUBLIC ${engine} nlohmann_json::nlohmann_json PRIVATE vgl_warnings)
endfunction()

vgl_add_lab_library(vgl_lab vgl_engine)
