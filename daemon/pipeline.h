// Pipeline: the live (or replayed) processing chain of conetrackd.
//
//   source (acquisition + synchroniser, or a recorded session)
//     -> [acquisition thread] copy out of the driver pools, recorder tap
//     -> queue -> [silhouette thread] background model -> masks (cameras in parallel)
//     -> queue -> [tracker thread] one fit per frame set (TrackerStage)
//     -> queue -> [output thread] kinematics, TCP pose stream, recorder, pose files, statistics
//
// Live mode: every queue drops its OLDEST frame set when full (counted as
// frame_sets dropped), so acquisition never blocks and latency stays bounded.
// The tracker's input queue holds up to pipeline.tracker_backlog sets: the
// sets that arrive while the tracker is busy with a slow fit (the start-up
// initialisation, a hand-over's catch-up; any fit longer than three frame
// periods, or longer than one while the recent fits average under half of
// one) wait instead of being dropped, and are tracked in order at tracking
// speed afterwards (the rules: daemon/backlog_policy.h). A sustained overload (fits slower than the frame
// period, no stall) is not queued: the tracker then takes the newest
// queue_depth sets as before and drops the rest, so the latency stays
// bounded by the stages' costs; a backlog that grows instead of draining, or
// overflows, is cut back the same way. Sets enter it without their grey
// images (masks and metadata only). The silhouette stage's input queue holds
// pipeline.silhouette_backlog sets (drop-oldest).
// Deterministic mode (replay, benchmarks): queues wait instead; nothing drops.
//
// Background: the first silhouette.background_frames frame sets are learnt as
// the empty scene (the simulated rig shows an empty studio first); `relearn`
// learns again from the next ones. With background files (a video rig whose
// recordings show the subject from the first frame) the files' sets are
// learnt instead, at start-up and on `relearn`, and every live set is
// tracked. A recording starts with a tracker reset, so
// a replay of the session with the same configuration reproduces the live
// poses bit for bit: the recorder stores the background frame sets in force,
// every acquired frame set, which sets were learnt or tracked, and the resets.
//
// Degraded rig: a set missing cameras is tracked on the cameras present
// (status "degraded" lists the missing ones); with fewer than two, status
// "no_data" is published and the pipeline keeps running.
//
// Thread-safety: Start/Stop/Wait from the owner thread; the command methods
// (Status, StartRecording, ...) from any thread (the control server's).
#pragma once

#include <atomic>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "daemon/bounded_queue.h"
#include "daemon/config.h"
#include "daemon/frame_set.h"
#include "daemon/pose_message.h"
#include "daemon/pose_stream.h"
#include "daemon/recording_session.h"
#include "daemon/silhouette_stage.h"
#include "daemon/tracker_stage.h"

namespace conetrack::daemon {

// Where frame sets come from (live acquisition or a recorded session).
class FrameSetSource {
 public:
  enum class Result { kFrameSet, kTimeout, kEnd };
  virtual ~FrameSetSource() = default;
  virtual bool Start(std::string* error) = 0;
  virtual void Stop() = 0;
  // Waits up to timeout_ms for the next set; sets set->number (increasing).
  virtual Result Next(FrameSet* set, int timeout_ms) = 0;
  virtual int num_cameras() const = 0;
  virtual std::vector<std::string> camera_names() const = 0;
  // Per camera: name, state, fps, frames, dropped, queue_fill, queue_capacity, last_error.
  virtual nlohmann::json CameraStatus() const = 0;
  virtual std::string Describe() const = 0;
};

// The replay script: what the live pipeline did with each recorded frame set.
struct ReplayScript {
  std::vector<FrameSetPtr> initial_background;  // learnt before the first set
  std::set<uint64_t> tracked;                   // sets that reached the tracker live
  std::set<uint64_t> learn, learn_first, learn_last;  // sets learnt as background live
  std::set<uint64_t> resets;                    // tracker resets before these sets
  std::set<uint64_t> recording_drops;           // sets tracked live but missing from frames.ctrk (writer behind)
  // Off-thread recovery hand-overs: before tracking set N the live tracker was started from this pose.
  std::map<uint64_t, std::vector<double>> handovers;
  std::set<uint64_t> recovery_waits;  // sets the live tracker did not fit (lost, waiting for a re-initialisation)
};

// Running percentile window (milliseconds).
class LatencyStats {
 public:
  void Add(double ms);
  nlohmann::json Summary() const;  // {"median": .., "p99": .., "max": .., "count": ..}
  double Percentile(double q) const;

