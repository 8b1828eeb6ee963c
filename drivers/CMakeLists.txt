# drivers/: camera sources (Aravis, libdc1394, video, synthetic), triggers (libgpiod,
# software), pooled frames, ring buffer and the frame-set synchroniser.
# The only folder that includes Aravis, libdc1394, libgpiod or libusb headers.
pkg_check_modules(ARAVIS REQUIRED IMPORTED_TARGET aravis-0.8)
pkg_check_modules(GPIOD REQUIRED IMPORTED_TARGET libgpiod)
pkg_check_modules(LIBUSB REQUIRED IMPORTED_TARGET libusb-1.0)
pkg_check_modules(DC1394 QUIET IMPORTED_TARGET libdc1394-2)

set(CONETRACK_DRIVERS_SOURCES
  frame.cc
  frame_pool.cc
  latency_stats.cc
  trigger.cc
  camera_source.cc
  synchronizer.cc
  acquisition.cc
  aravis_source.cc
  video_source.cc
  synthetic_source.cc
  fake_rig.cc
  usb_hotplug.cc
  dc1394_convert.cc
)
if(DC1394_FOUND)
  list(APPEND CONETRACK_DRIVERS_SOURCES dc1394_source.cc)
endif()
# Keep configure valid while files are being added (shared checkout).
set(_existing "")
foreach(f ${CONETRACK_DRIVERS_SOURCES})
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${f})
    list(APPEND _existing ${f})
  endif()
endforeach()
set(CONETRACK_DRIVERS_SOURCES ${_existing})

add_library(conetrack_drivers ${CONETRACK_DRIVERS_SOURCES})
target_include_directories(conetrack_drivers PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(conetrack_drivers
  PUBLIC conetrack_calib ${OpenCV_LIBS} Threads::Threads nlohmann_json::nlohmann_json
  PRIVATE PkgConfig::ARAVIS PkgConfig::GPIOD PkgConfig::LIBUSB)
if(TARGET conetrack_tracker)
  target_link_libraries(conetrack_drivers PUBLIC conetrack_tracker)
endif()
if(DC1394_FOUND)
  target_link_libraries(conetrack_drivers PRIVATE PkgConfig::DC1394)
  target_compile_definitions(conetrack_drivers PRIVATE CONETRACK_HAVE_DC1394=1)
endif()

# Unit tests (fast, no network).
function(drivers_test name src)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${src})
    conetrack_test(NAME ${name} SOURCES ${src} LIBS conetrack_drivers ${ARGN})
  endif()
endfunction()
drivers_test(drivers_frame_pool_test frame_pool_test.cc TIMEOUT 60)
drivers_test(drivers_synchronizer_test synchronizer_test.cc TIMEOUT 60)
drivers_test(drivers_trigger_test trigger_test.cc TIMEOUT 60)
drivers_test(drivers_config_test camera_source_test.cc TIMEOUT 60)
drivers_test(drivers_dc1394_convert_test dc1394_convert_test.cc TIMEOUT 60)
drivers_test(drivers_sources_test sources_test.cc TIMEOUT 60)

# Integration tests against fake GigE Vision cameras on loopback (need root for
# `ip addr add`; they skip with a message otherwise). RUN_SERIAL: they measure
# frame delivery and share the loopback addresses.
drivers_test(drivers_fake_rig_test fake_rig_test.cc PkgConfig::ARAVIS TIMEOUT 150 RUN_SERIAL LABELS network)
