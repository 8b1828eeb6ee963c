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
// Coverage recoveries (tracker.coverage_recovery): with tracker.async_recovery
// (the default) they run off the tracking thread (AsyncRecovery, see
// async_recovery.h): the main tracker runs with coverage_recovery off, so a
// flagged frame (FrameResult::coverage_lost) costs no more than any other;
// its masks and fitted pose go to the worker, which recovers, re-tracks the
// frames tracked meanwhile (catch-up) and, when its caught-up pose explains
// more of the silhouettes than the main tracker's at the same frame, hands it
// over: Track() applies it (Tracker::SetPose) before fitting the next set,
// and says so in Output::handed_over (the pipeline records it as a
// "recovery_handover" event so that a replay applies the same pose at the
// same set: UseScriptedRecovery() + ApplyRecordedHandover()). With
// async_recovery false the recovery runs inline in the main tracker, as
// before (deterministic, but stalls the thread 0.05-1.5 s). A real loss
// (status lost: RMS, jump): inline, the main tracker re-initialises
// synchronously (1-2 s; the pipeline's tracker backlog keeps the sets that
// arrive meanwhile), also with async_recovery unless async_reinitialise is
// set (the default is not); with async_reinitialise, the main tracker
// (auto_reinitialise off) goes on
// from its last good pose (status lost until it or a hand-over recovers) and
// the worker initialises from the silhouettes of the lost set, catches up and
// hands over as for a recovery; meanwhile the sets are not fitted (a fit from
// the stale pose costs 100-200 ms and explains nothing) but published as lost
// at the last good pose (Output::waited; recorded as "recovery_wait"). Only the very first fit (no pose to go on
// from) and ground-truth starts stay on the tracking thread.
//
// Units: metres, radians, pixels. Frames: the rig's world (z up).
// Thread-safety: Track()/Reset()/ApplyRecordedHandover() from one thread (the
// tracker stage's); PartsAndJoints(), Skeleton() and RecoveryStatus() are
// const and thread-safe. UseScriptedRecovery() before the first Track().
#pragma once

#include <map>
#include <memory>
#include <opencv2/core.hpp>
#include <vector>

#include <nlohmann/json.hpp>

#include "calib/camera.h"
#include "daemon/async_recovery.h"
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
    bool coverage_lost = false;        // the main tracker's coverage test flagged this fit
    int second_start = 0;              // FrameResult::second_start: 1 fitted again from the previous pose, 2 and kept
    bool rms_jump = false;             // FrameResult::rms_jump (tracker.rms_jump_recovery)
    int roll_flip = 0;                 // FrameResult::roll_flip (tracker.roll_flip): 1 a roll re-fit ran, 2 and kept
    double unexplained = -1;           // unexplained foreground fraction of this fit (-1: not measured)
    bool recovery_started = false;     // this set started an off-thread recovery
    bool waited = false;               // lost, waiting for the worker's re-initialisation: not fitted
    bool handed_over = false;          // a recovered, caught-up pose was applied before this set was fitted
    std::vector<double> handover_params;  // that pose (for the recording's replay event)
  };

  TrackerStage(tracker::BodyModel model, calib::Rig rig, const TrackerConfig& config, int roi_margin_px = 40);
  ~TrackerStage();
  // masks[i]: camera i's CV_8UC1 0/255 silhouette, or an empty Mat when the
  // camera delivered nothing. ground_truth: the simulation's true parameters
  // of this set (empty for real cameras); used only with tracker.init
  // "ground_truth", to start a track (first frame, after a loss or a reset).
  Output Track(const std::vector<cv::Mat>& masks, const std::vector<double>& ground_truth = {});
  // Forget the track: the next frame initialises from the silhouettes (a running recovery is cancelled).
  void Reset();
  // Replay of a session recorded with off-thread recovery: no worker; the
  // recorded hand-overs are applied instead, before the same sets.
  void UseScriptedRecovery();
  void ApplyRecordedHandover(const std::vector<double>& params);
  void SkipNextFit();  // replay: the next Track() does what the live one did while waiting (Output::waited)
  // "off" | "inline" | "async" | "scripted"
  const char* recovery_mode() const;
  // {"mode", "started", "handed_over", "reinit_started", "reinit_handed_over", "rejected", "not_better", "lost_in_catch_up", "abandoned",
  //  "catch_up_frames", "running", "buffered", "max_buffered", "buffer_capacity", "last_recover_ms", "max_recover_ms"}
  nlohmann::json RecoveryStatus() const;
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
  tracker::Pose last_good_pose_;  // the last fit with status tracking (async: where a lost track goes on from)
  bool have_good_pose_ = false;
  bool async_reinitialise_ = false;  // config.async_reinitialise (a loss re-initialised by the worker)
  bool waiting_ = false;    // lost, waiting for the worker's re-initialisation: fits skipped
  bool skip_next_ = false;  // replay: the live tracker skipped this set's fit
  bool force_set_pose_ = false;  // a hand-over: the next Track() starts the tracker from last_pose_
  enum class Recovery { kOff, kInline, kAsync, kScripted } recovery_ = Recovery::kOff;
  int recovery_buffer_ = 0;
  uint64_t seq_ = 0;             // frames fitted by the main tracker (ids for the recovery)
  std::unique_ptr<AsyncRecovery> async_;  // last member: destroyed (worker joined) first
  void ApplyPose(const tracker::Pose& pose);
};

// Mean distance (mm) between the joint centres of two parameter vectors.
double JointCentreErrorMm(const tracker::BodyModel& model, const std::vector<double>& a,
                          const std::vector<double>& b);

}  // namespace conetrack::daemon
