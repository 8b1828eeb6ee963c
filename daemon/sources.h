// The pipeline's frame-set sources.
//
// LiveSource: drivers::Acquisition (camera sources -> rings -> synchroniser)
// for the configured rig. For the simulated rig (every camera `synthetic`,
// or none listed), num_cameras synthetic sources rendered by a
// SimulatedScene, paced at trigger.fps (trigger.realtime) or as fast as the
// pipeline takes them; each set then carries the simulation's ground truth.
// Every set is copied out of the driver pools (so a slow stage or the
// recorder never starves a camera) and numbered 0, 1, 2... in arrival order.
// Trigger time: the pulse's host time from the trigger log when the set was
// grouped by trigger sequence under a software/GPIO trigger, else the arrival
// of its first frame. A rig of video files that do not loop ends (Next:
// kEnd) one second after every file has ended.
//
// ReplaySource: the frame sets of a recorded session (SessionReader), with
// their recorded numbers; paced at the recorded rate times `speed`, or as fast
// as the pipeline goes when speed <= 0.
//
// Thread-safety: Next() from one thread (the acquisition thread); the status
// methods from any thread.
#pragma once

#include <atomic>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "calib/camera.h"
#include "daemon/config.h"
#include "daemon/pipeline.h"
#include "daemon/recording_session.h"
#include "daemon/sim_scene.h"
#include "drivers/acquisition.h"

namespace conetrack::daemon {

// The drivers' configuration of camera i of a rig of real cameras (config.rig.cameras[i]: its driver, id and
// settings; the trigger's rate and mode where the settings do not give them). Throws ConfigError.
drivers::CameraConfig DriverCameraConfig(const DaemonConfig& config, int i);

// Whether every camera is a video file delivered unpaced (settings `paced: false`): offline processing of
// recorded files, which waits for the pipeline instead of dropping sets (the acquisition's wait_for_consumer and
// the pipeline's deterministic queues, set by LiveSource and BuildLivePipeline).
bool IsUnpacedVideoRig(const DaemonConfig& config);

// Whether the rig's cameras name background files (CameraConfig::background; the config allows all or none).
bool HasBackgroundFiles(const DaemonConfig& config);

// The empty scene from the background files: `frames` frame sets numbered 0 .. frames-1, camera i's image in set
// k the k-th frame of its file, which is read again from its start when it is shorter (one image: the same frame
// k times), converted to grey and cropped to the camera's roi as the video driver does. The pipeline learns them
// at start-up and on a relearn instead of the first live sets (BuildLivePipeline sets
// PipelineOptions::background_loader). Throws ConfigError naming the camera and the file: unreadable, no frame, or
// a frame size other than that of the camera's video.
std::vector<FrameSetPtr> LoadBackgroundFiles(const DaemonConfig& config, int frames);

class LiveSource : public FrameSetSource {
 public:
  // scene: the simulated studio (required when config.rig.simulated).
  LiveSource(const DaemonConfig& config, std::shared_ptr<const SimulatedScene> scene);
  ~LiveSource() override;
  bool Start(std::string* error) override;
  void Stop() override;
  Result Next(FrameSet* set, int timeout_ms) override;
  int num_cameras() const override { return static_cast<int>(names_.size()); }
  std::vector<std::string> camera_names() const override { return names_; }
  nlohmann::json CameraStatus() const override;
  std::string Describe() const override;
  // Test hook: camera i's frames are withheld from the pipeline (as if unplugged).
  void SetCameraDisabled(int camera, bool disabled);

 private:
  DaemonConfig config_;
  std::shared_ptr<const SimulatedScene> scene_;
  std::vector<std::string> names_;
  std::unique_ptr<drivers::Acquisition> acquisition_;
  uint64_t next_number_ = 0;
  bool videos_end_ = false;       // every camera a video file that does not loop: the source can end
  int64_t videos_ended_ns_ = 0;   // when all of them were first seen ended (0: not all)
  std::vector<std::atomic<bool>> disabled_;
  mutable std::mutex stats_mutex_;
  int64_t stats_time_ns_ = 0;
  uint64_t cached_drops_ = 0;
};

class ReplaySource : public FrameSetSource {
 public:
  ReplaySource(std::unique_ptr<SessionReader> reader, double speed);
  bool Start(std::string* error) override;
  void Stop() override {}
  Result Next(FrameSet* set, int timeout_ms) override;
  int num_cameras() const override { return static_cast<int>(names_.size()); }
  std::vector<std::string> camera_names() const override { return names_; }
  nlohmann::json CameraStatus() const override;
  std::string Describe() const override;
  SessionReader& reader() { return *reader_; }
  uint64_t sets_read() const { return sets_.load(); }

 private:
  std::unique_ptr<SessionReader> reader_;
  double speed_;
  std::vector<std::string> names_;
  int64_t first_recorded_ns_ = -1, first_replay_ns_ = 0;
  std::atomic<uint64_t> sets_{0};
};

// The replay script of a session (what the live pipeline learnt, tracked, reset).
ReplayScript MakeReplayScript(const SessionReader& reader);

// Builds the simulated studio of a configuration: ring rig, body model, motion
// (builtin or a BVH file: needs tracker/ BVH retargeting). Throws ConfigError.
std::shared_ptr<SimulatedScene> MakeSimulatedScene(const DaemonConfig& config, const tracker::BodyModel& model);
// The body model of a configuration (built-in or file, scaled). Throws ConfigError.
tracker::BodyModel MakeBodyModel(const DaemonConfig& config);
// The rig of a configuration: the simulated ring or the calibration file. Throws ConfigError.
calib::Rig MakeRig(const DaemonConfig& config);

}  // namespace conetrack::daemon

namespace conetrack::daemon {

// A live pipeline built from a configuration (throws ConfigError).
struct LivePipeline {
  std::unique_ptr<Pipeline> pipeline;
  LiveSource* source = nullptr;  // owned by pipeline
  std::shared_ptr<SimulatedScene> scene;  // null for real cameras
};
LivePipeline BuildLivePipeline(const DaemonConfig& config, PipelineOptions options);

// A deterministic replay pipeline of a session. `config`: the configuration
// to replay with (normally the session's own, ConfigFromSession()). Null with
// *error when the session cannot be read.
std::unique_ptr<Pipeline> BuildReplayPipeline(const std::string& session_dir, const DaemonConfig& config,
                                              double speed, bool publish_tcp, ReplaySource** source,
                                              std::string* error);
// The configuration a session was recorded with (session.json: config_yaml).
bool ConfigFromSession(const std::string& session_dir, DaemonConfig* config, std::string* error);

}  // namespace conetrack::daemon
