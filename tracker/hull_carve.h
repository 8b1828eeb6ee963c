// Visual hull carving: the voxels whose centres project inside the silhouette of EVERY camera.
//
// Purpose: one implementation of the carving used by the posture initialisation (posture_init.h: a coarse
// hull for the subject's size and placement), the hull cross-section estimate of the subject's shape
// (hull_shape.h) and the consistency ceiling of a recording (tools/bench_hull.cc).
//
// Method: a regular grid of cubic voxels of edge `step` over an axis-aligned box; a voxel is occupied when
// its centre projects (calib::Camera::Project, i.e. through the lens distortion, as the tracker predicts)
// to a pixel (rounded to the nearest pixel centre) that is non-zero in every camera's mask. A point that
// projects outside an image or behind a camera is carved away.
//
// Units: the rig's (metres of the calibration), pixels. Frames: the rig's world.
// Thread-safety: pure functions; a VoxelHull is a value.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <opencv2/core.hpp>
#include <vector>

#include "calib/camera.h"

namespace conetrack::tracker {

// Occupancy grid: voxel (i, j, k) has its centre at lo + step * (i + 0.5, j + 0.5, k + 0.5).
struct VoxelHull {
  Eigen::Vector3d lo = Eigen::Vector3d::Zero();
  double step = 0;
  int nx = 0, ny = 0, nz = 0;
  std::vector<uint8_t> occ;  // 1: occupied; index (k * ny + j) * nx + i

  Eigen::Vector3d Centre(int i, int j, int k) const { return lo + step * Eigen::Vector3d(i + 0.5, j + 0.5, k + 0.5); }
  // 0 outside the grid.
  uint8_t get(int i, int j, int k) const {
    if (i < 0 || j < 0 || k < 0 || i >= nx || j >= ny || k >= nz) return 0;
    return occ[(static_cast<size_t>(k) * ny + j) * nx + i];
  }
  size_t Occupied() const;
  // Centres of the occupied voxels.
  std::vector<Eigen::Vector3d> OccupiedCentres() const;
  // Occupied box (voxel faces); false when empty.
  bool Bounds(Eigen::Vector3d* box_lo, Eigen::Vector3d* box_hi) const;
};

// True when p projects into a non-zero pixel of every camera's mask (masks: CV_8UC1, one per camera).
bool InAllMasks(const calib::Rig& rig, const std::vector<cv::Mat>& masks, const Eigen::Vector3d& p);

// Carves the box [lo, hi] with voxels of edge `step` (the grid covers the box, rounded up).
VoxelHull CarveVisualHull(const calib::Rig& rig, const std::vector<cv::Mat>& masks, const Eigen::Vector3d& lo,
                          const Eigen::Vector3d& hi, double step);

// Coarse visual hull of the masks: the voxel centres inside every camera's mask, `voxels` voxels along the
// longest side of the cube of half size half_extent around `centre`, refined once in the occupied box (with a
// margin of one coarse voxel). Returns false when no voxel survives. lo/hi: occupied box; centroid: mean of
// the occupied voxel centres (second pass).
bool CoarseVisualHull(const calib::Rig& rig, const std::vector<cv::Mat>& masks, const Eigen::Vector3d& centre,
                      double half_extent, int voxels, Eigen::Vector3d* lo, Eigen::Vector3d* hi,
                      Eigen::Vector3d* centroid);

// Fine hull around a point: CoarseVisualHull (48 voxels in the cube of half size half_extent), then
// CarveVisualHull with `step` in its occupied box grown by `margin`. Empty hull (nx = 0) when nothing survives.
VoxelHull CarveVisualHullAround(const calib::Rig& rig, const std::vector<cv::Mat>& masks,
                                const Eigen::Vector3d& centre, double half_extent, double step, double margin);

// The hull's reprojection into a camera: the pixel of every surface voxel's centre (occupied voxels with an
// empty 6-neighbour), then a 3x3 closing for the gaps (voxels must be smaller than a pixel's footprint).
// CV_8UC1 of the camera's size, 0/255.
cv::Mat ReprojectVisualHull(const VoxelHull& hull, const calib::Camera& camera);

}  // namespace conetrack::tracker
