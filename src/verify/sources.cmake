# Sources of loopbound_verify (OpenSubdiv reference, Embree closest-point queries).
target_sources(loopbound_verify PRIVATE
  ${CMAKE_CURRENT_LIST_DIR}/osd_reference.cpp
  ${CMAKE_CURRENT_LIST_DIR}/osd_reference_compare.cpp)
target_sources(loopbound_verify PRIVATE ${CMAKE_CURRENT_LIST_DIR}/verify.cpp)
