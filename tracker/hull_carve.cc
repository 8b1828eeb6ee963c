// Visual hull carving; see hull_carve.h.
#include "tracker/hull_carve.h"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>

namespace conetrack::tracker {

size_t VoxelHull::Occupied() const { return static_cast<size_t>(std::count(occ.begin(), occ.end(), 1)); }

std::vector<Eigen::Vector3d> VoxelHull::OccupiedCentres() const {
  std::vector<Eigen::Vector3d> out;
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i)
        if (get(i, j, k)) out.push_back(Centre(i, j, k));
  return out;
}

bool VoxelHull::Bounds(Eigen::Vector3d* box_lo, Eigen::Vector3d* box_hi) const {
  Eigen::Vector3i a(1 << 30, 1 << 30, 1 << 30), b(-1, -1, -1);
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i)
        if (get(i, j, k)) {
          a = a.cwiseMin(Eigen::Vector3i(i, j, k));
          b = b.cwiseMax(Eigen::Vector3i(i, j, k));
        }
  if (b.x() < 0) return false;
  *box_lo = lo + step * a.cast<double>();
  *box_hi = lo + step * (b.cast<double>() + Eigen::Vector3d::Ones());
  return true;
}

bool InAllMasks(const calib::Rig& rig, const std::vector<cv::Mat>& masks, const Eigen::Vector3d& p) {
  Eigen::Vector2d px;
  for (size_t c = 0; c < rig.cameras.size(); ++c) {
    if (!rig.cameras[c].Project(p, &px)) return false;
    const int x = static_cast<int>(std::lround(px.x())), y = static_cast<int>(std::lround(px.y()));
    if (x < 0 || y < 0 || x >= masks[c].cols || y >= masks[c].rows || !masks[c].at<uint8_t>(y, x)) return false;
  }
  return true;
}

VoxelHull CarveVisualHull(const calib::Rig& rig, const std::vector<cv::Mat>& masks, const Eigen::Vector3d& lo,
                          const Eigen::Vector3d& hi, double step) {
  VoxelHull g;
  g.lo = lo;
  g.step = step;
  g.nx = std::max(0, static_cast<int>(std::ceil((hi.x() - lo.x()) / step)));
  g.ny = std::max(0, static_cast<int>(std::ceil((hi.y() - lo.y()) / step)));
  g.nz = std::max(0, static_cast<int>(std::ceil((hi.z() - lo.z()) / step)));
  g.occ.assign(static_cast<size_t>(g.nx) * g.ny * g.nz, 0);
  size_t idx = 0;
  for (int k = 0; k < g.nz; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nx; ++i, ++idx) g.occ[idx] = InAllMasks(rig, masks, g.Centre(i, j, k)) ? 1 : 0;
  return g;
}

bool CoarseVisualHull(const calib::Rig& rig, const std::vector<cv::Mat>& masks, const Eigen::Vector3d& centre,
                      double half_extent, int voxels, Eigen::Vector3d* lo, Eigen::Vector3d* hi,
                      Eigen::Vector3d* centroid) {
  Eigen::Vector3d a = centre - Eigen::Vector3d::Constant(half_extent), b = centre + Eigen::Vector3d::Constant(half_extent);
  for (int pass = 0; pass < 2; ++pass) {
    const Eigen::Vector3d size = b - a;
    const double step = size.maxCoeff() / std::max(4, voxels);
    const Eigen::Vector3i n = (size / step).array().ceil().cast<int>().max(1);
    Eigen::Vector3d olo = Eigen::Vector3d::Constant(1e30), ohi = Eigen::Vector3d::Constant(-1e30), sum = Eigen::Vector3d::Zero();
    int count = 0;
    for (int k = 0; k < n.z(); ++k)
      for (int j = 0; j < n.y(); ++j)
        for (int i = 0; i < n.x(); ++i) {
          const Eigen::Vector3d p = a + step * Eigen::Vector3d(i + 0.5, j + 0.5, k + 0.5);
          if (!InAllMasks(rig, masks, p)) continue;
          olo = olo.cwiseMin(p);
          ohi = ohi.cwiseMax(p);
          sum += p;
          ++count;
        }
    if (count == 0) return false;
    *lo = olo - Eigen::Vector3d::Constant(0.5 * step);
    *hi = ohi + Eigen::Vector3d::Constant(0.5 * step);
    *centroid = sum / count;
    // Second pass: the occupied box with a margin of one coarse voxel.
    a = *lo - Eigen::Vector3d::Constant(step);
    b = *hi + Eigen::Vector3d::Constant(step);
  }
  return true;
}

VoxelHull CarveVisualHullAround(const calib::Rig& rig, const std::vector<cv::Mat>& masks,
                                const Eigen::Vector3d& centre, double half_extent, double step, double margin) {
  Eigen::Vector3d lo, hi, c;
  if (!CoarseVisualHull(rig, masks, centre, half_extent, 48, &lo, &hi, &c)) return {};
  return CarveVisualHull(rig, masks, lo - Eigen::Vector3d::Constant(margin), hi + Eigen::Vector3d::Constant(margin),
                         step);
}

cv::Mat ReprojectVisualHull(const VoxelHull& g, const calib::Camera& cam) {
  cv::Mat out = cv::Mat::zeros(cam.height(), cam.width(), CV_8UC1);
  for (int k = 0; k < g.nz; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nx; ++i) {
        if (!g.get(i, j, k)) continue;
        if (g.get(i - 1, j, k) && g.get(i + 1, j, k) && g.get(i, j - 1, k) && g.get(i, j + 1, k) &&
            g.get(i, j, k - 1) && g.get(i, j, k + 1))
          continue;  // interior: covered by its neighbours
        Eigen::Vector2d px;
        if (!cam.Project(g.Centre(i, j, k), &px)) continue;
        const int x = static_cast<int>(std::lround(px.x())), y = static_cast<int>(std::lround(px.y()));
        if (x >= 0 && y >= 0 && x < out.cols && y < out.rows) out.at<uint8_t>(y, x) = 255;
      }
  cv::morphologyEx(out, out, cv::MORPH_CLOSE, cv::getStructuringElement(cv::MORPH_RECT, cv::Size(3, 3)));
  return out;
}

}  // namespace conetrack::tracker