 private:
  mutable std::mutex mutex_;
  std::vector<double> window_;
  std::size_t next_ = 0;
  uint64_t count_ = 0;
  double max_ = 0;
};

struct PipelineOptions {
  bool deterministic = false;    // queues wait instead of dropping (replay, benchmarks)
  bool publish_tcp = true;       // run the pose stream server (outputs.tcp)
  std::shared_ptr<const ReplayScript> replay;  // replay mode
  // Live mode: the empty scene from files (video rigs whose recordings show the subject from the first frame;
  // LoadBackgroundFiles, sources.h): called with silhouette.background_frames, it returns that many sets, which are
  // learnt at Start (its exception fails Start) and on every relearn instead of the next live sets. Empty: learnt
  // from the first live sets.
  std::function<std::vector<FrameSetPtr>(int frames)> background_loader;
  // With background_loader: a recording of this name (raw frames or poses only) started by Start() before the
  // first set is acquired, so that it holds every set of the files. Empty: none (the caller starts recordings).
  std::string record_at_start;
  bool record_at_start_raw = true;
};

class Pipeline {
 public:
  // Called on the output thread for every published pose (console, tests, replay check).
  using PoseCallback = std::function<void(const PoseSample&)>;

  Pipeline(DaemonConfig config, std::unique_ptr<FrameSetSource> source, std::unique_ptr<TrackerStage> tracker,
           PipelineOptions options);
  ~Pipeline();

  bool Start(std::string* error);
  // Stops the source, drains nothing more, joins every thread; closes the
  // recording (flushed) and tells stream clients goodbye.
  void Stop(const std::string& reason = "shutdown");
  // True when the source ended (replay: end of session) and every stage drained.
  bool finished() const { return finished_.load(); }
  void SetPoseCallback(PoseCallback cb) { pose_callback_ = std::move(cb); }

  // Commands (control API).
  nlohmann::json Status() const;
  bool StartRecording(const std::string& name, std::string* error, bool raw_frames = true);
  RecorderStatus StopRecording(const std::string& reason = "stopped by request");
  // Learns the background again: from the next silhouette.background_frames live sets, or from the background
  // files (PipelineOptions::background_loader), which is refused while a recording runs (a replay could not
  // re-read them). False with *error when refused.
  bool RelearnBackground(std::string* error);
  bool background_from_files() const { return static_cast<bool>(options_.background_loader); }
  void ReinitialiseTracker();
  // Applies the parts of a new configuration that can change live
  // (silhouette thresholds, recording options); lists the keys needing a restart.
  nlohmann::json Reload(const DaemonConfig& config);

  int stream_port() const { return stream_.port(); }
  // starting | learning_background | running | stopping | finished
  std::string state() const;
  // A copy: Reload() may change the reloadable parts at any time.
  DaemonConfig config() const;
  uint64_t frame_sets_acquired() const { return acquired_.load(); }
  uint64_t poses_published() const { return published_.load(); }
  uint64_t frame_sets_dropped() const;
  // Accuracy against the simulation's ground truth (mm), {} without ground truth.
  nlohmann::json Accuracy() const;
  // Per-stage cost (ms per frame set): {"copy": {...}, "silhouette": ..., "tracker": ..., "output": ...}.
  nlohmann::json StageCosts() const;
  std::vector<std::string> last_recording_files() const { return recorder_.last_files(); }
  std::string recording_directory() const;

