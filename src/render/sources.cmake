# Sources of loopbound_render (Embree ray tracing, PNG output).
target_sources(loopbound_render PRIVATE ${CMAKE_CURRENT_LIST_DIR}/render_stub_tu.cpp)
