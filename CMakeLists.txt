# loopbound: certified adaptive refinement of Loop subdivision surfaces
# (Wu & Peters, "Bounds for Adaptive Subdivision Surface Refinement").
cmake_minimum_required(VERSION 3.22)
project(loopbound VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")
include(GNUInstallDirs)

option(LOOPBOUND_WARNINGS_AS_ERRORS "Treat compiler warnings as errors (CI)" OFF)
option(LOOPBOUND_BUILD_TESTS "Build the GoogleTest suite" ON)
option(LOOPBOUND_BUILD_BENCH "Build the Google Benchmark programs" ON)
option(LOOPBOUND_REGENERATE_TABLES
       "Re-run tools/gen_tables at build time instead of using the checked-in tables" OFF)
set(LOOPBOUND_SHARED_DATA "${CMAKE_CURRENT_SOURCE_DIR}/../shared/data" CACHE PATH
    "Directory of real test meshes (../shared/data); tests that need it are skipped when absent")

include(LoopboundDependencies)
include(LoopboundWarnings)

add_subdirectory(src)
add_subdirectory(tools)
if(LOOPBOUND_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(LOOPBOUND_BUILD_BENCH)
  add_subdirectory(bench)
endif()
