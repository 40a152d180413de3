# libFuzzer targets (clang only): scripts/fuzz configures a separate build (build-fuzz/) with
# VGL_FUZZ=ON, builds these and runs each for a bounded time over tests/fuzz/corpus/.
foreach(target request http router)
  add_executable(fuzz_${target} fuzz_${target}.cpp)
  target_link_libraries(fuzz_${target} PRIVATE vgl_server vgl_lab Boost::headers nlohmann_json::nlohmann_json)
  target_compile_definitions(fuzz_${target} PRIVATE VGL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  target_link_options(fuzz_${target} PRIVATE -fsanitize=fuzzer)
endforeach()
