cmake_minimum_required(VERSION 3.25)
project(orthosim VERSION 0.1.0 LANGUAGES CXX)

# One library (src/orthosim/<module>/*.cpp), the CLI (apps/orthosim/*.cpp), one GoogleTest
# executable per module (tests/<module>/*.cpp) and one Google Benchmark executable per file in
# bench/. Sources are globbed so that a new file in a module needs no edit here.

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(ORTHOSIM_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(ORTHOSIM_BUILD_BENCH "Build the benchmarks" ON)
option(ORTHOSIM_FUZZ "Build libFuzzer targets (needs clang)" OFF)
# Unity batches: every file pays again for Eigen, nlohmann json, TBB and GoogleTest, and CLI11 2.1
# (header-only) emits ~120 kB of code into each file that includes it. Compiled file by file, the
# two builds of CI overran its time; in batches a clean Release build needs 1,160 s of compiler
# time instead of 2,580 s (2.0 GHz Xeon). The price: names at namespace scope, anonymous
# namespaces included, must not repeat across the files of a target (the compiler reports a
# clash), and a one-file edit recompiles its batch. Turn it off for quick edit-compile cycles.
option(ORTHOSIM_UNITY_BUILD "Compile each target in unity batches (faster clean builds)" ON)
set(CMAKE_UNITY_BUILD ${ORTHOSIM_UNITY_BUILD})

# ccache, when present, only speeds up rebuilds across work trees; the build does not need it.
find_program(ORTHOSIM_CCACHE ccache)
if(ORTHOSIM_CCACHE)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${ORTHOSIM_CCACHE})
endif()

# OpenVDB 10 ships a find module (FindOpenVDB.cmake), not a package config: look for it under
# every prefix CMake searches, in the multiarch, plain and lib64 library folders.
set(ORTHOSIM_OPENVDB_MODULE_HINTS)
foreach(prefix ${OpenVDB_ROOT} ${CMAKE_PREFIX_PATH} ${CMAKE_SYSTEM_PREFIX_PATH})
  list(APPEND ORTHOSIM_OPENVDB_MODULE_HINTS ${prefix}/lib/${CMAKE_LIBRARY_ARCHITECTURE}/cmake/OpenVDB
       ${prefix}/lib/cmake/OpenVDB ${prefix}/lib64/cmake/OpenVDB ${prefix}/share/OpenVDB/cmake)
endforeach()
find_path(ORTHOSIM_OPENVDB_MODULE_DIR FindOpenVDB.cmake PATHS ${ORTHOSIM_OPENVDB_MODULE_HINTS} NO_DEFAULT_PATH
          DOC "Folder of OpenVDB's FindOpenVDB.cmake")
if(NOT ORTHOSIM_OPENVDB_MODULE_DIR)
  message(FATAL_ERROR "FindOpenVDB.cmake not found (install libopenvdb-dev, or set "
                      "ORTHOSIM_OPENVDB_MODULE_DIR or OpenVDB_ROOT)")
endif()
list(APPEND CMAKE_MODULE_PATH ${ORTHOSIM_OPENVDB_MODULE_DIR} ${PROJECT_SOURCE_DIR}/cmake)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(TBB REQUIRED)
find_package(fmt REQUIRED)
find_package(Threads REQUIRED)
find_package(OpenVDB REQUIRED)
find_package(Open3D REQUIRED)
find_package(GTest REQUIRED)

