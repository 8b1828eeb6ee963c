// Pictures for calibration reports (`conetrack calib ... --report DIR`).
//
// Purpose: images a person looks at to judge a calibration:
//  * DrawRigLayout: the camera layout seen from above (world X right, Y up)
//    and from the side (X right, Z up), with each camera's centre, optical
//    axis and name, and the outline of every board pose.
//  * DrawReprojection: one image of a camera with the detected corners
//    (green circles) and the corners reprojected by the calibration (red
//    crosses), the error vectors magnified, and the view's RMS.
//
// Units: world metres (layout), pixels (reprojection).
// Frames: world as in the rig; board frame as in board.h.
// Thread-safety: pure functions.
#pragma once

#include <Eigen/Geometry>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "calib/board.h"
#include "calib/camera.h"

namespace conetrack::calib {

// Two panels side by side, each panel_px wide and high, BGR.
cv::Mat DrawRigLayout(const Rig& rig, const BoardSpec& board, const std::vector<Eigen::Isometry3d>& world_from_board,
                      int panel_px = 600);

// `image` (grey or BGR) with the detection and the reprojection drawn; the
// error vectors are drawn `magnify` times longer. *rms_px (optional) gets
// the view's RMS. Corner ids of `det` must already be in the board's order.
cv::Mat DrawReprojection(const cv::Mat& image, const Camera& camera, const BoardSpec& board,
                         const BoardDetection& det, const Eigen::Isometry3d& cam_from_board,
                         const std::string& caption, double magnify = 10.0, double* rms_px = nullptr);

}  // namespace conetrack::calib
