#include "tracker/chamfer.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cassert>
#include <cmath>
#include <cstdint>

namespace conetrack::tracker {

double BilinearWithGradient(const cv::Mat& image, double x, double y, Eigen::Vector2d* gradient) {
  assert(image.type() == CV_32FC1);
  const int u1 = static_cast<int>(std::floor(x)), u2 = static_cast<int>(std::floor(y));
  assert(u1 >= 0 && u2 >= 0 && u1 + 1 < image.cols && u2 + 1 < image.rows);
  const float* row0 = image.ptr<float>(u2) + u1;
  const float* row1 = image.ptr<float>(u2 + 1) + u1;
  return BilinearFromCorners(row0[0], row0[1], row1[0], row1[1], x - u1, y - u2, gradient);
}

void DistanceImage::Compute(const cv::Mat& mask, cv::Rect roi, bool signed_distance) {
  assert(mask.type() == CV_8UC1);
  const cv::Rect full(0, 0, mask.cols, mask.rows);
  roi_ = roi.area() > 0 ? (roi & full) : full;
  signed_ = signed_distance;
  const int w = roi_.width, h = roi_.height;
  outline_inv_.create(h, w, CV_8UC1);
  if (w < 2 || h < 2) {
    roi_ = cv::Rect();
    empty_ = true;
    distance_.release();
    return;
  }
  // Inner boundary: a mask pixel with a background 4-neighbour. Pixels beyond the image count as background;
  // pixels beyond the ROI (but inside the image) are read from the mask. Then g, the distance to the nearest
  // outline pixel in the column, downwards (g = 0 on the outline, min(g above + 1, inf) elsewhere; inf = w + h is
  // more than any distance in the region). The loops over x are branch-free for the vectoriser.
  const int32_t inf = w + h;
  assert(inf < 46340);  // inf^2 fits in int32
  if (zeros_.size() < static_cast<size_t>(w)) zeros_.assign(static_cast<size_t>(w), 0);  // only ever zeros
  column_sq_.create(h, w, CV_32SC1);
  const bool left_in_image = roi_.x > 0, right_in_image = roi_.x + w < mask.cols;
  unsigned char any = 0;
  for (int y = 0; y < h; ++y) {
    const int gy = roi_.y + y;
    const unsigned char* __restrict m = mask.ptr<unsigned char>(gy) + roi_.x;
    const unsigned char* __restrict up = gy > 0 ? mask.ptr<unsigned char>(gy - 1) + roi_.x : zeros_.data();
    const unsigned char* __restrict dn = gy + 1 < mask.rows ? mask.ptr<unsigned char>(gy + 1) + roi_.x : zeros_.data();
    unsigned char* __restrict o = outline_inv_.ptr<unsigned char>(y);
    auto edge = [&](int x, bool l, bool r) -> unsigned char {
      return (m[x] != 0) & ((!l) | (!r) | (up[x] == 0) | (dn[x] == 0));
    };
    // Ends: the neighbour beyond the ROI is read from the mask where the image has it.
    unsigned char e0 = edge(0, left_in_image && m[-1] != 0, m[1] != 0);
    unsigned char e1 = edge(w - 1, m[w - 2] != 0, right_in_image && m[w] != 0);
    o[0] = static_cast<unsigned char>(e0 - 1);  // 0 on the outline, 255 elsewhere
    o[w - 1] = static_cast<unsigned char>(e1 - 1);
    any |= e0 | e1;
    for (int x = 1; x < w - 1; ++x) {
      const unsigned char e = (m[x] != 0) & ((m[x - 1] == 0) | (m[x + 1] == 0) | (up[x] == 0) | (dn[x] == 0));
      o[x] = static_cast<unsigned char>(e - 1);
      any |= e;
    }
    int32_t* __restrict g = column_sq_.ptr<int32_t>(y);
    if (y == 0) {
      for (int x = 0; x < w; ++x) g[x] = o[x] ? inf : 0;
    } else {
      const int32_t* __restrict gp = column_sq_.ptr<int32_t>(y - 1);
      for (int x = 0; x < w; ++x) g[x] = std::min(gp[x] + 1, inf) & -static_cast<int32_t>(o[x] != 0);
    }
  }
  distance_.create(h, w, CV_32FC1);
  computed_ = 0;
  empty_ = !any;
  if (empty_) {
    // No outline in the region: every point is far.
    distance_.setTo(static_cast<float>(outside_value));
    return;
  }
  distance_.setTo(kUnset);
  mask(roi_).copyTo(inside_);
  // Upwards: g = min(g, g below + 1), stored squared (the row below's unsquared g kept in below_).
  below_.resize(static_cast<size_t>(w));
  {
    int32_t* __restrict below = below_.data();
    int32_t* __restrict g = column_sq_.ptr<int32_t>(h - 1);
    for (int x = 0; x < w; ++x) {
      below[x] = g[x];
      g[x] *= g[x];
    }
    for (int y = h - 2; y >= 0; --y) {
      g = column_sq_.ptr<int32_t>(y);
      for (int x = 0; x < w; ++x) {
        const int32_t v = std::min(g[x], below[x] + 1);
        below[x] = v;
        g[x] = v * v;
      }
    }
  }
}

float DistanceImage::Solve(int x, int y) const {
  const int w = roi_.width;
  const int32_t* g = column_sq_.ptr<int32_t>(y);
  int32_t best = g[x];
  // Columns x - k and x + k cost at least k^2: stop when that reaches the best.
  for (int k = 1; k * k < best; ++k) {
    const int32_t k2 = k * k;
    const bool left = x - k >= 0, right = x + k < w;
    if (left) best = std::min(best, k2 + g[x - k]);
    if (right) best = std::min(best, k2 + g[x + k]);
    if (!left && !right) break;
  }
  ++computed_;
  const float d = std::sqrt(static_cast<float>(best));
  if (!signed_) return d;
  return inside_.ptr<unsigned char>(y)[x] ? -(d + 0.5f) : d - 0.5f;
}

const cv::Mat& DistanceImage::distance() const {
  if (!empty_)
    for (int y = 0; y < distance_.rows; ++y)
      for (int x = 0; x < distance_.cols; ++x) At(x, y);
  return distance_;
}

bool DistanceImage::Lookup(double x, double y, double* value, Eigen::Vector2d* gradient) const {
  const double lx = x - roi_.x, ly = y - roi_.y;
  if (!Inside(x, y)) {
    *value = outside_value;
    if (gradient) gradient->setZero();
    return false;
  }
  const int u1 = static_cast<int>(lx), u2 = static_cast<int>(ly);  // floor: lx, ly >= 0
  *value = BilinearFromCorners(At(u1, u2), At(u1 + 1, u2), At(u1, u2 + 1), At(u1 + 1, u2 + 1), lx - u1, ly - u2,
                               gradient);
  return true;
}

}  // namespace conetrack::tracker
