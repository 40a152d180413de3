# The OpenAPI document is embedded in the program (served at /api/openapi.yaml).
set(VGL_API_YAML ${PROJECT_SOURCE_DIR}/docs/api.yaml)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${VGL_API_YAML})
file(READ ${VGL_API_YAML} VGL_API_YAML_TEXT)
configure_file(src/openapi.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/generated/openapi.cpp @ONLY)

add_library(vgl_server
  src/http_server.cpp
  src/router.cpp
  src/handlers.cpp
  src/job_queue.cpp
  src/slurm_executor.cpp
  src/store.cpp
  src/sse.cpp
  src/estimate.cpp
  src/log.cpp
  ${CMAKE_CURRENT_BINARY_DIR}/generated/openapi.cpp)
target_include_directories(vgl_server PUBLIC include PRIVATE src)
target_link_libraries(vgl_server
  PUBLIC vgl_lab Boost::headers Threads::Threads nlohmann_json::nlohmann_json
  PRIVATE vgl_warnings vgl_version SQLite::SQLite3 vgl_render)
