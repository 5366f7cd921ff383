# loopbound_set_warnings(target): the project's warning set; errors under
# LOOPBOUND_WARNINGS_AS_ERRORS (CI). Third-party headers are included as SYSTEM.
function(loopbound_set_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wshadow
                         -Wnon-virtual-dtor -Wcast-align -Woverloaded-virtual)
  if(LOOPBOUND_WARNINGS_AS_ERRORS)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
endfunction()
