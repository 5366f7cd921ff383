# cmake -DBUILD_DIR=<loopbound build> -DSOURCE_DIR=<loopbound source> -DWORK_DIR=<scratch>
#       -DGENERATOR=<generator> -P run_consumer.cmake
# Installs the build into WORK_DIR/prefix, configures and builds tests/consumer against it
# (nothing from the source or build tree on its include or link path), and runs the example
# on data/demo.obj. Any failing step fails the test.
foreach(var BUILD_DIR SOURCE_DIR WORK_DIR GENERATOR)
  if(NOT DEFINED ${var})
    message(FATAL_ERROR "run_consumer.cmake: -D${var}=... is required")
  endif()
endforeach()
file(REMOVE_RECURSE ${WORK_DIR})
execute_process(COMMAND ${CMAKE_COMMAND} --install ${BUILD_DIR} --prefix ${WORK_DIR}/prefix
                OUTPUT_QUIET COMMAND_ERROR_IS_FATAL ANY)
execute_process(COMMAND ${CMAKE_COMMAND} -S ${SOURCE_DIR}/tests/consumer -B ${WORK_DIR}/build -G ${GENERATOR}
                        -DCMAKE_BUILD_TYPE=Release -DCMAKE_PREFIX_PATH=${WORK_DIR}/prefix
                        -DLOOPBOUND_EXAMPLE_SOURCE=${SOURCE_DIR}/tools/examples/refine_many.cpp
                OUTPUT_QUIET COMMAND_ERROR_IS_FATAL ANY)
execute_process(COMMAND ${CMAKE_COMMAND} --build ${WORK_DIR}/build OUTPUT_QUIET COMMAND_ERROR_IS_FATAL ANY)
execute_process(COMMAND ${WORK_DIR}/build/refine_many ${SOURCE_DIR}/data/demo.obj ${WORK_DIR}/demo_refined.obj
                COMMAND_ERROR_IS_FATAL ANY)
if(NOT EXISTS ${WORK_DIR}/demo_refined.obj)
  message(FATAL_ERROR "the example wrote no mesh")
endif()
file(REMOVE_RECURSE ${WORK_DIR})
