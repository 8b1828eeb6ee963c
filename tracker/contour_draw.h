// Drawing of predicted extremal contours (and observed outlines) for overlays.
//
// Purpose: visual checks and contact sheets (conetrack eval overlays, the
// paper's Fig. 1 style): the two rulings of every part's contour generator
// (eq. 11-13) in one camera, drawn as polylines through the camera's
// distortion, optionally over the outline of an observed silhouette.
//
// Units: pixels. Thread-safety: pure functions on the caller's image.
#pragma once

#include <opencv2/core.hpp>

#include "calib/camera.h"
#include "tracker/body_model.h"
#include "tracker/kinematics.h"

namespace conetrack::tracker {

struct ContourDrawOptions {
  cv::Scalar contour_color{0, 255, 0};   // BGR
  cv::Scalar outline_color{0, 0, 255};
  int thickness = 1;
  int points_per_ruling = 8;             // polyline vertices (distortion bends the image of a line)
  bool draw_caps = false;                // also the end ellipses
};

// Draws the predicted contours of the posed model (fk from ForwardKinematics) seen by `camera`
// onto *image_bgr (CV_8UC3 of the camera size; a CV_8UC1 image is converted to BGR first).
void DrawPredictedContours(const BodyModel& model, const KinematicsData& fk, const calib::Camera& camera,
                           cv::Mat* image_bgr, const ContourDrawOptions& options = {});

// Draws the outline (boundary pixels) of a CV_8UC1 silhouette mask onto *image_bgr.
void DrawObservedOutline(const cv::Mat& mask, cv::Mat* image_bgr, const ContourDrawOptions& options = {});

}  // namespace conetrack::tracker
