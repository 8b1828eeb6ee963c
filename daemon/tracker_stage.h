// TrackerStage: the daemon's wiring of tracker::Tracker (the one place where
// the pipeline meets the tracker's API).
//
// Purpose: one fit per frame set from the silhouette masks of the cameras
// that delivered a frame. A degraded rig (a camera missing from a set) is
// tracked on the cameras left: the stage keeps one tracker::Tracker per
// subset of cameras in use, built on that sub-rig and started from the last
// pose when the subset changes (tracker::Tracker needs a mask for every
// camera of its rig; an absent camera must not look like an empty scene).
// Also: forward kinematics for the outputs (parts' world poses, joint
// centres) and the skeleton description of the pose files.
//
// Units: metres, radians, pixels. Frames: the rig's world (z up).
// Thread-safety: Track()/Reset() from one thread (the tracker stage's);
// PartsAndJoints() and Skeleton() are const and thread-safe.
#pragma once

#include <map>
#include <memory>
#include <opencv2/core.hpp>
#include <vector>

#include "calib/camera.h"
#include "daemon/config.h"
#include "daemon/pose_files.h"
#include "daemon/pose_message.h"
#include "tracker/body_model.h"
#include "tracker/kinematics.h"
#include "tracker/tracker.h"

namespace conetrack::daemon {

class TrackerStage {
 public:
  struct Output {
    std::vector<double> params;
    TrackStatus status = TrackStatus::kNoData;
    double rms_px = 0;
    int iterations = 0;
    int cameras_used = 0;
    double ms_distance = 0, ms_fit = 0;
  };

  TrackerStage(tracker::BodyModel model, calib::Rig rig, const TrackerConfig& config, int roi_margin_px = 40);
  ~TrackerStage();
  // masks[i]: camera i's CV_8UC1 0/255 silhouette, or an empty Mat when the
  // camera delivered nothing. ground_truth: the simulation's true parameters
  // of this set (empty for real cameras); used only with tracker.init
  // "ground_truth", to start a track (first frame, after a loss or a reset).
  Output Track(const std::vector<cv::Mat>& masks, const std::vector<double>& ground_truth = {});
  // Forget the track: the next frame initialises from the silhouettes.
  void Reset();
  void PartsAndJoints(const std::vector<double>& params, std::vector<PartPose>* parts,
                      std::vector<Eigen::Vector3d>* joints_m) const;
  SkeletonInfo Skeleton() const;
  const tracker::BodyModel& model() const { return model_; }
  const calib::Rig& rig() const { return rig_; }
  int num_params() const { return model_.num_params(); }

 private:
  tracker::BodyModel model_;
  calib::Rig rig_;
  tracker::TrackerOptions options_;
  std::map<uint64_t, std::unique_ptr<tracker::Tracker>> trackers_;  // by camera subset bitmask
  uint64_t current_subset_ = 0;
  bool have_pose_ = false;
  bool init_from_truth_ = false;
  tracker::Pose last_pose_;
};

// Mean distance (mm) between the joint centres of two parameter vectors.
double JointCentreErrorMm(const tracker::BodyModel& model, const std::vector<double>& a,
                          const std::vector<double>& b);

}  // namespace conetrack::daemon
