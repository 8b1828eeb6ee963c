// Multi-view consistency of the unexplained silhouette: the 3-D volume that every camera sees as foreground
// and several cameras see as NOT explained by the predicted body (lost-limb test; coverage.h's companion).
//
// Purpose: the coverage test (coverage.h) flags a fit when the mean unexplained fraction of the observed
// foreground exceeds a threshold (0.05). A single forearm or arm left folded while the real one is raised
// leaves only 0.03-0.05 unexplained (measured: the daemon demo's right arm, CMU 05_04 frames 160-230), the same
// as the scattered residue that silhouette noise and shape mismatch leave on a good fit. The two differ in 3-D:
// a missing limb is a solid that all cameras see and the model does not explain; noise blobs and holes are
// view-specific, and a mismatch band is thinner than the tolerance. This measures that solid.
//
// Method: rays are cast from every pixel_step-th unexplained pixel of every camera (SilhouetteCoverage's
// grid, after its Compute at the fitted pose) and sampled every voxel_m inside `bounds` (the predicted body's
// box grown by an arm's length). A sample X counts when it projects (calib::Camera::Project, with the lens
// distortion) into observed foreground in EVERY camera, and onto unexplained foreground in at least
// min_unexplained_cameras cameras (the ray's own included). Counted samples are merged on a voxel grid of
// edge voxel_m; the result is the number of distinct voxels times voxel_m^3. A forearm of the default model
// (0.25 m, radius ~0.04 m) is ~1.3 litres; its visual hull from 6 views is larger.
//
// Units: metres (the rig's), m^3; pixels. Frames: the rig's world.
// Thread-safety: a per-thread workspace (Measure reuses its buffers).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <opencv2/core.hpp>
#include <unordered_set>
#include <vector>

#include "calib/camera.h"
#include "tracker/coverage.h"

namespace conetrack::tracker {

struct UnexplainedHullOptions {
  int pixel_step = 4;               // rays from every pixel_step-th unexplained pixel (image px, both axes)
  double voxel_m = 0.03;            // ray sampling step and merging grid (m)
  int min_unexplained_cameras = 3;  // cameras that must see a counted point as unexplained
};

struct UnexplainedHullStats {
  double volume_m3 = 0;  // distinct counted voxels x voxel_m^3
  int rays = 0;          // rays cast
  int voxels = 0;        // distinct counted voxels
};

class UnexplainedHull {
 public:
  explicit UnexplainedHull(UnexplainedHullOptions options = {}) : options_(options) {}
  // coverage: after Compute on these masks (CV_8UC1, one per camera of rig). bounds: the region sampled.
  UnexplainedHullStats Measure(const calib::Rig& rig, const std::vector<cv::Mat>& masks,
                               const SilhouetteCoverage& coverage, const Eigen::AlignedBox3d& bounds);
  const UnexplainedHullOptions& options() const { return options_; }

 private:
  UnexplainedHullOptions options_;
  std::unordered_set<long long> voxels_;
};

}  // namespace conetrack::tracker
