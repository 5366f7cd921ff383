# Table generator (issue 3): writes the certified per-valence tables of bounds/tables.h.
# It compiles the table math itself instead of linking `loopbound`, so that the library can
# depend on its output under LOOPBOUND_REGENERATE_TABLES (see src/bounds/sources.cmake).
#   loopbound_gen_tables --output src/bounds/generated/loop_tables.cpp [--report]
add_executable(loopbound_gen_tables main.cpp ${PROJECT_SOURCE_DIR}/src/bounds/table_math.cpp)
target_include_directories(loopbound_gen_tables PRIVATE
  ${PROJECT_SOURCE_DIR}/include ${PROJECT_SOURCE_DIR}/src)
loopbound_set_warnings(loopbound_gen_tables)
# Rewrites the checked-in copy in the source tree (not part of ALL).
add_custom_target(regenerate_tables
  COMMAND loopbound_gen_tables --output ${PROJECT_SOURCE_DIR}/src/bounds/generated/loop_tables.cpp
  DEPENDS loopbound_gen_tables
  COMMENT "Regenerating src/bounds/generated/loop_tables.cpp"
  VERBATIM)

# Tile constants (bounds/regular_tile.h): the branch and bound of src/bounds/tile_math.cpp.
#   loopbound_gen_tile_constants --output src/bounds/generated/tile_constants.cpp
add_executable(loopbound_gen_tile_constants tile_constants_main.cpp ${PROJECT_SOURCE_DIR}/src/bounds/tile_math.cpp)
target_include_directories(loopbound_gen_tile_constants PRIVATE
  ${PROJECT_SOURCE_DIR}/include ${PROJECT_SOURCE_DIR}/src)
loopbound_set_warnings(loopbound_gen_tile_constants)
add_custom_target(regenerate_tile_constants
  COMMAND loopbound_gen_tile_constants --output ${PROJECT_SOURCE_DIR}/src/bounds/generated/tile_constants.cpp
  DEPENDS loopbound_gen_tile_constants
  COMMENT "Regenerating src/bounds/generated/tile_constants.cpp"
  VERBATIM)
