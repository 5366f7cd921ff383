# Data generator: writes the bundled meshes of data/ (see data/README.md). Standard library
# only, so the data does not depend on the code it tests. Not part of ALL:
#   cmake --build <build> --target make_data
add_executable(loopbound_make_data EXCLUDE_FROM_ALL make_data.cpp)
loopbound_set_warnings(loopbound_make_data)
add_custom_target(make_data
  COMMAND loopbound_make_data ${PROJECT_SOURCE_DIR}/data
  DEPENDS loopbound_make_data
  WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
  COMMENT "Regenerating the meshes in data/"
  VERBATIM)
