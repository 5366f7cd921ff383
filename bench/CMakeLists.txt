# Google Benchmark programs (bench/bench_<area>.cpp). Each reports loopbound against a
# baseline run in the same process; ratios go into the README.
file(GLOB loopbound_bench_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench_*.cpp)
foreach(source ${loopbound_bench_sources})
  get_filename_component(name ${source} NAME_WE)
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE loopbound loopbound_verify benchmark::benchmark
                        OpenSubdiv::osdCPU TBB::tbb)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/src)
  target_compile_definitions(${name} PRIVATE
    LOOPBOUND_DATA_DIR="${PROJECT_SOURCE_DIR}/data"
    LOOPBOUND_SHARED_DATA_DIR="${LOOPBOUND_SHARED_DATA}")
endforeach()

# Not a benchmark: the measurement of docs/design/regular-tiles.md (a proposal).
add_executable(experiment_regular_tiles ${CMAKE_CURRENT_SOURCE_DIR}/experiment_regular_tiles.cpp)
target_link_libraries(experiment_regular_tiles PRIVATE loopbound)
target_compile_definitions(experiment_regular_tiles PRIVATE
  LOOPBOUND_DATA_DIR="${PROJECT_SOURCE_DIR}/data"
  LOOPBOUND_SHARED_DATA_DIR="${LOOPBOUND_SHARED_DATA}")

# Not a benchmark: the measurement of a proposal for the per-frame path (issue 4), carrying
# certified bounds to moved control points (its header comment).
add_executable(experiment_bound_transport ${CMAKE_CURRENT_SOURCE_DIR}/experiment_bound_transport.cpp)
target_link_libraries(experiment_bound_transport PRIVATE loopbound)
target_include_directories(experiment_bound_transport PRIVATE ${PROJECT_SOURCE_DIR}/tests)  # (descendant_limits.h)
target_compile_definitions(experiment_bound_transport PRIVATE
  LOOPBOUND_DATA_DIR="${PROJECT_SOURCE_DIR}/data"
  LOOPBOUND_SHARED_DATA_DIR="${LOOPBOUND_SHARED_DATA}")