 private:
  struct Work {
    FrameSetPtr set;
    std::vector<cv::Mat> masks;
    TrackerStage::Output track;
    int64_t silhouette_done_ns = 0;
    bool learn = false, learn_first = false, learn_last = false;  // background-learning set
    bool recorded = false;  // the set went into the recording: its pose goes there too
  };
  void AcquisitionLoop();
  void SilhouetteLoop();
  void TrackerLoop();
  void OutputLoop();
  bool PushQueue(BoundedQueue<std::shared_ptr<Work>>* q, std::shared_ptr<Work> w, bool keep = false);
  // Acquisition thread, on a relearn with background files: their learn_n_ sets queued for the silhouette stage
  // as learning sets (a load failure keeps the background in force and is shown in status.silhouette). False when
  // the queue is closed.
  bool QueueFileBackground();
  RecorderOptions MakeRecorderOptions() const;
  nlohmann::json SessionInfo() const;

  // Written after construction only by Reload() (control thread, or SIGHUP on
  // the main thread); its reloadable parts (recording, outputs.pose_*,
  // silhouette) are read and written under config_mutex_, the rest is fixed.
  DaemonConfig config_;
  mutable std::mutex config_mutex_;
  // Under config_mutex_: the silhouette thresholds the silhouette stage uses,
  // and whether reloaded ones wait for the next background relearn.
  SilhouetteConfig silhouette_in_effect_;
  bool silhouette_reload_pending_ = false;
  std::unique_ptr<FrameSetSource> source_;
  std::unique_ptr<TrackerStage> tracker_;
  PipelineOptions options_;
  SilhouetteStage silhouettes_;
  SkeletonInfo skeleton_;
  PoseStreamServer stream_;
  SessionRecorder recorder_;
  PoseCallback pose_callback_;

  BoundedQueue<std::shared_ptr<Work>> q_silhouette_, q_tracker_, q_output_;
  std::thread t_acq_, t_sil_, t_trk_, t_out_;
  std::atomic<bool> stop_{false};
  std::atomic<bool> finished_{false};
  std::atomic<bool> source_ended_{false};
  std::atomic<int> stages_done_{0};
  int64_t start_ns_ = 0;

  // Control requests, picked up by the stage threads.
  std::atomic<bool> relearn_requested_{false};
  std::atomic<bool> reinit_requested_{false};
  std::atomic<int64_t> reset_at_frame_{-1};    // tracker reset before the first set >= this
  std::atomic<bool> recording_first_pending_{false};

  // Statistics.
  std::atomic<uint64_t> acquired_{0}, tracked_{0}, published_{0}, learnt_{0};
  std::atomic<uint64_t> camera_frames_dropped_{0};
  std::atomic<uint64_t> stalls_bridged_{0}, backlog_flushes_{0};  // tracker backlog: slow fits bridged, flushes
  std::atomic<int> cameras_present_{0};
  mutable std::mutex stats_mutex_;
  std::vector<bool> last_present_;
  TrackerStage::Output last_track_;
  uint64_t last_frame_ = 0;
  std::string state_ = "starting";  // starting | learning_background | running | stopping | finished
  uint64_t lost_frames_ = 0, reinit_count_ = 0;
  uint64_t coverage_flagged_ = 0;  // sets whose fit the coverage test flagged
  uint64_t second_starts_ = 0, second_starts_kept_ = 0;  // sets fitted again from the previous pose / kept
  uint64_t roll_flips_ = 0, roll_flips_kept_ = 0;  // sets with a straight limb re-fitted from a roll alternative / kept
  uint64_t rms_jumps_ = 0;         // sets whose fit the residual-jump test flagged
  LatencyStats latency_, gt_error_mm_, cost_copy_, cost_silhouette_, cost_tracker_, cost_output_, rms_px_;
  LatencyStats cost_tracker_wait_;  // time a set waited in the tracker backlog (ms)
  LatencyStats fps_window_;
  std::vector<FrameSetPtr> background_sets_;  // the sets the current background was learnt from
  std::string background_error_;              // the last failed relearn from the background files ("" none)
  int learn_remaining_ = 0;  // acquisition thread: learning sets still to mark
  int learn_n_ = 0;          // acquisition thread: sets of the current learning
};

}  // namespace conetrack::daemon
