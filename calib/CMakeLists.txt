# calib/: camera model, rig files, calibration algorithms. Depends on no other folder of ours.
add_library(conetrack_calib
  camera.cc
  synthetic_rig.cc
  rig_io.cc
  toml_lite.cc
  board.cc
  intrinsic_calibration.cc
  calib_report.cc
)
target_include_directories(conetrack_calib PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(conetrack_calib PUBLIC Eigen3::Eigen ${OpenCV_LIBS} PRIVATE nlohmann_json::nlohmann_json)
target_include_directories(conetrack_calib PUBLIC ${OpenCV_INCLUDE_DIRS})

if(TARGET Ceres::ceres)
  target_sources(conetrack_calib PRIVATE extrinsic_calibration.cc)
  target_link_libraries(conetrack_calib PRIVATE Ceres::ceres)
  target_compile_definitions(conetrack_calib PUBLIC CONETRACK_HAVE_CERES=1)
else()
  message(WARNING "calib: Ceres not found: multi-camera extrinsic calibration is not built (apt-get install libceres-dev)")
endif()

if(TARGET opencv_aruco)
  target_link_libraries(conetrack_calib PUBLIC opencv_aruco)
  target_compile_definitions(conetrack_calib PRIVATE CONETRACK_HAVE_ARUCO=1)
endif()

conetrack_test(NAME calib_camera_test SOURCES camera_test.cc LIBS conetrack_calib)
conetrack_test(NAME calib_synthetic_rig_test SOURCES synthetic_rig_test.cc LIBS conetrack_calib)
conetrack_test(NAME calib_rig_io_test SOURCES rig_io_test.cc LIBS conetrack_calib)
conetrack_test(NAME calib_intrinsic_calibration_test SOURCES intrinsic_calibration_test.cc LIBS conetrack_calib)
if(TARGET Ceres::ceres)
  conetrack_test(NAME calib_extrinsic_calibration_test SOURCES extrinsic_calibration_test.cc LIBS conetrack_calib)
endif()

# End-to-end test of `conetrack calib` (tools/cmd_calib.cc): runs the binary
# on synthetic images written to a temporary folder. The only calib target
# that needs something outside calib/ (the conetrack program).
if(TARGET Ceres::ceres)
  conetrack_test(NAME calib_cli_test SOURCES calib_cli_test.cc
                 LIBS conetrack_calib nlohmann_json::nlohmann_json TIMEOUT 180)
  target_compile_definitions(calib_cli_test PRIVATE CONETRACK_PATH="$<TARGET_FILE:conetrack>")
  add_dependencies(calib_cli_test conetrack)
endif()
