# Library targets, layered (STYLE.md #2): core -> mesh -> subdiv -> bounds -> refine make up
# `loopbound` (links neither OpenSubdiv nor Embree); `loopbound_verify` adds OpenSubdiv as
# the reference; `loopbound_render` adds Embree. Each module lists its own sources in
# <module>/sources.cmake.

add_library(loopbound)
add_library(loopbound::loopbound ALIAS loopbound)
target_include_directories(loopbound PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(loopbound
  PUBLIC glm::glm
  PRIVATE OpenMesh::Core TBB::tbb nlohmann_json::nlohmann_json TinyGLTF::TinyGLTF Stb::Stb)
target_compile_definitions(loopbound PUBLIC GLM_FORCE_XYZW_ONLY)
loopbound_set_warnings(loopbound)
foreach(module core mesh subdiv bounds refine)
  include(${module}/sources.cmake)
endforeach()

add_library(loopbound_verify)
add_library(loopbound::verify ALIAS loopbound_verify)
set_target_properties(loopbound_verify PROPERTIES EXPORT_NAME verify)
target_include_directories(loopbound_verify PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(loopbound_verify
  PUBLIC loopbound loopbound_render
  PRIVATE OpenSubdiv::osdCPU TBB::tbb nlohmann_json::nlohmann_json)
loopbound_set_warnings(loopbound_verify)
include(verify/sources.cmake)

add_library(loopbound_render)
add_library(loopbound::render ALIAS loopbound_render)
set_target_properties(loopbound_render PROPERTIES EXPORT_NAME render)
target_include_directories(loopbound_render PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(loopbound_render
  PUBLIC loopbound
  PRIVATE embree Stb::Stb TBB::tbb)
loopbound_set_warnings(loopbound_render)
include(render/sources.cmake)

# Installed package: `cmake --install <build> --prefix P`, then in a consumer project
# find_package(loopbound CONFIG REQUIRED) and link loopbound::loopbound (plus
# loopbound::render for the view-dependent criterion and Embree rendering,
# loopbound::verify for the OpenSubdiv checks). The libraries are static, so the config
# finds their dependencies again (cmake/loopboundConfig.cmake.in).
# tests/consumer builds tools/examples/refine_many.cpp against the installed package.
include(CMakePackageConfigHelpers)
install(TARGETS loopbound loopbound_render loopbound_verify EXPORT loopboundTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
        RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY ${PROJECT_SOURCE_DIR}/include/loopbound DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
set(loopbound_cmake_dir ${CMAKE_INSTALL_LIBDIR}/cmake/loopbound)
install(EXPORT loopboundTargets NAMESPACE loopbound:: DESTINATION ${loopbound_cmake_dir})
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/loopboundConfig.cmake.in
                              ${PROJECT_BINARY_DIR}/loopboundConfig.cmake
                              INSTALL_DESTINATION ${loopbound_cmake_dir})
write_basic_package_version_file(${PROJECT_BINARY_DIR}/loopboundConfigVersion.cmake
                                 COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/loopboundConfig.cmake ${PROJECT_BINARY_DIR}/loopboundConfigVersion.cmake
              ${PROJECT_SOURCE_DIR}/cmake/FindOpenSubdiv.cmake ${PROJECT_SOURCE_DIR}/cmake/FindStb.cmake
        DESTINATION ${loopbound_cmake_dir})
