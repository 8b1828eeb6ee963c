#include "tracker/coverage.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>

namespace conetrack::tracker {
namespace {
constexpr int kBlock = 8;  // grid samples per block of Compute's background skip

// Whether the n bytes at b (n a multiple of 8) are all 0.
bool AllZero(const unsigned char* b, int n) {
  std::uint64_t any = 0;
  for (int k = 0; k < n; k += 8) {
    std::uint64_t w;
    std::memcpy(&w, b + k, 8);
    any |= w;
  }
  return any == 0;
}
}  // namespace

void SilhouetteCoverage::Compute(const PredictedSilhouettes& sil, const std::vector<cv::Mat>& masks, CoverageStats* out,
                                 const std::vector<bool>* use) {
  const int N = static_cast<int>(masks.size());
  const int step = std::max(1, options_.step);
  out->unexplained_per_camera.assign(N, 0.0);
  out->iou_per_camera.assign(N, 0.0);
  out->observed_px_per_camera.assign(N, 0);
  const int r = static_cast<int>(std::lround(options_.dilate_px / step));
  if (r > 0 && kernel_.rows != 2 * r + 1)
    kernel_ = cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(2 * r + 1, 2 * r + 1));
  double sum_unexplained = 0, sum_iou = 0, worst = 0;
  int cams_observed = 0, cams_any = 0;
  boxes_.assign(N, cv::Rect());
  unexplained_.resize(N);
  for (int c = 0; c < N && c < sil.num_cameras(); ++c) {
    const cv::Mat& mask = masks[c];
    cv::Rect box = sil.BoundingBox(c, use);
    if (box.area() > 0) {
      const int m = std::max(options_.min_margin_px, static_cast<int>(options_.margin_fraction * box.height));
      box = cv::Rect(box.x - m, box.y - m, box.width + 2 * m, box.height + 2 * m);
    }
    box &= cv::Rect(0, 0, mask.cols, mask.rows);
    if (box.area() == 0) continue;
    const cv::Size size((box.width + step - 1) / step, (box.height + step - 1) / step);
    // The tolerance band grows the raster its thresholds were tuned on (edges included); the IoU takes the
    // silhouette's own area.
    sil.Rasterise(c, use, box.tl(), step, size, &predicted_, PredictedSilhouettes::RasterMode::kCentresAndEdges);
    sil.Rasterise(c, use, box.tl(), step, size, &exact_, PredictedSilhouettes::RasterMode::kCentres);
    const cv::Mat* tolerant = &predicted_;
    if (r > 0) {
      cv::dilate(predicted_, dilated_, kernel_);
      tolerant = &dilated_;
    }
    long observed = 0, unexplained = 0, inter = 0, uni = 0;
    boxes_[c] = box;
    unexplained_[c].create(size, CV_8UC1);
    // Most of the box is background in the mask and in both rasters: blocks of 8 grid samples whose mask bytes
    // (all of them, the skipped ones between samples too) and raster bytes are all 0 add nothing to any count and
    // are unexplained nowhere. The other blocks are counted sample by sample.
    const int mask_bytes = mask.cols - box.x;  // the row's bytes from the box's left edge
    for (int j = 0; j < size.height; ++j) {
      const unsigned char* o = mask.ptr<unsigned char>(box.y + j * step) + box.x;
      const unsigned char* p = exact_.ptr<unsigned char>(j);
      const unsigned char* t = tolerant->ptr<unsigned char>(j);
      unsigned char* u = unexplained_[c].ptr<unsigned char>(j);
      for (int i0 = 0; i0 < size.width; i0 += kBlock) {
        const int i1 = std::min(size.width, i0 + kBlock);
        if (i1 - i0 == kBlock && (i0 + kBlock) * step <= mask_bytes && AllZero(p + i0, kBlock) &&
            AllZero(t + i0, kBlock) && AllZero(o + i0 * step, kBlock * step)) {
          std::memset(u + i0, 0, kBlock);
          continue;
        }
        for (int i = i0; i < i1; ++i) {
          const bool ob = o[i * step] != 0, pr = p[i] != 0;
          observed += ob;
          u[i] = ob && !t[i];
          unexplained += u[i];
          inter += ob && pr;
          uni += ob || pr;
        }
      }
    }
    out->observed_px_per_camera[c] = static_cast<int>(observed * step * step);
    if (uni > 0) {
      out->iou_per_camera[c] = static_cast<double>(inter) / uni;
      sum_iou += out->iou_per_camera[c];
      ++cams_any;
    }
    if (observed > 0) {
      const double u = static_cast<double>(unexplained) / observed;
      out->unexplained_per_camera[c] = u;
      sum_unexplained += u;
      worst = std::max(worst, u);
      ++cams_observed;
    }
  }
  out->unexplained = cams_observed ? sum_unexplained / cams_observed : 0.0;
  out->max_unexplained = worst;
  out->iou = cams_any ? sum_iou / cams_any : 0.0;
}

bool SilhouetteCoverage::Unexplained(int c, int x, int y) const {
  if (c < 0 || c >= static_cast<int>(boxes_.size()) || boxes_[c].area() == 0) return false;  // not computed
  const cv::Rect& box = boxes_[c];
  const int step = std::max(1, options_.step);
  const int i = (x - box.x + step / 2) / step, j = (y - box.y + step / 2) / step;
  if (x < box.x || y < box.y || i >= unexplained_[c].cols || j >= unexplained_[c].rows) return false;
  return unexplained_[c].at<unsigned char>(j, i) != 0;
}

}  // namespace conetrack::tracker
