// Pose files of a session: poses.tsv (line-oriented, standard tools) and
// poses.bvh (Blender / MotionBuilder import).
//
// poses.tsv: a '#' comment line naming the format, then one header line of
// tab-separated column names, then one line per tracked frame set:
//   frame trigger trigger_time_s status rms_px iterations cameras_used
//   <the 54 parameter names ...> <joint>.x <joint>.y <joint>.z ...
// Each line is flushed when written, so the file is complete up to the last
// tracked frame even after kill -9. Metres, radians, seconds of the host clock.
//
// poses.bvh: the body model's part hierarchy (parts() order, parents first),
// OFFSET of each part = its joint in the parent's frame, End Site at the tip
// of each leaf's cone; root channels Xposition Yposition Zposition Zrotation
// Xrotation Yrotation, other parts Zrotation Xrotation Yrotation (degrees;
// R = Rz Rx Ry). Converted to the BVH convention Y up (world Z up -> BVH Y,
// world Y -> BVH -Z) and centimetres. Rotations are the parts' rotations
// relative to their parent (from the world_from_part of each sample), so the
// file is independent of the model's DOF layout. Written at Close() (a BVH
// header holds the frame count); rewritten from poses.tsv by nothing else.
//
// Thread-safety: single-threaded (the recorder's thread).
#pragma once

#include <Eigen/Core>
#include <cstdio>
#include <string>
#include <vector>

#include "daemon/pose_message.h"

namespace conetrack::daemon {

// The skeleton the pose files need (built from tracker::BodyModel).
struct SkeletonInfo {
  std::vector<std::string> part_names;
  std::vector<int> parents;                   // -1 for the root
  std::vector<Eigen::Vector3d> joint_in_parent_m;  // zero pose, parent frame (world-aligned at zero pose)
  std::vector<Eigen::Vector3d> end_in_part_m;      // tip of the part (End Site of leaves)
  std::vector<std::string> param_names;
};

class PoseFileWriter {
 public:
  ~PoseFileWriter();
  // Opens <dir>/poses.tsv (when tsv) and prepares <dir>/poses.bvh (when bvh).
  bool Open(const std::string& dir, const SkeletonInfo& skeleton, double fps, bool tsv, bool bvh,
            std::string* error);
  void Add(const PoseSample& pose);
  // Writes the BVH and closes the TSV. Returns the paths written.
  std::vector<std::string> Close();
  int frames() const { return frames_; }

 private:
  SkeletonInfo skel_;
  std::string dir_;
  double fps_ = 30;
  std::FILE* tsv_ = nullptr;
  bool bvh_ = false;
  int frames_ = 0;
  std::vector<std::vector<double>> bvh_rows_;
};

// R = Rz(z) Rx(x) Ry(y): returns (z, x, y) in radians.
Eigen::Vector3d EulerZXY(const Eigen::Matrix3d& R);
// Writes a BVH from samples (used by PoseFileWriter; exposed for tests).
bool WriteBvh(const std::string& path, const SkeletonInfo& skel, double fps,
              const std::vector<std::vector<double>>& rows, std::string* error);
// One BVH MOTION row (values in channel order) of a sample.
std::vector<double> BvhRow(const SkeletonInfo& skel, const PoseSample& pose);

}  // namespace conetrack::daemon
