#include "tracker/chamfer.h"

#include <opencv2/imgproc.hpp>

#include <cassert>
#include <cmath>

namespace conetrack::tracker {

double BilinearWithGradient(const cv::Mat& image, double x, double y, Eigen::Vector2d* gradient) {
  assert(image.type() == CV_32FC1);
  const int u1 = static_cast<int>(std::floor(x)), u2 = static_cast<int>(std::floor(y));
  assert(u1 >= 0 && u2 >= 0 && u1 + 1 < image.cols && u2 + 1 < image.rows);
  const double r1 = x - u1, r2 = y - u2;
  const float* row0 = image.ptr<float>(u2) + u1;
  const float* row1 = image.ptr<float>(u2 + 1) + u1;
  const double c00 = row0[0], c10 = row0[1], c01 = row1[0], c11 = row1[1];
  if (gradient) {
    (*gradient)[0] = (1 - r2) * (c10 - c00) + r2 * (c11 - c01);
    (*gradient)[1] = (1 - r1) * (c01 - c00) + r1 * (c11 - c10);
  }
  return (1 - r1) * (1 - r2) * c00 + r1 * (1 - r2) * c10 + (1 - r1) * r2 * c01 + r1 * r2 * c11;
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
    return;
  }
  // Inner boundary: a mask pixel with a background 4-neighbour. Pixels beyond
  // the image count as background; pixels beyond the ROI (but inside the image) are read from the mask.
  bool any = false;
  for (int y = 0; y < h; ++y) {
    const int gy = roi_.y + y;
    const unsigned char* m = mask.ptr<unsigned char>(gy) + roi_.x;
    const unsigned char* up = gy > 0 ? mask.ptr<unsigned char>(gy - 1) + roi_.x : nullptr;
    const unsigned char* dn = gy + 1 < mask.rows ? mask.ptr<unsigned char>(gy + 1) + roi_.x : nullptr;
    unsigned char* o = outline_inv_.ptr<unsigned char>(y);
    for (int x = 0; x < w; ++x) {
      unsigned char v = 255;
      if (m[x]) {
        const int gx = roi_.x + x;
        const bool left = gx > 0 ? m[x - 1] != 0 : false;
        const bool right = gx + 1 < mask.cols ? m[x + 1] != 0 : false;
        const bool u = up ? up[x] != 0 : false;
        const bool d = dn ? dn[x] != 0 : false;
        if (!(left && right && u && d)) v = 0, any = true;
      }
      o[x] = v;
    }
  }
  if (!any) {
    // No outline in the region: every point is far.
    distance_.create(h, w, CV_32FC1);
    distance_.setTo(static_cast<float>(outside_value));
    return;
  }
  cv::distanceTransform(outline_inv_, distance_, cv::DIST_L2, cv::DIST_MASK_PRECISE, CV_32F);  // exact, and faster than the 5x5 chamfer here
  if (signed_) {
    for (int y = 0; y < h; ++y) {
      const unsigned char* m = mask.ptr<unsigned char>(roi_.y + y) + roi_.x;
      float* d = distance_.ptr<float>(y);
      for (int x = 0; x < w; ++x) d[x] = m[x] ? -(d[x] + 0.5f) : d[x] - 0.5f;
    }
  }
}

bool DistanceImage::Lookup(double x, double y, double* value, Eigen::Vector2d* gradient) const {
  const double lx = x - roi_.x, ly = y - roi_.y;
  if (!(lx >= 0 && ly >= 0 && lx < roi_.width - 1 && ly < roi_.height - 1)) {
    *value = outside_value;
    if (gradient) gradient->setZero();
    return false;
  }
  *value = BilinearWithGradient(distance_, lx, ly, gradient);
  return true;
}

}  // namespace conetrack::tracker
