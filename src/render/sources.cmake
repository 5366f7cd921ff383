# Sources of loopbound_render (Embree ray tracing, closest-point queries, PNG output).
target_sources(loopbound_render PRIVATE
  ${CMAKE_CURRENT_LIST_DIR}/embree_scene.cpp
  ${CMAKE_CURRENT_LIST_DIR}/render.cpp
  ${CMAKE_CURRENT_LIST_DIR}/png.cpp
  ${CMAKE_CURRENT_LIST_DIR}/closest_point.cpp)
target_sources(loopbound_render PRIVATE ${CMAKE_CURRENT_LIST_DIR}/view_dependent.cpp)
