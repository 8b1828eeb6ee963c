#include "daemon/sources.h"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <thread>

#include <opencv2/videoio.hpp>

#include "calib/rig_io.h"
#include "calib/synthetic_rig.h"
#include "drivers/frame.h"
#include "tracker/bvh.h"
#include "tracker/motion.h"
#include "tracker/retarget.h"

namespace conetrack::daemon {

tracker::BodyModel MakeBodyModel(const DaemonConfig& config) {
  try {
    tracker::BodyModel m = config.body_model.file.empty() ? tracker::BodyModel::DefaultAdult()
                                                          : tracker::BodyModel::Load(config.body_model.file);
    if (config.body_model.height_m > 0) m = m.Scaled(config.body_model.height_m);
    return m;
  } catch (const std::exception& e) {
    throw ConfigError(config.source + ": key 'body_model.file': " + e.what());
  }
}

calib::Rig MakeRig(const DaemonConfig& config) {
  if (config.rig.simulated && config.rig.calibration.empty()) {
    const auto& s = config.rig.simulation;
    const int n = config.rig.cameras.empty() ? s.num_cameras : static_cast<int>(config.rig.cameras.size());
    calib::Rig rig = calib::MakeRingRig(n, 5.0, 2.5, s.width, s.height);
    for (std::size_t i = 0; i < config.rig.cameras.size(); ++i) rig.cameras[i].set_name(config.rig.cameras[i].name);
    return rig;
  }
  calib::Rig rig;
  std::string error;
  if (!calib::TryLoadRig(config.rig.calibration, &rig, &error))
    throw ConfigError(config.source + ": key 'rig.calibration': " + error);
  if (!config.rig.cameras.empty() && rig.cameras.size() != config.rig.cameras.size())
    throw ConfigError(config.source + ": key 'rig.cameras': " + std::to_string(config.rig.cameras.size()) +
                      " cameras listed but the calibration " + config.rig.calibration + " has " +
                      std::to_string(rig.cameras.size()));
  return rig;
}

std::shared_ptr<SimulatedScene> MakeSimulatedScene(const DaemonConfig& config, const tracker::BodyModel& model) {
  const auto& s = config.rig.simulation;
  if (config.silhouette.background_frames > s.empty_frames)
    throw ConfigError(config.source + ": key 'silhouette.background_frames': expected at most " +
                      "rig.simulation.empty_frames (" + std::to_string(s.empty_frames) +
                      ": the simulated studio is empty only that long), got " +
                      std::to_string(config.silhouette.background_frames));
  tracker::Motion motion;
  if (s.motion == "builtin") {
    const int frames = static_cast<int>(tracker::BuiltinMotionCycleSeconds() * config.trigger.fps);
    motion = tracker::BuiltinMotion(model, config.trigger.fps, frames);
  } else {
    // A BVH clip retargeted onto the configured body model (not rescaled to the BVH's subject), so that the
    // simulated person is the model the tracker fits: the clean case of tracker/BENCHMARKS.md.
    if (!std::filesystem::exists(s.motion))
      throw ConfigError(config.source + ": key 'rig.simulation.motion': no such file '" + s.motion +
                        "' (give a BVH file or \"builtin\")");
    try {
      tracker::RetargetOptions ro;
      ro.target_fps = config.trigger.fps;
      ro.scale_model_to_subject = false;
      tracker::RetargetResult r = tracker::RetargetBvh(tracker::LoadBvh(s.motion), model, ro);
      for (const std::string& w : r.report.warnings)
        std::fprintf(stderr, "conetrackd: %s: %s\n", s.motion.c_str(), w.c_str());
      motion = std::move(r.motion);
    } catch (const std::exception& e) {
      throw ConfigError(config.source + ": key 'rig.simulation.motion': " + e.what());
    }
    if (motion.poses.empty())
      throw ConfigError(config.source + ": key 'rig.simulation.motion': " + s.motion + " has no frame to show");
  }
  return std::make_shared<SimulatedScene>(model, MakeRig(config), std::move(motion), s.empty_frames, s.noise_sigma,
                                          s.seed);
}

// ---------------------------------------------------------------------------

drivers::CameraConfig DriverCameraConfig(const DaemonConfig& config, int i) {
  const CameraConfig& cc = config.rig.cameras.at(i);
  nlohmann::json j = {{"name", cc.name}, {"driver", cc.driver}, {"id", cc.id}};
  for (const auto& [k, v] : cc.settings) {
    // The settings are strings (the YAML scalars): numbers and YAML booleans become JSON numbers and booleans
    // for the drivers' parser (a video camera's `paced: false`, `loop: true`).
    std::string lower = v;
    std::transform(lower.begin(), lower.end(), lower.begin(), [](unsigned char ch) { return std::tolower(ch); });
    if (lower == "true" || lower == "yes" || lower == "on" || lower == "false" || lower == "no" || lower == "off") {
      j[k] = lower == "true" || lower == "yes" || lower == "on";
      continue;
    }
    try {
      std::size_t used = 0;
      const double d = std::stod(v, &used);
      if (used == v.size()) {
        j[k] = d;
        continue;
      }
    } catch (const std::exception&) {
    }
    j[k] = v;
  }
  if (!j.contains("frame_rate_hz")) j["frame_rate_hz"] = config.trigger.fps;
  if (!j.contains("trigger"))
    j["trigger"] = config.trigger.mode == "gpio" ? "hardware" : config.trigger.mode == "software" ? "software" : "free-run";
  drivers::CameraConfig c;
  std::string err;
  if (!drivers::ParseCameraConfig(j, config.source + ": rig.cameras[" + std::to_string(i) + "]", &c, &err))
    throw ConfigError(err);
  return c;
}

bool IsUnpacedVideoRig(const DaemonConfig& config) {
  if (config.rig.simulated || config.rig.cameras.empty()) return false;
  for (int i = 0; i < static_cast<int>(config.rig.cameras.size()); ++i) {
    const drivers::CameraConfig c = DriverCameraConfig(config, i);
    if (c.driver != drivers::DriverKind::kVideo || c.paced) return false;
  }
  return true;
}

bool HasBackgroundFiles(const DaemonConfig& config) {
  return !config.rig.cameras.empty() && !config.rig.cameras[0].background.empty();
}

std::vector<FrameSetPtr> LoadBackgroundFiles(const DaemonConfig& config, int frames) {
  const int n = static_cast<int>(config.rig.cameras.size());
  std::vector<std::shared_ptr<FrameSet>> sets(std::max(frames, 0));
  for (int k = 0; k < frames; ++k) {
    sets[k] = std::make_shared<FrameSet>();
    sets[k]->number = k;
    sets[k]->cameras.resize(n);
  }
  for (int i = 0; i < n; ++i) {
    const CameraConfig& cc = config.rig.cameras[i];
    const std::string who = config.source + ": rig.cameras[" + std::to_string(i) + "] (" + cc.name + "): background '" +
                            cc.background + "'";
    if (cc.background.empty()) throw ConfigError(who + ": no background file (every camera needs one, or none)");
    const drivers::RegionOfInterest roi = DriverCameraConfig(config, i).roi;
    // The size the camera's video delivers (before the roi), which the background must have.
    cv::Size video_size;
    {
      cv::VideoCapture video(cc.id);
      cv::Mat first;
      if (!video.isOpened() || !video.read(first) || first.empty())
        throw ConfigError(who + ": cannot read the camera's video '" + cc.id + "' to check the size against");
      video_size = first.size();
    }
    cv::VideoCapture capture(cc.background);
    if (!capture.isOpened()) throw ConfigError(who + ": cannot open it (check the path and the codec)");
    int read = 0;  // frames of the file read so far (the file is cycled when it is shorter than `frames`)
    cv::Mat image;
    for (int k = 0; k < frames; ++k) {
      if (!capture.read(image) || image.empty()) {
        if (read == 0) throw ConfigError(who + ": no readable frame");
        capture.release();
        if (!capture.open(cc.background) || !capture.read(image) || image.empty())
          throw ConfigError(who + ": cannot read it again from the start (it has " + std::to_string(read) +
                            " frames, " + std::to_string(frames) + " background frames asked for)");
      }
      ++read;
      if (image.size() != video_size)
        throw ConfigError(who + ": frames of " + std::to_string(image.cols) + "x" + std::to_string(image.rows) +
                          ", but the camera's video '" + cc.id + "' has " + std::to_string(video_size.width) + "x" +
                          std::to_string(video_size.height));
      const int w = roi.width > 0 ? roi.width : image.cols - roi.x, h = roi.height > 0 ? roi.height : image.rows - roi.y;
      if (roi.x < 0 || roi.y < 0 || w <= 0 || h <= 0 || roi.x + w > image.cols || roi.y + h > image.rows)
        throw ConfigError(who + ": the camera's roi does not fit its " + std::to_string(image.cols) + "x" +
                          std::to_string(image.rows) + " frames");
      CameraFrame& f = sets[k]->cameras[i];
      drivers::DecodedToGrey(image(cv::Rect(roi.x, roi.y, w, h)), f.grey);  // a new buffer, not the decoder's
      f.present = true;
      f.camera_frame_id = static_cast<uint64_t>(k);
      f.trigger = -1;
    }
  }
  return {sets.begin(), sets.end()};
}

LiveSource::LiveSource(const DaemonConfig& config, std::shared_ptr<const SimulatedScene> scene)
    : config_(config), scene_(std::move(scene)) {
  drivers::AcquisitionOptions o;
  const int n = config.rig.simulated ? static_cast<int>(scene_->rig().cameras.size())
                                     : static_cast<int>(config.rig.cameras.size());
  for (int i = 0; i < n; ++i) {
    drivers::CameraConfig c;
    c.name = i < static_cast<int>(config.rig.cameras.size()) ? config.rig.cameras[i].name : "cam" + std::to_string(i);
    if (config.rig.simulated) {
      c.driver = drivers::DriverKind::kSynthetic;
      c.frame_rate_hz = config.trigger.fps;
      c.paced = config.trigger.realtime;
      c.trigger_mode = drivers::TriggerMode::kFreeRun;
    } else {
      c = DriverCameraConfig(config, i);
    }
    names_.push_back(c.name);
    o.cameras.push_back(c);
  }
  if (scene_) {
    auto scene = scene_;
    o.source_options.render = [scene](int camera, int64_t frame_index, cv::Mat& grey) {
      scene->Render(camera, frame_index, grey);
    };
    o.source_options.synthetic_width = scene_->rig().cameras[0].width();
    o.source_options.synthetic_height = scene_->rig().cameras[0].height();
  }
  if (!config.rig.simulated) {
    o.trigger = config.trigger.mode == "gpio" ? drivers::TriggerKind::kGpio
                : config.trigger.mode == "software" ? drivers::TriggerKind::kSoftware
                                                    : drivers::TriggerKind::kNone;
    o.gpio_chip = config.trigger.gpio_chip;
    o.gpio_line = static_cast<unsigned>(config.trigger.gpio_line);
  }
  o.trigger_options.rate_hz = config.trigger.fps;
  o.output_queue_capacity = 4;
  // A rig of video files that do not loop ends when they have all ended (Next returns kEnd).
  videos_end_ = !o.cameras.empty() && std::all_of(o.cameras.begin(), o.cameras.end(), [](const auto& c) {
    return c.driver == drivers::DriverKind::kVideo && !c.loop;
  });
  // A rig of unpaced video files (offline processing) goes at the pipeline's speed instead of dropping sets.
  o.wait_for_consumer = IsUnpacedVideoRig(config);
  disabled_ = std::vector<std::atomic<bool>>(names_.size());
  acquisition_ = std::make_unique<drivers::Acquisition>(o);
}

LiveSource::~LiveSource() { Stop(); }

bool LiveSource::Start(std::string* error) {
  if (!acquisition_->Open(error)) return false;
  return acquisition_->Start(error);
}

void LiveSource::Stop() {
  if (acquisition_) acquisition_->Stop();
}

void LiveSource::SetCameraDisabled(int camera, bool disabled) {
  if (camera >= 0 && camera < static_cast<int>(disabled_.size())) disabled_[camera] = disabled;
}

FrameSetSource::Result LiveSource::Next(FrameSet* out, int timeout_ms) {
  drivers::FrameSet set;
  if (!acquisition_->WaitFrameSet(&set, static_cast<int64_t>(timeout_ms) * 1000000)) {
    if (!videos_end_) return Result::kTimeout;
    // Every camera's file has ended (closed) and nothing came for a second (sets the synchroniser still held
    // are out by then): the end of the recording.
    const drivers::AcquisitionStatistics st = acquisition_->statistics();
    const bool all_closed = std::all_of(st.cameras.begin(), st.cameras.end(), [](const auto& c) {
      return c.state == drivers::ConnectionState::kClosed;
    });
    const int64_t now = drivers::HostNowNs();
    if (!all_closed) {
      videos_ended_ns_ = 0;
    } else if (videos_ended_ns_ == 0) {
      videos_ended_ns_ = now;
    } else if (now - videos_ended_ns_ > 1000000000) {
      return Result::kEnd;
    }
    return Result::kTimeout;
  }
  videos_ended_ns_ = 0;
  out->number = next_number_++;
  out->trigger = set.by_trigger ? set.key : -1;
  out->trigger_time_ns = set.reference_host_ns;
  out->acquired_time_ns = drivers::HostNowNs();
  if (set.by_trigger && acquisition_->trigger() && acquisition_->trigger()->period_ns() > 0) {
    const drivers::TriggerPulse last = acquisition_->trigger()->log()->Last();
    if (last.sequence == set.key) {
      out->trigger_time_ns = last.host_ns;
    } else {
      for (const auto& p : acquisition_->trigger()->log()->Snapshot()) {
        if (p.sequence == set.key) out->trigger_time_ns = p.host_ns;
      }
    }
  }
  out->cameras.assign(set.frames.size(), CameraFrame{});
  int64_t frame_index = -1;
  for (std::size_t i = 0; i < set.frames.size(); ++i) {
    const drivers::FrameRef& f = set.frames[i];
    if (!f || disabled_[i]) continue;
    CameraFrame& c = out->cameras[i];
    const drivers::FrameInfo& info = f.info();
    c.present = true;
    c.status = static_cast<int>(info.status);
    c.camera_frame_id = info.camera_frame_id;
    c.camera_time_ns = info.camera_timestamp_ns;
    c.host_time_ns = info.host_timestamp_ns;
    c.trigger = info.trigger_sequence;
    c.grey = f.grey().clone();
    if (frame_index < 0) frame_index = static_cast<int64_t>(info.camera_frame_id);
  }
  set.frames.clear();  // buffers back to the pools now
  if (scene_ && frame_index >= 0) out->ground_truth = scene_->GroundTruth(frame_index);
  {
    std::lock_guard<std::mutex> lock(stats_mutex_);
    if (out->acquired_time_ns - stats_time_ns_ > 500000000) {
      stats_time_ns_ = out->acquired_time_ns;
      const drivers::AcquisitionStatistics st = acquisition_->statistics();
      uint64_t d = st.sets_dropped_output;
      for (const auto& c : st.cameras) d += c.frames_missing + c.frames_dropped_ring + c.frames_dropped_no_buffer;
      for (const auto& c : st.synchronizer.cameras) d += c.missing + c.late;
      cached_drops_ = d;
    }
    out->camera_frames_dropped = cached_drops_;
  }
  return Result::kFrameSet;
}

nlohmann::json LiveSource::CameraStatus() const {
  nlohmann::json cams = nlohmann::json::array();
  const drivers::AcquisitionStatistics st = acquisition_->statistics();
  for (std::size_t i = 0; i < st.cameras.size(); ++i) {
    const auto& c = st.cameras[i];
    nlohmann::json j = {{"name", c.name},
                        {"state", drivers::ConnectionStateName(c.state)},
                        {"fps", std::round(c.fps * 10) / 10},
                        {"frames", c.frames_received},
                        {"incomplete", c.frames_incomplete},
                        {"missing", c.frames_missing},
                        {"dropped", c.frames_dropped_ring + c.frames_dropped_no_buffer},
                        {"queue_fill", c.queue_fill},
                        {"queue_capacity", c.queue_capacity},
                        {"disconnects", c.disconnects},
                        {"last_error", c.last_error}};
    if (i < st.synchronizer.cameras.size()) {
      j["sync_missing"] = st.synchronizer.cameras[i].missing;
      j["sync_late"] = st.synchronizer.cameras[i].late;
    }
    if (i < disabled_.size() && disabled_[i]) j["state"] = "disabled";
    cams.push_back(j);
  }
  return cams;
}

std::string LiveSource::Describe() const {
  if (config_.rig.simulated)
    return "simulated rig: " + std::to_string(names_.size()) + " cameras " +
           std::to_string(config_.rig.simulation.width) + "x" + std::to_string(config_.rig.simulation.height) + " at " +
           std::to_string(static_cast<int>(config_.trigger.fps)) + " fps" +
           (config_.trigger.realtime ? "" : " (unpaced)") + ", motion " + config_.rig.simulation.motion;
  return std::to_string(names_.size()) + " cameras, trigger " + config_.trigger.mode;
}

// ---------------------------------------------------------------------------

ReplaySource::ReplaySource(std::unique_ptr<SessionReader> reader, double speed)
    : reader_(std::move(reader)), speed_(speed) {
  for (const auto& c : reader_->info().value("cameras", nlohmann::json::array()))
    names_.push_back(c.value("name", "cam"));
}

bool ReplaySource::Start(std::string*) {
  first_replay_ns_ = drivers::HostNowNs();
  return true;
}

FrameSetSource::Result ReplaySource::Next(FrameSet* set, int) {
  FrameSetPtr s;
  if (!reader_->Next(&s)) return Result::kEnd;
  *set = *s;
  if (speed_ > 0) {
    if (first_recorded_ns_ < 0) first_recorded_ns_ = set->trigger_time_ns;
    const int64_t due = first_replay_ns_ + static_cast<int64_t>((set->trigger_time_ns - first_recorded_ns_) / speed_);
    const int64_t now = drivers::HostNowNs();
    if (due > now) std::this_thread::sleep_for(std::chrono::nanoseconds(due - now));
  }
  sets_.fetch_add(1);
  return Result::kFrameSet;
}

nlohmann::json ReplaySource::CameraStatus() const {
  nlohmann::json cams = nlohmann::json::array();
  for (const auto& n : names_) cams.push_back({{"name", n}, {"state", "replay"}});
  return cams;
}

std::string ReplaySource::Describe() const {
  return "replay of session '" + reader_->info().value("name", std::string("?")) + "'" +
         (speed_ > 0 ? " at " + std::to_string(speed_) + "x" : " as fast as possible");
}

ReplayScript MakeReplayScript(const SessionReader& reader) {
  ReplayScript s;
  s.initial_background = reader.background_sets();
  for (const auto& [frame, pose] : reader.poses()) s.tracked.insert(frame);
  for (const auto& e : reader.events()) {
    const std::string ev = e.value("event", "");
    const uint64_t f = e.value("frame", uint64_t{0});
    if (ev == "learn") {
      s.learn.insert(f);
      if (e.value("first", false)) s.learn_first.insert(f);
      if (e.value("last", false)) s.learn_last.insert(f);
    } else if (ev == "tracker_reset") {
      s.resets.insert(f);
    } else if (ev == "recording_drop") {
      s.recording_drops.insert(f);
    } else if (ev == "recovery_wait") {
      s.recovery_waits.insert(f);
    } else if (ev == "recovery_handover" && e.contains("params") && e["params"].is_array()) {
      s.handovers[f] = e["params"].get<std::vector<double>>();
    }
  }
  return s;
}

}  // namespace conetrack::daemon

