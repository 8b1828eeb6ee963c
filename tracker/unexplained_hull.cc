#include "tracker/unexplained_hull.h"

#include <algorithm>
#include <cmath>

namespace conetrack::tracker {
namespace {

// Entry and exit parameters of the ray o + t d in the box; false when it misses it (or only behind o).
bool ClipRay(const Eigen::Vector3d& o, const Eigen::Vector3d& d, const Eigen::AlignedBox3d& box, double* t0,
             double* t1) {
  double lo = 0, hi = 1e30;
  for (int k = 0; k < 3; ++k) {
    if (std::abs(d[k]) < 1e-12) {
      if (o[k] < box.min()[k] || o[k] > box.max()[k]) return false;
      continue;
    }
    double a = (box.min()[k] - o[k]) / d[k], b = (box.max()[k] - o[k]) / d[k];
    if (a > b) std::swap(a, b);
    lo = std::max(lo, a);
    hi = std::min(hi, b);
  }
  *t0 = lo;
  *t1 = hi;
  return hi > lo;
}

}  // namespace

UnexplainedHullStats UnexplainedHull::Measure(const calib::Rig& rig, const std::vector<cv::Mat>& masks,
                                              const SilhouetteCoverage& coverage,
                                              const Eigen::AlignedBox3d& bounds) {
  UnexplainedHullStats out;
  voxels_.clear();
  const int N = std::min(static_cast<int>(masks.size()), static_cast<int>(rig.cameras.size()));
  const double h = options_.voxel_m;
  if (N == 0 || !(h > 0) || bounds.isEmpty()) return out;
  const int step = std::max(1, coverage.options().step);
  const int every = std::max(1, (options_.pixel_step + step - 1) / step);  // grid samples between rays
  const Eigen::Vector3i dims = ((bounds.max() - bounds.min()) / h).array().ceil().cast<int>().max(1);
  for (int c = 0; c < N; ++c) {
    const cv::Rect& box = coverage.UnexplainedBox(c);
    const cv::Mat& grid = coverage.UnexplainedGrid(c);
    if (box.area() == 0 || grid.empty()) continue;
    const calib::Camera& cam = rig.cameras[c];
    const Eigen::Vector3d o = cam.center_in_world();
    for (int j = 0; j < grid.rows; j += every) {
      const unsigned char* row = grid.ptr<unsigned char>(j);
      for (int i = 0; i < grid.cols; i += every) {
        if (!row[i]) continue;
        const Eigen::Vector2d pixel(box.x + i * step, box.y + j * step);
        const Eigen::Vector3d d = cam.RayDirectionInWorld(pixel);
        double t0 = 0, t1 = 0;
        if (!ClipRay(o, d, bounds, &t0, &t1)) continue;
        ++out.rays;
        for (double t = t0 + 0.5 * h; t < t1; t += h) {
          const Eigen::Vector3d X = o + t * d;
          int unexplained = 1;  // camera c, by construction (up to the ray's sub-pixel position)
          bool inside = true;
          for (int k = 0; k < N && inside; ++k) {
            if (k == c) continue;
            Eigen::Vector2d p;
            if (!rig.cameras[k].Project(X, &p)) {
              inside = false;
              break;
            }
            const int x = static_cast<int>(std::lround(p.x())), y = static_cast<int>(std::lround(p.y()));
            if (x < 0 || y < 0 || x >= masks[k].cols || y >= masks[k].rows || !masks[k].at<unsigned char>(y, x)) {
              inside = false;
              break;
            }
            unexplained += coverage.Unexplained(k, x, y);
          }
          if (!inside || unexplained < options_.min_unexplained_cameras) continue;
          const Eigen::Vector3i v = ((X - bounds.min()) / h).array().floor().cast<int>().min(dims.array() - 1).max(0);
          voxels_.insert((static_cast<long long>(v.z()) * dims.y() + v.y()) * dims.x() + v.x());
        }
      }
    }
  }
  out.voxels = static_cast<int>(voxels_.size());
  out.volume_m3 = out.voxels * h * h * h;
  return out;
}

}  // namespace conetrack::tracker
