// Chamfer distance images of observed silhouettes (paper, section 5).
//
// Purpose: silhouette mask -> outline (boundary pixels) -> distance image
// (the exact Euclidean distance to the outline, computed on demand), and its bilinear lookup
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
// On demand. A fit reads only the pixels around its predicted contour points
// (2.9 % of the boxes' pixels on clip 05_04, initialisations included), so
// Compute() does the linear part of the exact Euclidean transform only: the
// outline and, per column, the squared vertical distance g^2(x, y) to the
// nearest outline pixel in that column (two sweeps). A pixel's distance is
// then the exact minimum
// D^2(x, y) = min over x' of (x - x')^2 + g^2(x', y), searched outwards from x
// until (x - x')^2 reaches the best value found, and kept in a cache the first
// time a lookup reads the pixel. D = sqrt(float(D^2)) is bit for bit what
// cv::distanceTransform(DIST_L2, DIST_MASK_PRECISE) gives (test
// Chamfer.OnDemandDistancesEqualOpenCvBitForBit).
//
// Units: pixels. Frames: image (x = column, y = row, pixel centres at integers).
// Thread-safety: Lookup() and distance() fill the cache of the image they are
// called on, so one DistanceImage must not be read by two threads at once;
// distinct images are independent. Move-only (a copy would share the cache's
// buffer with the original); a moved-from image may only be destroyed or
// Compute()d again. Compute() reuses its buffers.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include <cstdint>
#include <vector>

namespace conetrack::tracker {

// Bilinear interpolation of a CV_32FC1 image at (x, y) (eq. 59) with its
// gradient. Requires 0 <= x < cols - 1 and 0 <= y < rows - 1.
double BilinearWithGradient(const cv::Mat& image, double x, double y, Eigen::Vector2d* gradient);

// The bilinear formula of eq. 59 on the four pixel values around (u1 + r1, u2 + r2), with its gradient.
inline double BilinearFromCorners(double c00, double c10, double c01, double c11, double r1, double r2,
                                  Eigen::Vector2d* gradient) {
  if (gradient) {
    (*gradient)[0] = (1 - r2) * (c10 - c00) + r2 * (c11 - c01);
    (*gradient)[1] = (1 - r1) * (c01 - c00) + r1 * (c11 - c10);
  }
  return (1 - r1) * (1 - r2) * c00 + r1 * (1 - r2) * c10 + (1 - r1) * r2 * c01 + r1 * r2 * c11;
}

class DistanceImage {
 public:
  DistanceImage() = default;
  DistanceImage(DistanceImage&&) = default;
  DistanceImage& operator=(DistanceImage&&) = default;
  DistanceImage(const DistanceImage&) = delete;
  DistanceImage& operator=(const DistanceImage&) = delete;

  // Computes the outline of `mask` (CV_8UC1, 0 / non-zero) and the column distances inside roi (clipped to the
  // image; an empty roi means the whole image). Distances follow on demand.
  void Compute(const cv::Mat& mask, cv::Rect roi, bool signed_distance);

  // Distance (pixels) at an image point, with d value / d (x, y). Returns false (and
  // value = outside_value, zero gradient) outside the computed region.
  bool Lookup(double x, double y, double* value, Eigen::Vector2d* gradient) const;
  // Whether Lookup(x, y) would return true (the point's four pixels are inside the region), without computing or
  // caching any distance.
  bool Inside(double x, double y) const {
    const double lx = x - roi_.x, ly = y - roi_.y;
    return lx >= 0 && ly >= 0 && lx < roi_.width - 1 && ly < roi_.height - 1;
  }

  // The whole distance image (CV_32FC1, roi size): every pixel not yet read is computed first.
  const cv::Mat& distance() const;
  const cv::Mat& outline() const { return outline_inv_; }   // CV_8UC1, roi size, 0 on the outline
  const cv::Rect& roi() const { return roi_; }
  bool signed_distance() const { return signed_; }
  // The number of pixels computed so far (cached): a measure of the on-demand saving, for tests and benchmarks.
  int computed_pixels() const { return computed_; }
  double outside_value = 1e3;

 private:
  // The distance at roi pixel (x, y), from the cache or computed into it.
  float At(int x, int y) const {
    float& v = distance_.ptr<float>(y)[x];
    if (v == kUnset) v = Solve(x, y);
    return v;
  }
  float Solve(int x, int y) const;

  static constexpr float kUnset = -3.0e38f;  // no distance is this negative
  cv::Rect roi_;
  bool signed_ = true;
  bool empty_ = true;         // no outline pixel in roi: every pixel is outside_value
  cv::Mat outline_inv_;       // 255 everywhere except 0 on outline pixels
  cv::Mat inside_;            // CV_8UC1, roi size: the mask (non-zero inside), for the signed distance
  cv::Mat column_sq_;         // CV_32SC1, roi size: g^2, the squared distance to the column's nearest outline pixel
  std::vector<unsigned char> zeros_;  // a background row, for the rows beyond the image
  std::vector<int32_t> below_;        // the upward sweep's previous row (unsquared g)
  mutable cv::Mat distance_;  // CV_32FC1, roi size: the cache, kUnset where not computed yet
  mutable int computed_ = 0;
};

}  // namespace conetrack::tracker
