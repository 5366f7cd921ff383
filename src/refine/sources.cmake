# Sources of the refine module (part of the loopbound library).
target_sources(loopbound PRIVATE
  ${CMAKE_CURRENT_LIST_DIR}/adaptive.cpp
  ${CMAKE_CURRENT_LIST_DIR}/composite_bounds.cpp
  ${CMAKE_CURRENT_LIST_DIR}/feature_patches.cpp
  ${CMAKE_CURRENT_LIST_DIR}/general_faces.cpp
  ${CMAKE_CURRENT_LIST_DIR}/smooth_children.cpp
  ${CMAKE_CURRENT_LIST_DIR}/tiles.cpp)
