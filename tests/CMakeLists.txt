# One test program per component (tests/test_<component>.cpp), discovered by GoogleTest.
# Programs named test_<component>_shared.cpp use the real meshes of LOOPBOUND_SHARED_DATA
# and carry the CTest label `shared` (the others `unit`); they skip when it is absent.
include(GoogleTest)
file(GLOB loopbound_test_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
foreach(source ${loopbound_test_sources})
  get_filename_component(name ${source} NAME_WE)
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE loopbound loopbound_verify loopbound_render
                        GTest::gtest GTest::gtest_main OpenSubdiv::osdCPU OpenMesh::Core
                        TBB::tbb nlohmann_json::nlohmann_json)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/src ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(${name} PRIVATE
    LOOPBOUND_DATA_DIR="${PROJECT_SOURCE_DIR}/data"
    LOOPBOUND_SHARED_DATA_DIR="${LOOPBOUND_SHARED_DATA}"
    LOOPBOUND_BINARY_DIR="${PROJECT_BINARY_DIR}"
    LOOPBOUND_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  loopbound_set_warnings(${name})
  if(name MATCHES "_shared$")
    set(label shared)
  else()
    set(label unit)
  endif()
  gtest_discover_tests(${name} TEST_PREFIX "${name}." DISCOVERY_TIMEOUT 60
                       PROPERTIES LABELS ${label})
endforeach()

# The library usage example (tools/examples/refine_many.cpp): in the build tree, and built
# again outside it against the installed package (find_package(loopbound)).
add_test(NAME example.RefineManyOnDemo
         COMMAND refine_many ${PROJECT_SOURCE_DIR}/data/demo.obj)
set_tests_properties(example.RefineManyOnDemo PROPERTIES LABELS unit)
add_test(NAME install.ConsumerBuildsAndRuns
         COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${PROJECT_BINARY_DIR} -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
                 -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/consumer_work -DGENERATOR=${CMAKE_GENERATOR}
                 -P ${CMAKE_CURRENT_SOURCE_DIR}/consumer/run_consumer.cmake)
set_tests_properties(install.ConsumerBuildsAndRuns PROPERTIES LABELS unit TIMEOUT 600)
