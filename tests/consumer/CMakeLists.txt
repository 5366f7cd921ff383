# A project outside the tree that uses the installed package, as a renderer would:
# find_package(loopbound) and link the namespaced targets. Built and run by the CTest test
# install.ConsumerBuildsAndRuns (run_consumer.cmake) from tools/examples/refine_many.cpp.
cmake_minimum_required(VERSION 3.22)
project(loopbound_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
find_package(loopbound 0.1 CONFIG REQUIRED)
add_executable(refine_many ${LOOPBOUND_EXAMPLE_SOURCE})
target_link_libraries(refine_many PRIVATE loopbound::loopbound loopbound::render)
