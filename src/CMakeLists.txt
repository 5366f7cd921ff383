# Library targets, layered (STYLE.md #2): core -> mesh -> subdiv -> bounds -> refine make up
# `loopbound` (links neither OpenSubdiv nor Embree); `loopbound_verify` adds OpenSubdiv as
# the reference; `loopbound_render` adds Embree. Each module lists its own sources in
# <module>/sources.cmake.

add_library(loopbound)
add_library(loopbound::loopbound ALIAS loopbound)
target_include_directories(loopbound PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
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
target_include_directories(loopbound_verify PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(loopbound_verify
  PUBLIC loopbound loopbound_render
  PRIVATE OpenSubdiv::osdCPU TBB::tbb nlohmann_json::nlohmann_json)
loopbound_set_warnings(loopbound_verify)
include(verify/sources.cmake)

add_library(loopbound_render)
add_library(loopbound::render ALIAS loopbound_render)
target_include_directories(loopbound_render PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(loopbound_render
  PUBLIC loopbound
  PRIVATE embree Stb::Stb TBB::tbb)
loopbound_set_warnings(loopbound_render)
include(render/sources.cmake)
