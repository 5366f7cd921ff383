# Sources of the bounds module (part of the loopbound library).
target_sources(loopbound PRIVATE ${CMAKE_CURRENT_LIST_DIR}/patch.cpp)
target_sources(loopbound PRIVATE ${CMAKE_CURRENT_LIST_DIR}/estimator.cpp)
