// Chamfer distance images of observed silhouettes (paper, section 5).
//
// Purpose: silhouette mask -> outline (boundary pixels) -> distance image
// (cv::distanceTransform on the inverted outline), and its bilinear lookup
// (eq. 59) with the correctly derived gradient. With u = floor(x), r = x - u
// and C(u1, u2) the image at column u1, row u2:
//   D   = (1-r1)(1-r2) C00 + r1 (1-r2) C10 + (1-r1) r2 C01 + r1 r2 C11
//   dD/dx1 = (1-r2)(C10 - C00) + r2 (C11 - C01)
//   dD/dx2 = (1-r1)(C01 - C00) + r1 (C11 - C10)
// (the paper's printed dD/dx2 has '+' for '-' and r1 - 1 for 1 - r1).
//
// Outline: the mask pixels that have a background 4-neighbour (the inner
// boundary). The distance image holds either the paper's unsigned chamfer
// distance D to the nearest outline pixel centre, or (signed mode) a signed
// distance to the silhouette's boundary, which lies half a pixel outside the
// inner boundary: S = D - 0.5 outside the mask and -(D + 0.5) inside. The
// signed image crosses zero on the true edge, so a predicted contour point
// can be fitted with sub-pixel accuracy and the residual is smooth across it.
//
// Region of interest: the transform is computed only inside `roi` (a box
// around the predicted body); lookups outside return `outside_value` with a
// zero gradient (the robust cap then ignores them).
//
// Units: pixels. Frames: image (x = column, y = row, pixel centres at integers).
// Thread-safety: a DistanceImage is a value; Compute() reuses its buffers.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>

namespace conetrack::tracker {

// Bilinear interpolation of a CV_32FC1 image at (x, y) (eq. 59) with its
// gradient. Requires 0 <= x < cols - 1 and 0 <= y < rows - 1.
double BilinearWithGradient(const cv::Mat& image, double x, double y, Eigen::Vector2d* gradient);

class DistanceImage {
 public:
  // Computes the outline and distance image of `mask` (CV_8UC1, 0 / non-zero) inside roi
  // (clipped to the image; an empty roi means the whole image).
  void Compute(const cv::Mat& mask, cv::Rect roi, bool signed_distance);

  // Distance (pixels) at an image point, with d value / d (x, y). Returns false (and
  // value = outside_value, zero gradient) outside the computed region.
  bool Lookup(double x, double y, double* value, Eigen::Vector2d* gradient) const;

  const cv::Mat& distance() const { return distance_; }  // CV_32FC1, roi size
  const cv::Mat& outline() const { return outline_inv_; }   // CV_8UC1, roi size, 0 on the outline
  const cv::Rect& roi() const { return roi_; }
  bool signed_distance() const { return signed_; }
  double outside_value = 1e3;

 private:
  cv::Rect roi_;
  bool signed_ = true;
  cv::Mat outline_inv_;  // 255 everywhere except 0 on outline pixels
  cv::Mat distance_;
};

}  // namespace conetrack::tracker
