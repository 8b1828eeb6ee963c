# tracker/: body model, kinematics, extremal contours, chamfer fitting,
# silhouettes, renderer, BVH import, evaluation. May use calib/. No threads,
# sockets or drivers: it runs offline and in tests.

# The default body model is compiled in, so the demo needs nothing outside the binary.
file(READ ${CMAKE_CURRENT_SOURCE_DIR}/models/default_adult.body CONETRACK_DEFAULT_BODY)
configure_file(default_model.cc.in ${CMAKE_CURRENT_BINARY_DIR}/default_model.cc @ONLY)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS models/default_adult.body)
# What the binary was built as, for the reports' timings (build_info.h).
if(CONETRACK_ARCH)
  set(CONETRACK_CPU_TARGET ${CONETRACK_ARCH})
else()
  set(CONETRACK_CPU_TARGET portable)
endif()
configure_file(build_info.cc.in ${CMAKE_CURRENT_BINARY_DIR}/build_info.cc @ONLY)

add_library(conetrack_tracker
  body_model.cc
  kinematics.cc
  ${CMAKE_CURRENT_BINARY_DIR}/default_model.cc
  ${CMAKE_CURRENT_BINARY_DIR}/build_info.cc
)
target_include_directories(conetrack_tracker PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(conetrack_tracker PUBLIC conetrack_calib Eigen3::Eigen ${OpenCV_LIBS})
install(FILES models/default_adult.body DESTINATION ${CMAKE_INSTALL_DATADIR}/conetrack)

# The distance images' row loops (outline, column sweeps) are written branch-free for the vectoriser; -O2's
# "very cheap" cost model refuses loops that need a scalar remainder or an aliasing check, which all of these do.
set_source_files_properties(chamfer.cc PROPERTIES COMPILE_OPTIONS -fvect-cost-model=dynamic)

conetrack_test(NAME tracker_body_model_test SOURCES body_model_test.cc LIBS conetrack_tracker)
conetrack_test(NAME tracker_kinematics_test SOURCES kinematics_test.cc LIBS conetrack_tracker)

# Silhouette extraction, subject fitting and the track report (silhouette/utrecht engineer).
target_sources(conetrack_tracker PRIVATE
  silhouette.cc
  subject_fit.cc
  posture_init.cc
  track_report.cc
  pose_table.cc
  hull_carve.cc
  hull_shape.cc
)
# MOG2 (cv::BackgroundSubtractorMOG2), the reference the silhouette stage is compared with.
if(TARGET opencv_video)
  target_link_libraries(conetrack_tracker PUBLIC opencv_video)
endif()
target_link_libraries(conetrack_tracker PRIVATE nlohmann_json::nlohmann_json)
conetrack_test(NAME tracker_silhouette_test SOURCES silhouette_test.cc LIBS conetrack_tracker TIMEOUT 120)
conetrack_test(NAME tracker_track_report_test SOURCES track_report_test.cc hull_shape_test.cc pose_table_test.cc
               LIBS conetrack_tracker nlohmann_json::nlohmann_json TIMEOUT 300)
conetrack_test(NAME tracker_track_report_utrecht_test SOURCES utrecht_accuracy_test.cc LIBS conetrack_tracker
               TIMEOUT 300)

# Synthetic rig, motions, BVH import, evaluation (synth/eval engineer).
target_sources(conetrack_tracker PRIVATE
  convex_hull.cc
  render.cc
  motion.cc
  synthetic_scene.cc
  bvh.cc
  retarget.cc
  plot.cc
  evaluation.cc
)
conetrack_test(NAME tracker_render_test SOURCES render_test.cc LIBS conetrack_tracker)
conetrack_test(NAME tracker_motion_test SOURCES motion_test.cc LIBS conetrack_tracker)
conetrack_test(NAME tracker_synthetic_scene_test SOURCES synthetic_scene_test.cc LIBS conetrack_tracker)
conetrack_test(NAME tracker_bvh_test SOURCES bvh_test.cc LIBS conetrack_tracker)
conetrack_test(NAME tracker_retarget_test SOURCES retarget_test.cc LIBS conetrack_tracker)
conetrack_test(NAME tracker_evaluation_test SOURCES evaluation_test.cc LIBS conetrack_tracker TIMEOUT 240)

# Tracker core (owner: tracker-core): extremal contours, chamfer, visibility, LM solver, tracker, initialisation, drawing.
target_sources(conetrack_tracker PRIVATE
  extremal_contour.cc
  chamfer.cc
  visibility.cc
  solver.cc
  reverse_term.cc
  tracker.cc
  initializer.cc
  coverage.cc
  unexplained_hull.cc
  contour_draw.cc
)
conetrack_test(NAME tracker_extremal_contour_test SOURCES extremal_contour_test.cc LIBS conetrack_tracker)
conetrack_test(NAME tracker_visibility_test SOURCES visibility_test.cc convex_hull_test.cc LIBS conetrack_tracker)
conetrack_test(NAME tracker_chamfer_test SOURCES chamfer_test.cc LIBS conetrack_tracker)
conetrack_test(NAME tracker_tracker_test SOURCES tracker_test.cc LIBS conetrack_tracker)
conetrack_test(NAME tracker_initializer_test SOURCES initializer_test.cc LIBS conetrack_tracker)
conetrack_test(NAME tracker_coverage_test SOURCES coverage_test.cc LIBS conetrack_tracker)
conetrack_test(NAME tracker_unexplained_hull_test SOURCES unexplained_hull_test.cc LIBS conetrack_tracker)
conetrack_test(NAME tracker_solver_test SOURCES solver_test.cc LIBS conetrack_tracker)
conetrack_test(NAME tracker_reverse_term_test SOURCES reverse_term_test.cc LIBS conetrack_tracker)
