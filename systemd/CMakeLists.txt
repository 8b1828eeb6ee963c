# systemd/: the service unit of conetrackd, filled in at build time.
#   conetrackd.service          installed (ExecStart = the installed conetrackd)
#   conetrackd.service.verify/  the same unit pointing at the build tree's
#                               conetrackd, for `systemd-analyze verify` in the tests
set(CONETRACK_SYSTEMD_UNIT_DIR "${CMAKE_INSTALL_PREFIX}/lib/systemd/system" CACHE PATH
    "Where `cmake --install` puts conetrackd.service")
set(CONETRACKD_PATH "${CMAKE_INSTALL_FULL_SBINDIR}/conetrackd")
configure_file(conetrackd.service.in ${CMAKE_CURRENT_BINARY_DIR}/conetrackd.service @ONLY)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/conetrackd.service DESTINATION ${CONETRACK_SYSTEMD_UNIT_DIR})
install(FILES ${CMAKE_SOURCE_DIR}/daemon/conetrackd.example.yaml DESTINATION ${CMAKE_INSTALL_SYSCONFDIR}/conetrack)

# The verification copy: ExecStart must name an existing executable for
# systemd-analyze to stay silent, so it points at the build tree.
set(CONETRACKD_PATH "@CONETRACKD_BUILD_PATH@")
configure_file(conetrackd.service.in ${CMAKE_CURRENT_BINARY_DIR}/verify.service.in @ONLY)
if(TARGET conetrackd)
  file(READ ${CMAKE_CURRENT_BINARY_DIR}/verify.service.in _unit)
  string(REPLACE "@CONETRACKD_BUILD_PATH@" "$<TARGET_FILE:conetrackd>" _unit "${_unit}")
  file(GENERATE OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/verify/conetrackd.service CONTENT "${_unit}")
endif()
