# Library usage examples, built with the project and run by CTest (tests/CMakeLists.txt),
# also against the installed package (tests/consumer).
add_executable(refine_many refine_many.cpp)
target_link_libraries(refine_many PRIVATE loopbound::loopbound loopbound::render)
loopbound_set_warnings(refine_many)
