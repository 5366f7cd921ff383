# The `loopbound` command-line tool: main.cpp plus one cmd_<name>.cpp per subcommand
# (registered in commands.h). Thin: option parsing and calls into the libraries only.
file(GLOB loopbound_cli_commands CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cmd_*.cpp)
add_executable(loopbound_cli main.cpp cli_common.cpp progress.cpp ${loopbound_cli_commands})
set_target_properties(loopbound_cli PROPERTIES OUTPUT_NAME loopbound)
# Subcommands that need the OpenSubdiv reference or Embree (verify, render) add
# loopbound_verify / loopbound_render here when they arrive.
target_link_libraries(loopbound_cli PRIVATE loopbound CLI11::CLI11 nlohmann_json::nlohmann_json)
target_link_libraries(loopbound_cli PRIVATE loopbound_render)  # cmd_render.cpp, cmd_refine.cpp (view-eps)
target_link_libraries(loopbound_cli PRIVATE loopbound_verify)  # cmd_verify.cpp
loopbound_set_warnings(loopbound_cli)
install(TARGETS loopbound_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

# tests/test_cli.cpp runs this executable; make sure it is built first. tests/ is added after
# tools/, so the dependency is attached once the whole project has been read.
function(loopbound_cli_attach_test_dependency)
  if(TARGET test_cli)
    add_dependencies(test_cli loopbound_cli)
  endif()
endfunction()
cmake_language(DEFER DIRECTORY ${PROJECT_SOURCE_DIR} CALL loopbound_cli_attach_test_dependency)
