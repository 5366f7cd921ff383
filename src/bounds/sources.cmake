# Sources of the bounds module (part of the loopbound library).
target_sources(loopbound PRIVATE ${CMAKE_CURRENT_LIST_DIR}/patch.cpp)
target_sources(loopbound PRIVATE ${CMAKE_CURRENT_LIST_DIR}/estimator.cpp)
# Certified per-valence tables (issue 3): the math (shared with tools/gen_tables), the lookup
# and printer, and the generated data (checked in, or regenerated into the build dir).
target_sources(loopbound PRIVATE ${CMAKE_CURRENT_LIST_DIR}/table_math.cpp
                                 ${CMAKE_CURRENT_LIST_DIR}/tables.cpp)
if(LOOPBOUND_REGENERATE_TABLES)
  set(loopbound_generated_tables ${PROJECT_BINARY_DIR}/generated/loop_tables.cpp)
  add_custom_command(OUTPUT ${loopbound_generated_tables}
    COMMAND ${CMAKE_COMMAND} -E make_directory ${PROJECT_BINARY_DIR}/generated
    COMMAND loopbound_gen_tables --output ${loopbound_generated_tables}
    DEPENDS loopbound_gen_tables
    COMMENT "Generating the certified per-valence tables (loopbound_gen_tables)"
    VERBATIM)
  target_sources(loopbound PRIVATE ${loopbound_generated_tables})
else()
  target_sources(loopbound PRIVATE ${CMAKE_CURRENT_LIST_DIR}/generated/loop_tables.cpp)
endif()
# A-priori bounds and grid weights of regular patches (tiles, docs/design/regular-tiles.md).
target_sources(loopbound PRIVATE ${CMAKE_CURRENT_LIST_DIR}/regular_tile.cpp ${CMAKE_CURRENT_LIST_DIR}/tile_math.cpp
                                 ${CMAKE_CURRENT_LIST_DIR}/generated/tile_constants.cpp)
target_sources(loopbound PRIVATE ${CMAKE_CURRENT_LIST_DIR}/transport.cpp)
