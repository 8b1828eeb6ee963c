# tools/: command-line programs over the libraries.
#
# `conetrack` is one binary; each sub-command is a file cmd_<name>.cc that
# registers itself (see command.h). Benchmarks are separate programs named
# bench_<what>.cc; they print figures and are never run as timed tests.
file(GLOB CONETRACK_COMMAND_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cmd_*.cc)
add_executable(conetrack conetrack.cc ${CONETRACK_COMMAND_SOURCES})
target_include_directories(conetrack PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
foreach(lib conetrack_calib conetrack_tracker conetrack_drivers conetrack_daemon)
  if(TARGET ${lib})
    target_link_libraries(conetrack PRIVATE ${lib})
  endif()
endforeach()
install(TARGETS conetrack RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

file(GLOB CONETRACK_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench_*.cc)
foreach(src ${CONETRACK_BENCH_SOURCES})
  get_filename_component(bench ${src} NAME_WE)
  add_executable(${bench} ${src})
  foreach(lib conetrack_calib conetrack_tracker conetrack_drivers conetrack_daemon)
    if(TARGET ${lib})
      target_link_libraries(${bench} PRIVATE ${lib})
    endif()
  endforeach()
endforeach()
