cmake_minimum_required(VERSION 3.25)
project(vgl VERSION 0.1.0 DESCRIPTION "Virtual geotechnical laboratory" LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(VGL_WERROR "Treat warnings as errors" OFF)
option(VGL_SANITIZE "Build with AddressSanitizer and UBSan" OFF)
option(VGL_NATIVE "Tune for the build machine (-march=native)" OFF)
option(VGL_BENCH "Build the benchmarks (bench/)" ON)
option(VGL_FUZZ "Build the libFuzzer targets (clang; scripts/fuzz)" OFF)
include(CTest)  # BUILD_TESTING (ON by default); OFF builds without Catch2 and tests/

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

add_library(vgl_warnings INTERFACE)
target_compile_options(vgl_warnings INTERFACE -Wall -Wextra -Wpedantic $<$<BOOL:${VGL_WERROR}>:-Werror>)
if(VGL_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()
if(VGL_FUZZ)  # every library instrumented for coverage; a UBSan report is a crash
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined
                      -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()
# No fused multiply-add: every instruction set (and the vector clones of the pair kernel) then
# rounds alike, so a run gives the same bits on any x86-64.
add_compile_options(-ffp-contract=off)
if(VGL_NATIVE)
  add_compile_options(-march=native)
endif()

# Dependencies: Debian's packages only (scripts/install-deps holds the list).
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenMP REQUIRED COMPONENTS CXX)
find_package(Boost 1.74 REQUIRED)
find_package(Threads REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(PNG REQUIRED)
find_package(Freetype REQUIRED)
find_package(CLI11 REQUIRED)
if(BUILD_TESTING)
  find_package(Catch2 2.13 REQUIRED)
endif()
find_package(PkgConfig REQUIRED)
pkg_check_modules(OSMESA REQUIRED IMPORTED_TARGET osmesa)

configure_file(cmake/version.hpp.in ${CMAKE_BINARY_DIR}/generated/vgl/version.hpp @ONLY)
add_library(vgl_version INTERFACE)
target_include_directories(vgl_version INTERFACE ${CMAKE_BINARY_DIR}/generated)

add_subdirectory(engine)
add_subdirectory(lab)
add_subdirectory(renderer)
add_subdirectory(server)
add_subdirectory(cli)

if(BUILD_TESTING)
  add_subdirectory(tests)
endif()
if(VGL_BENCH)
  add_subdirectory(bench)
endif()
if(VGL_FUZZ)
  add_subdirectory(tests/fuzz)
endif()

# Installed layout: bin/vgl, share/vgl/{presets,web}; vgl finds both relative to its own prefix.
include(GNUInstallDirs)
install(TARGETS vgl RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY presets/ DESTINATION ${CMAKE_INSTALL_DATADIR}/vgl/presets FILES_MATCHING PATTERN "*.json")
install(DIRECTORY web/ DESTINATION ${CMAKE_INSTALL_DATADIR}/vgl/web
        PATTERN "node_modules" EXCLUDE PATTERN "tests" EXCLUDE
        PATTERN "package.json" EXCLUDE PATTERN "package-lock.json" EXCLUDE)
install(FILES README.md docs/request.md docs/model.md docs/api.yaml DESTINATION ${CMAKE_INSTALL_DOCDIR})

# A Debian package: cpack -G DEB (in build/). Runtime dependencies are Debian's package names.
set(CPACK_PACKAGE_NAME vgl)
set(CPACK_PACKAGE_VENDOR "vgl")
set(CPACK_PACKAGE_CONTACT "vgl maintainers <vgl@localhost>")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "Virtual geotechnical laboratory: fluid-coupled DEM triaxial tests")
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_DEBIAN_PACKAGE_SECTION science)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
# dpkg-shlibdeps reads the program's own shared libraries, so the list is always the one it needs;
# the caption font is data, which it cannot see.
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_PACKAGE_DEPENDS "fonts-dejavu-core")
include(CPack)
