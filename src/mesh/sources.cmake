# Sources of the mesh module (part of the loopbound library).
target_sources(loopbound PRIVATE
  ${CMAKE_CURRENT_LIST_DIR}/mesh.cpp
  ${CMAKE_CURRENT_LIST_DIR}/io.cpp
  ${CMAKE_CURRENT_LIST_DIR}/io_obj.cpp
  ${CMAKE_CURRENT_LIST_DIR}/io_gltf.cpp
  ${CMAKE_CURRENT_LIST_DIR}/io_openmesh.cpp
  ${CMAKE_CURRENT_LIST_DIR}/io_off_ply.cpp
  ${CMAKE_CURRENT_LIST_DIR}/edge_table.cpp
  ${CMAKE_CURRENT_LIST_DIR}/triangulate.cpp
  ${CMAKE_CURRENT_LIST_DIR}/validate.cpp
  ${CMAKE_CURRENT_LIST_DIR}/topology.cpp)