namespace conetrack::daemon {

LivePipeline BuildLivePipeline(const DaemonConfig& config, PipelineOptions options) {
  LivePipeline lp;
  tracker::BodyModel model = MakeBodyModel(config);
  calib::Rig rig;
  if (config.rig.simulated) {
    lp.scene = MakeSimulatedScene(config, model);
    rig = lp.scene->rig();
  } else {
    rig = MakeRig(config);
  }
  if (HasBackgroundFiles(config) && !options.replay)
    options.background_loader = [config](int frames) { return LoadBackgroundFiles(config, frames); };
  // Unpaced video files (offline processing) are processed at the pipeline's speed: its queues wait instead of
  // dropping, as the acquisition does for them (LiveSource).
  if (IsUnpacedVideoRig(config)) options.deterministic = true;
  auto source = std::make_unique<LiveSource>(config, lp.scene);
  lp.source = source.get();
  auto tracker = std::make_unique<TrackerStage>(model, rig, config.tracker, config.silhouette.roi_margin_px);
  lp.pipeline = std::make_unique<Pipeline>(config, std::move(source), std::move(tracker), std::move(options));
  return lp;
}

bool ConfigFromSession(const std::string& session_dir, DaemonConfig* config, std::string* error) {
  SessionReader r;
  std::ifstream in(session_dir + "/session.json");
  if (!in) {
    *error = session_dir + ": not a session directory (no session.json)";
    return false;
  }
  try {
    nlohmann::json j = nlohmann::json::parse(in);
    const std::string yaml = j.at("config_yaml").get<std::string>();
    *config = ParseConfig(yaml, session_dir + "/session.json:config_yaml");
    // Sessions recorded before tracker.async_recovery existed ran their
    // coverage recoveries inline: replay them so.
    if (yaml.find("async_recovery") == std::string::npos) config->tracker.async_recovery = false;
    // ... and those recorded with async_recovery before tracker.async_reinitialise existed re-initialised
    // in the worker.
    else if (yaml.find("async_reinitialise") == std::string::npos) config->tracker.async_reinitialise = true;
    // Sessions recorded before tracker.reverse_weight existed tracked without the reverse term.
    if (yaml.find("reverse_weight") == std::string::npos) config->tracker.reverse_weight = 0;
    // ... and those recorded before tracker.rematch_px existed froze the matches after 2 updates per set.
    if (yaml.find("rematch_px") == std::string::npos) config->tracker.rematch_px = 0;
    // ... and those recorded before tracker.coverage_hull_l existed had no multi-view lost-limb test.
    if (yaml.find("coverage_hull_l") == std::string::npos) config->tracker.coverage_hull_l = 0;
    // ... and those recorded before tracker.twist_soft_limit existed had no soft limits on the twists.
    if (yaml.find("twist_soft_limit") == std::string::npos) config->tracker.twist_soft_limit = 0;
    // ... and those recorded before tracker.init_small_twist existed kept the initializer's twist branch.
    if (yaml.find("init_small_twist") == std::string::npos) config->tracker.init_small_twist = false;
    // ... and those recorded before tracker.second_start existed fitted once from the prediction.
    if (yaml.find("second_start") == std::string::npos) config->tracker.second_start = 0;
    // ... and those recorded before tracker.roll_flip existed never re-fitted a straight limb from a roll alternative.
    if (yaml.find("roll_flip") == std::string::npos) config->tracker.roll_flip = 0;
    // ... and those recorded before tracker.rest_model_scales existed had the same rest prior on every DOF.
    if (yaml.find("rest_model_scales") == std::string::npos) config->tracker.rest_model_scales = false;
  } catch (const std::exception& e) {
    *error = std::string(e.what());
    return false;
  }
  return true;
}

std::unique_ptr<Pipeline> BuildReplayPipeline(const std::string& session_dir, const DaemonConfig& config,
                                              double speed, bool publish_tcp, ReplaySource** source_out,
                                              std::string* error) {
  auto reader = std::make_unique<SessionReader>();
  if (!reader->Open(session_dir, error)) return nullptr;
  if (!reader->info().value("raw_frames", true)) {
    *error = session_dir + ": this session holds poses only (recorded with raw_frames false); nothing to replay";
    return nullptr;
  }
  auto script = std::make_shared<ReplayScript>(MakeReplayScript(*reader));
  tracker::BodyModel model = MakeBodyModel(config);
  calib::Rig rig = config.rig.simulated ? MakeRig(config) : MakeRig(config);
  auto source = std::make_unique<ReplaySource>(std::move(reader), speed);
  if (source_out) *source_out = source.get();
  auto tracker = std::make_unique<TrackerStage>(model, rig, config.tracker, config.silhouette.roi_margin_px);
  tracker->UseScriptedRecovery();  // the recorded hand-overs, not a worker's timing
  PipelineOptions o;
  o.deterministic = true;
  o.publish_tcp = publish_tcp;
  o.replay = script;
  return std::make_unique<Pipeline>(config, std::move(source), std::move(tracker), o);
}

}  // namespace conetrack::daemon
