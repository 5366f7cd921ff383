# Table generators: each compiles the math it shares with the library instead of linking
# `loopbound`, so that the library can depend on its output (under
# LOOPBOUND_REGENERATE_TABLES, see src/bounds/sources.cmake), and has a target, not part of
# ALL, that rewrites the checked-in copy in the source tree.
function(loopbound_add_table_generator name main math output regenerate)
  add_executable(${name} ${main} ${PROJECT_SOURCE_DIR}/src/bounds/${math})
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/include ${PROJECT_SOURCE_DIR}/src)
  loopbound_set_warnings(${name})
  add_custom_target(${regenerate}
    COMMAND ${name} --output ${PROJECT_SOURCE_DIR}/${output}
    DEPENDS ${name}
    COMMENT "Regenerating ${output}"
    VERBATIM)
endfunction()

# The certified per-valence tables of bounds/tables.h (issue 3).
#   loopbound_gen_tables --output src/bounds/generated/loop_tables.cpp [--report]
loopbound_add_table_generator(loopbound_gen_tables main.cpp table_math.cpp
  src/bounds/generated/loop_tables.cpp regenerate_tables)

# Tile constants (bounds/regular_tile.h): the branch and bound of src/bounds/tile_math.cpp.
#   loopbound_gen_tile_constants --output src/bounds/generated/tile_constants.cpp
loopbound_add_table_generator(loopbound_gen_tile_constants tile_constants_main.cpp tile_math.cpp
  src/bounds/generated/tile_constants.cpp regenerate_tile_constants)