set(ORTHOSIM_WARNINGS -Wall -Wextra -Wpedantic)
if(ORTHOSIM_FUZZ)
  # Coverage instrumentation for the library the fuzz targets call (clang only).
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()
if(ORTHOSIM_SANITIZE)
  # UBSan without its null, alignment, pointer-overflow, object-size and vptr checks: GCC puts
  # them on every Eigen coefficient access. With them, at -O2 -g, calibration/pivot.cpp took 211 s
  # to compile (38 s without them at the Makefile's -O1 -g1) and the sanitizer half of CI overran
  # its time. A null dereference is still reported by ASan's SEGV handler, an overrun by ASan.
  add_compile_options(-fsanitize=address,undefined
                      -fno-sanitize=null,alignment,pointer-overflow,object-size,vptr
                      -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

configure_file(src/orthosim/core/version.hpp.in ${PROJECT_BINARY_DIR}/generated/orthosim/core/version.hpp @ONLY)

file(GLOB_RECURSE ORTHOSIM_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/orthosim/*.cpp)
add_library(orthosim STATIC ${ORTHOSIM_SOURCES})
set_target_properties(orthosim PROPERTIES UNITY_BUILD_BATCH_SIZE 8)
target_include_directories(orthosim PUBLIC ${PROJECT_SOURCE_DIR}/src ${PROJECT_BINARY_DIR}/generated)
target_compile_options(orthosim PRIVATE ${ORTHOSIM_WARNINGS})
target_link_libraries(orthosim PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json TBB::tbb fmt::fmt
                      Threads::Threads PRIVATE OpenVDB::openvdb Open3D::Open3D)

file(GLOB ORTHOSIM_APP_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/apps/orthosim/*.cpp)
add_executable(orthosim_cli ${ORTHOSIM_APP_SOURCES})
set_target_properties(orthosim_cli PROPERTIES OUTPUT_NAME orthosim RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}
                      UNITY_BUILD_BATCH_SIZE 9)
target_compile_options(orthosim_cli PRIVATE ${ORTHOSIM_WARNINGS})
target_link_libraries(orthosim_cli PRIVATE orthosim CLI11::CLI11)
# The demo runs the chapter-4 study of examples/chapter4.json without needing the source tree.
file(READ ${PROJECT_SOURCE_DIR}/examples/chapter4.json ORTHOSIM_CHAPTER4_JSON)
configure_file(apps/orthosim/embedded_examples.hpp.in ${PROJECT_BINARY_DIR}/generated/embedded_examples.hpp @ONLY)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/examples/chapter4.json)
target_include_directories(orthosim_cli PRIVATE ${PROJECT_BINARY_DIR}/generated)

enable_testing()
include(GoogleTest)
file(GLOB ORTHOSIM_TEST_DIRS LIST_DIRECTORIES true ${PROJECT_SOURCE_DIR}/tests/*)
foreach(dir ${ORTHOSIM_TEST_DIRS})
  get_filename_component(module ${dir} NAME)
  file(GLOB module_tests CONFIGURE_DEPENDS ${dir}/*.cpp)
  if(IS_DIRECTORY ${dir} AND module_tests AND NOT module STREQUAL "fuzz")
    add_executable(test_${module} ${module_tests})
    set_target_properties(test_${module} PROPERTIES UNITY_BUILD_BATCH_SIZE 0)  # one file per module
    target_compile_options(test_${module} PRIVATE ${ORTHOSIM_WARNINGS})
    target_include_directories(test_${module} PRIVATE ${PROJECT_SOURCE_DIR}/tests)
    target_link_libraries(test_${module} PRIVATE orthosim GTest::gtest GTest::gtest_main)
    target_compile_definitions(test_${module} PRIVATE
      ORTHOSIM_CLI="$<TARGET_FILE:orthosim_cli>"
      ORTHOSIM_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
      ORTHOSIM_BINARY_DIR="${PROJECT_BINARY_DIR}")
    add_dependencies(test_${module} orthosim_cli)
    gtest_discover_tests(test_${module} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900)
  endif()
endforeach()

if(ORTHOSIM_BUILD_BENCH AND NOT ORTHOSIM_SANITIZE)
  find_package(benchmark REQUIRED)
  find_package(fcl REQUIRED)
  file(GLOB ORTHOSIM_BENCH_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/bench/*.cpp)
  foreach(src ${ORTHOSIM_BENCH_SOURCES})
    get_filename_component(name ${src} NAME_WE)
    add_executable(bench_${name} ${src})
    target_include_directories(bench_${name} PRIVATE ${PROJECT_SOURCE_DIR}/bench)
    target_link_libraries(bench_${name} PRIVATE orthosim benchmark::benchmark fcl Open3D::Open3D)
    target_compile_definitions(bench_${name} PRIVATE ORTHOSIM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  endforeach()
endif()

if(ORTHOSIM_FUZZ)
  file(GLOB ORTHOSIM_FUZZ_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/tests/fuzz/*.cpp)
  foreach(src ${ORTHOSIM_FUZZ_SOURCES})
    get_filename_component(name ${src} NAME_WE)
    add_executable(fuzz_${name} ${src})
    target_compile_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
    target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
    target_include_directories(fuzz_${name} PRIVATE ${PROJECT_SOURCE_DIR}/tests/fuzz)
    target_link_libraries(fuzz_${name} PRIVATE orthosim)
  endforeach()
endif()
