// Intrinsic calibration of one camera from views of a board.
//
// Purpose: turn images (or video frames) of a checkerboard or ChArUco board
// into a Camera (fx, fy, cx, cy, OpenCV distortion) with per-view errors.
//
// Pipeline:
//  1. ViewCollector::Add(image) detects the board (sub-pixel corners, see
//     board.h) and rejects, with a reason kept in the report:
//       - blurred views (edge width, cv::estimateChessboardSharpness, above
//         max_edge_width_px),
//       - partial views (corners within border_margin_px of the image edge;
//         ChArUco views with too few corners are not detected at all),
//       - near-duplicates (mean corner motion below duplicate_motion_px
//         relative to an already kept view).
//  2. CalibrateIntrinsics() runs cv::calibrateCamera (Zhang's method + LM),
//     then removes outlier views (per-view RMS above
//     max(outlier_factor * median, outlier_min_px)) and recalibrates, up to
//     a few rounds; the removed views are reported.
//  3. A coverage map (grid of cells of the image touched by corners of the
//     kept views) and a warning when less than min_coverage of it is covered.
//
// Units: pixels for intrinsics and errors, metres for board poses.
// Frames: cam_from_board per view, board frame as in board.h.
// Thread-safety: ViewCollector is not thread-safe; functions are reentrant.
#pragma once

#include <Eigen/Geometry>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "calib/board.h"
#include "calib/camera.h"

namespace conetrack::calib {

struct ViewFilterOptions {
  double max_edge_width_px = 4.0;     // blur threshold; <= 0 disables
  double border_margin_px = 2.0;      // partial-view threshold
  double duplicate_motion_px = 4.0;   // near-duplicate threshold; <= 0 disables
  DetectOptions detect;
};

// Outcome of one image offered to the collector.
struct ViewRecord {
  std::string source;
  int frame_index = -1;
  bool detected = false;
  bool kept = false;            // passed the filters (before outlier removal)
  bool used = false;            // used in the final calibration
  std::string rejected_reason;  // "", "no board", "blurred", "partial", "duplicate of #N", "outlier"
  double rms_px = -1;           // per-view reprojection RMS of the final model (kept views)
  int num_corners = 0;
  double edge_width_px = -1;
};

class ViewCollector {
 public:
  ViewCollector(BoardSpec board, ViewFilterOptions options = {});
  // Offers one image; returns the record (also stored in records()).
  const ViewRecord& Add(const cv::Mat& image, const std::string& source, int frame_index);
  // Adds an already detected view (tests, or detections from elsewhere).
  const ViewRecord& AddDetection(const BoardDetection& detection, const cv::Size& image_size);

  const BoardSpec& board() const { return board_; }
  cv::Size image_size() const { return image_size_; }
  const std::vector<ViewRecord>& records() const { return records_; }
  // Kept detections, and for each the index of its record.
  const std::vector<BoardDetection>& kept() const { return kept_; }
  const std::vector<int>& kept_record_index() const { return kept_record_; }
  std::vector<ViewRecord>& mutable_records() { return records_; }

 private:
  const ViewRecord& Filter(ViewRecord record, const BoardDetection& det);
  BoardSpec board_;
  ViewFilterOptions options_;
  cv::Size image_size_;
  std::vector<ViewRecord> records_;
  std::vector<BoardDetection> kept_;
  std::vector<int> kept_record_;
};

struct IntrinsicOptions {
  // Distortion model: 0 none, 2 (k1 k2), 3 (k1 k2 k3), with tangential
  // p1 p2 unless zero_tangential; 8 = rational model (k1..k6, p1 p2).
  int radial_terms = 3;
  bool zero_tangential = false;
  bool fix_principal_point = false;  // at the image centre
  bool fix_aspect_ratio = false;     // fx = fy
  double outlier_factor = 3.0;
  double outlier_min_px = 0.5;
  int max_outlier_rounds = 3;
  int min_views = 3;
  int coverage_cols = 8, coverage_rows = 6;
  double min_coverage = 0.6;
  // Initial guess (used when fix_* or when too few views for Zhang's init);
  // fx <= 0 means none.
  Intrinsics initial;
};

struct IntrinsicResult {
  bool ok = false;
  std::string error;                 // when !ok: what went wrong and what to do
  Camera camera;                     // cam_from_world = identity
  double rms_px = -1;                // over all corners of the used views
  int views_used = 0;
  std::vector<ViewRecord> views;     // every offered view, with per-view RMS and reasons
  std::vector<int> view_of_record;   // for each record, index into cam_from_board (or -1)
  std::vector<Eigen::Isometry3d> cam_from_board;  // per used view
  std::vector<BoardDetection> used_detections;    // per used view
  // Coverage map: corners of used views counted per cell (row-major).
  int coverage_cols = 0, coverage_rows = 0;
  std::vector<int> coverage;
  double coverage_fraction = 0;      // fraction of cells with at least one corner
  std::vector<std::string> warnings;
};

IntrinsicResult CalibrateIntrinsics(const ViewCollector& views, const std::string& camera_name,
                                    const IntrinsicOptions& options = {});

// Per-corner reprojection residuals (pixels) of a detection for a camera and
// cam_from_board. RMS helper below.
double ViewRms(const Camera& camera, const BoardSpec& board, const BoardDetection& det,
               const Eigen::Isometry3d& cam_from_board);

// Board pose from one view with known intrinsics (cv::solvePnP, iterative,
// after an IPPE initialisation). Returns false when it fails.
bool EstimateBoardPose(const Camera& camera, const BoardSpec& board, const BoardDetection& det,
                       Eigen::Isometry3d* cam_from_board);

}  // namespace conetrack::calib
