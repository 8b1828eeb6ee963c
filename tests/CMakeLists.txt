# tests/: integration tests of the daemon. They run the real conetrackd and
# conetrack binaries (paths compiled in) on the simulated rig, at 320x240 to
# keep each test well under a minute on a loaded 2-core machine.
if(TARGET conetrackd AND TARGET conetrack)
  add_library(conetrack_daemon_harness STATIC daemon_harness.cc)
  target_link_libraries(conetrack_daemon_harness PUBLIC conetrack_daemon)
  target_compile_definitions(conetrack_daemon_harness PRIVATE
    CONETRACKD_PATH="$<TARGET_FILE:conetrackd>" CONETRACK_PATH="$<TARGET_FILE:conetrack>"
    CONETRACK_LIBS="$<TARGET_FILE:conetrack_tracker>:$<TARGET_FILE:conetrack_daemon>")
  foreach(t stream control recording pipeline video_rig)
    conetrack_test(NAME integration_daemon_${t}_test SOURCES daemon_${t}_test.cc
                   LIBS conetrack_daemon_harness TIMEOUT 240 RUN_SERIAL LABELS integration)
    add_dependencies(integration_daemon_${t}_test conetrackd conetrack)
  endforeach()
endif()

if(TARGET conetrackd)
  add_test(NAME integration_systemd_verify_test
           COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/systemd_verify_test.sh
                   ${CMAKE_BINARY_DIR}/systemd/verify/conetrackd.service)
  set_tests_properties(integration_systemd_verify_test PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 60 LABELS integration)
endif()
