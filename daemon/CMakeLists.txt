# daemon/: conetrackd, the live service: threads, queues, silhouette stage,
# outputs (TCP pose stream, pose files), recording sessions, control API,
# systemd notify. Depends on calib/, tracker/ and drivers/.
find_package(yaml-cpp REQUIRED)

add_library(conetrack_daemon
  async_recovery.cc
  backlog_policy.cc
  config.cc
  control_commands.cc
  console.cc
  control_server.cc
  notify.cc
  pose_files.cc
  pose_message.cc
  pipeline.cc
  pose_stream.cc
  recording_format.cc
  recording_session.cc
  silhouette_stage.cc
  sim_scene.cc
  sources.cc
  tracker_stage.cc
)
target_include_directories(conetrack_daemon PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(conetrack_daemon PUBLIC conetrack_calib conetrack_tracker conetrack_drivers nlohmann_json::nlohmann_json Threads::Threads
  ${OpenCV_LIBS} PRIVATE yaml-cpp)

add_executable(conetrackd conetrackd_main.cc)
target_link_libraries(conetrackd PRIVATE conetrack_daemon)
install(TARGETS conetrackd RUNTIME DESTINATION ${CMAKE_INSTALL_SBINDIR})

conetrack_test(NAME daemon_config_test SOURCES config_test.cc LIBS conetrack_daemon TIMEOUT 60)
conetrack_test(NAME daemon_sources_test SOURCES sources_test.cc LIBS conetrack_daemon TIMEOUT 60)
conetrack_test(NAME daemon_pose_message_test SOURCES pose_message_test.cc LIBS conetrack_daemon TIMEOUT 60)
conetrack_test(NAME daemon_recording_format_test SOURCES recording_format_test.cc LIBS conetrack_daemon TIMEOUT 60)
conetrack_test(NAME daemon_sockets_test SOURCES pose_stream_test.cc LIBS conetrack_daemon TIMEOUT 120)
conetrack_test(NAME daemon_backlog_policy_test SOURCES backlog_policy_test.cc LIBS conetrack_daemon TIMEOUT 60)
conetrack_test(NAME daemon_async_recovery_test SOURCES async_recovery_test.cc LIBS conetrack_daemon TIMEOUT 120)
