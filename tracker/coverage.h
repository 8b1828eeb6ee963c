// Silhouette coverage: how much of the observed silhouette the predicted body explains (lost-track test).
//
// Purpose: the model-to-image chamfer cost of the tracker (solver.h) only looks at predicted contour points,
// and the visibility test drops the points of a part hidden behind another. A limb folded into the torso, or
// both model legs fitted on the same observed leg, therefore costs nothing: the observed silhouette of the real
// limb is simply left unexplained and the RMS stays low. This measures that image-to-model direction on the
// region masks:
//   unexplained_c = |O_c \ dilate(P_c, r)| / |O_c|
// per camera c, with O_c the observed foreground, P_c the union of the predicted part silhouettes
// (visibility.h, convex hulls of the cones' end ellipses) and r = dilate_px the tolerance for the boundary
// band that shape mismatch and silhouette jitter leave (1-2 px; dilated from the raster with the polygon edges'
// pixels, visibility.h RasterMode, on which the thresholds were tuned). IoU_c = |O_c & P_c| / |O_c | P_c| is given
// too, with P_c the grid pixels whose centres the polygons hold (reported only: no lost-track test uses it).
// Both are counted on a grid of step `step` px inside a box: the predicted body's box grown by
// max(min_margin_px, margin_fraction x its height) (an arm's length: a missing limb lies there), clipped to the
// image. Observed foreground outside that box is not counted. The summary `unexplained` is the mean over the
// cameras that see foreground; spurious blobs and holes are view-specific, a missing limb is seen by most views.
//
// Units: pixels, fractions in [0, 1]. Frames: image (x = column, y = row).
// Thread-safety: a per-thread workspace (Compute reuses its buffers).
#pragma once

#include <opencv2/core.hpp>
#include <vector>

#include "tracker/visibility.h"

namespace conetrack::tracker {

struct CoverageOptions {
  int step = 2;                  // sampling grid (px)
  double dilate_px = 2.0;        // tolerance band around the prediction (px, full resolution)
  double margin_fraction = 0.35; // box margin as a fraction of the predicted box's height
  int min_margin_px = 20;
};

struct CoverageStats {
  std::vector<double> unexplained_per_camera;  // fraction of observed foreground not explained (0 when none)
  std::vector<double> iou_per_camera;
  std::vector<int> observed_px_per_camera;     // observed foreground pixels counted (full-resolution px)
  double unexplained = 0;                      // mean over cameras with observed foreground
  double max_unexplained = 0;                  // the worst camera
  double iou = 0;                              // mean over cameras with observed or predicted foreground
};

class SilhouetteCoverage {
 public:
  explicit SilhouetteCoverage(CoverageOptions options = {}) : options_(options) {}
  // silhouettes: computed at the pose to judge (PredictedSilhouettes::Compute); masks: CV_8UC1, one per camera.
  // use: parts that count (all when null).
  void Compute(const PredictedSilhouettes& silhouettes, const std::vector<cv::Mat>& masks, CoverageStats* out,
               const std::vector<bool>* use = nullptr);
  const CoverageOptions& options() const { return options_; }
  // After Compute: whether image pixel (x, y) of camera c was counted as unexplained (observed foreground outside
  // the tolerant prediction), looked up on Compute's grid (nearest grid sample); false outside its box.
  bool Unexplained(int c, int x, int y) const;
  // The grid of camera c: its box (image pixels) and its unexplained samples (CV_8UC1, 1 = unexplained).
  const cv::Rect& UnexplainedBox(int c) const { return boxes_[c]; }
  const cv::Mat& UnexplainedGrid(int c) const { return unexplained_[c]; }

 private:
  CoverageOptions options_;
  cv::Mat predicted_, exact_, dilated_, kernel_;  // predicted_: edges included (the band's base); exact_: the IoU's
  std::vector<cv::Rect> boxes_;
  std::vector<cv::Mat> unexplained_;
};

}  // namespace conetrack::tracker
