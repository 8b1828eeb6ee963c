#include "daemon/pipeline.h"

#include "daemon/backlog_policy.h"
#include "drivers/frame.h"

#include <time.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>

namespace conetrack::daemon {
namespace {

double Ms(int64_t ns) { return ns * 1e-6; }
constexpr auto kPoll = std::chrono::milliseconds(100);

}  // namespace

void LatencyStats::Add(double ms) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (window_.size() < 4096) {
    window_.push_back(ms);
  } else {
    window_[next_] = ms;
    next_ = (next_ + 1) % window_.size();
  }
  ++count_;
  max_ = std::max(max_, ms);
}

double LatencyStats::Percentile(double q) const {
  std::lock_guard<std::mutex> lock(mutex_);
  if (window_.empty()) return 0;
  std::vector<double> v = window_;
  const std::size_t k = std::min(v.size() - 1, static_cast<std::size_t>(q * static_cast<double>(v.size() - 1) + 0.5));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

nlohmann::json LatencyStats::Summary() const {
  double mean = 0;
  uint64_t count;
  double mx;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    for (double v : window_) mean += v;
    if (!window_.empty()) mean /= static_cast<double>(window_.size());
    count = count_;
    mx = max_;
  }
  auto round3 = [](double v) { return std::round(v * 1000.0) / 1000.0; };
  return {{"median", round3(Percentile(0.5))}, {"p99", round3(Percentile(0.99))}, {"mean", round3(mean)},
          {"max", round3(mx)}, {"count", count}};
}

Pipeline::Pipeline(DaemonConfig config, std::unique_ptr<FrameSetSource> source, std::unique_ptr<TrackerStage> tracker,
                   PipelineOptions options)
    : config_(std::move(config)),
      source_(std::move(source)),
      tracker_(std::move(tracker)),
      options_(std::move(options)),
      silhouettes_(source_->num_cameras(), config_.silhouette, config_.pipeline.silhouette_threads),
      q_silhouette_(std::max(config_.pipeline.queue_depth, config_.pipeline.silhouette_backlog)),
      q_tracker_(std::max(config_.pipeline.queue_depth, config_.pipeline.tracker_backlog)),
      q_output_(std::max(config_.pipeline.queue_depth, 8)) {
  skeleton_ = tracker_->Skeleton();
  silhouette_in_effect_ = silhouettes_.config();
}

Pipeline::~Pipeline() { Stop(); }

bool Pipeline::Start(std::string* error) {
  start_ns_ = drivers::HostNowNs();
  if (options_.publish_tcp && config_.outputs.tcp_enabled) {
    PoseStreamServer::Options so;
    so.bind_address = config_.outputs.tcp_bind;
    so.port = config_.outputs.tcp_port;
    so.client_queue = config_.outputs.client_queue;
    if (!stream_.Start(so, error)) return false;
    stream_.SetHello(EncodeHello(skeleton_.part_names, skeleton_.parents, skeleton_.param_names,
                                 source_->num_cameras(), config_.trigger.fps));
  }
  if (options_.replay || options_.background_loader) {
    // The background known before the first set: the session's (replay) or the background files'.
    std::vector<FrameSetPtr> sets;
    if (options_.replay) {
      sets = options_.replay->initial_background;
    } else {
      try {
        sets = options_.background_loader(config_.silhouette.background_frames);
      } catch (const std::exception& e) {
        *error = e.what();
        stream_.Stop();
        return false;
      }
      learnt_.fetch_add(sets.size());
    }
    silhouettes_.BeginLearning();
    for (const auto& s : sets) silhouettes_.AddLearningSet(*s);
    silhouettes_.FinishLearning();
    background_sets_ = std::move(sets);
    state_ = "running";
    if (!options_.replay && !options_.record_at_start.empty() &&
        !StartRecording(options_.record_at_start, error, options_.record_at_start_raw)) {
      *error = "cannot record session '" + options_.record_at_start + "': " + *error;
      stream_.Stop();
      return false;
    }
  } else {
    silhouettes_.BeginLearning();
    learn_n_ = learn_remaining_ = config_.silhouette.background_frames;
    state_ = "learning_background";
  }
  if (!source_->Start(error)) {
    stream_.Stop();
    return false;
  }
  t_out_ = std::thread([this] { OutputLoop(); });
  t_trk_ = std::thread([this] { TrackerLoop(); });
  t_sil_ = std::thread([this] { SilhouetteLoop(); });
  t_acq_ = std::thread([this] { AcquisitionLoop(); });
  return true;
}

void Pipeline::Stop(const std::string& reason) {
  if (!t_acq_.joinable() && !t_out_.joinable()) return;
  {
    std::lock_guard<std::mutex> lock(stats_mutex_);
    state_ = "stopping";
  }
  stop_ = true;
  if (t_acq_.joinable()) t_acq_.join();
  source_->Stop();
  q_silhouette_.Close();
  if (t_sil_.joinable()) t_sil_.join();
  q_tracker_.Close();
  if (t_trk_.joinable()) t_trk_.join();
  q_output_.Close();
  if (t_out_.joinable()) t_out_.join();
  recorder_.Stop("daemon stopped (" + reason + ")");
  stream_.Stop(EncodeBye(reason));
  std::lock_guard<std::mutex> lock(stats_mutex_);
  state_ = "finished";
}

bool Pipeline::PushQueue(BoundedQueue<std::shared_ptr<Work>>* q, std::shared_ptr<Work> w, bool keep) {
  if (options_.deterministic) return q->PushWait(std::move(w));
  q->Push(std::move(w), keep);  // drops the oldest (not kept) when full (counted by the queue)
  return true;
}

void Pipeline::AcquisitionLoop() {
  while (!stop_) {
    // A relearn request: the next background_frames live sets are marked for learning (below), or the background
    // files' sets are queued now, ahead of the next live set (also when no live set comes any more: a video ended).
    if (!options_.replay && relearn_requested_.exchange(false)) {
      {
        std::lock_guard<std::mutex> config_lock(config_mutex_);
        learn_n_ = config_.silhouette.background_frames;
      }
      if (options_.background_loader) {
        if (!QueueFileBackground()) break;
      } else {
        learn_remaining_ = learn_n_;
        std::lock_guard<std::mutex> lock(stats_mutex_);
        state_ = "learning_background";
      }
    }
    auto set = std::make_shared<FrameSet>();
    const int64_t t0 = drivers::HostNowNs();
    const FrameSetSource::Result r = source_->Next(set.get(), 100);
    if (r == FrameSetSource::Result::kEnd) break;
    if (r == FrameSetSource::Result::kTimeout) continue;
    const int64_t t1 = drivers::HostNowNs();
    (void)t0;
    acquired_.fetch_add(1);
    camera_frames_dropped_.store(set->camera_frames_dropped);
    cameras_present_.store(set->num_present());
    {
      std::lock_guard<std::mutex> lock(stats_mutex_);
      last_present_.assign(set->cameras.size(), false);
      for (std::size_t i = 0; i < set->cameras.size(); ++i) last_present_[i] = set->cameras[i].present;
    }
    FrameSetPtr frozen = set;
    auto w = std::make_shared<Work>();
    w->set = frozen;
    if (recorder_.recording()) {
      if (recording_first_pending_.exchange(false)) reset_at_frame_.store(static_cast<int64_t>(frozen->number));
      // A set the writer could not take is still tracked live (and its pose
      // recorded); the event tells a replay that it cannot reproduce the
      // poses from there on (the live tracker saw a set the session lacks).
      if (!recorder_.AddFrameSet(frozen))
        recorder_.AddEvent({{"event", "recording_drop"}, {"frame", frozen->number}});
      w->recorded = true;
    }
    // Background learning: the first background_frames sets after start-up
    // or a relearn request, marked here so that none of them is dropped (the
    // empty scene is only there at the start).
    if (!options_.replay) {
      if (learn_remaining_ > 0) {
        w->learn = true;
        w->learn_first = learn_remaining_ == learn_n_;
        w->learn_last = learn_remaining_ == 1;
        --learn_remaining_;
      }
    }
    cost_copy_.Add(Ms(drivers::HostNowNs() - t1));
    const bool keep = w->learn;
    if (!PushQueue(&q_silhouette_, std::move(w), keep)) break;
  }
  source_ended_ = true;
  q_silhouette_.Close();
}

void Pipeline::SilhouetteLoop() {
  std::shared_ptr<Work> w;
  for (;;) {
    if (!q_silhouette_.Pop(&w, kPoll)) {
      if (q_silhouette_.closed() && q_silhouette_.size() == 0) break;
      continue;
    }
    const FrameSet& set = *w->set;
    const int64_t t0 = drivers::HostNowNs();
    bool learn = false, first = false, last = false;
    if (options_.replay) {
      const auto& s = *options_.replay;
      learn = s.learn.count(set.number) > 0;
      first = s.learn_first.count(set.number) > 0;
      last = s.learn_last.count(set.number) > 0;
      if (!learn && !s.tracked.count(set.number)) continue;  // dropped live: skipped here too
    } else {
      learn = w->learn;
      first = w->learn_first;
      last = w->learn_last;
    }
    if (learn) {
      if (first) {
        // Thresholds reloaded since the last learning take effect now.
        std::unique_lock<std::mutex> config_lock(config_mutex_);
        if (silhouette_reload_pending_) {
          const SilhouetteConfig reloaded = config_.silhouette;
          silhouette_reload_pending_ = false;
          config_lock.unlock();
          silhouettes_.SetConfig(reloaded);
          config_lock.lock();
          silhouette_in_effect_ = silhouettes_.config();  // status: what the stage now uses
        }
        config_lock.unlock();
        silhouettes_.BeginLearning();
      }
      silhouettes_.AddLearningSet(set);
      {
        std::lock_guard<std::mutex> lock(stats_mutex_);
        if (first) background_sets_.clear();
        background_sets_.push_back(w->set);
      }
      learnt_.fetch_add(1);
      if (recorder_.recording())
        recorder_.AddEvent({{"event", "learn"}, {"frame", set.number}, {"first", first}, {"last", last}});
      if (last) {
        silhouettes_.FinishLearning();
        std::lock_guard<std::mutex> lock(stats_mutex_);
        state_ = "running";
      }
      continue;
    }
    if (!silhouettes_.ready()) continue;
    silhouettes_.Segment(set, &w->masks);
    w->silhouette_done_ns = drivers::HostNowNs();
    cost_silhouette_.Add(Ms(w->silhouette_done_ns - t0));
    // The later stages need the set's metadata only: hand on an image-less
    // copy (Mat headers released, no pixel copy), so that the tracker's
    // backlog holds masks only, and the output queue, whose recorded entries
    // are never dropped, holds no images during a stall. (The recorder has
    // its own reference to the full set.)
    {
      auto meta = std::make_shared<FrameSet>(*w->set);
      for (auto& c : meta->cameras) c.grey.release();
      w->set = std::move(meta);
    }
    if (!PushQueue(&q_tracker_, std::move(w))) break;
  }
  q_tracker_.Close();
}

void Pipeline::TrackerLoop() {
  std::shared_ptr<Work> w;
  // CONETRACK_RECOVERY_TRACE=1: the tracker's slow sets on stderr (diagnosis).
  const bool trace = std::getenv("CONETRACK_RECOVERY_TRACE") != nullptr;
  // The backlog bridges stalls, not sustained overload (daemon/backlog_policy.h).
  BacklogPolicy backlog(config_.pipeline.queue_depth, config_.trigger.fps);
  for (;;) {
    if (!options_.deterministic) {
      const int size = q_tracker_.size();
      bool cut_back = false;
      if (backlog.ShouldTrim(size, drivers::HostNowNs(), stop_, &cut_back)) q_tracker_.TrimTo(backlog.depth());
      if (cut_back) {
        backlog_flushes_.fetch_add(1);
        if (trace)
          std::fprintf(stderr, "tracker: backlog cut back from %d sets (drain started at %d)\n", size,
                       backlog.drain_start_size());
      }
    }
    if (!q_tracker_.Pop(&w, kPoll)) {
      if (q_tracker_.closed() && q_tracker_.size() == 0) break;
      continue;
    }
    const uint64_t n = w->set->number;
    bool reset = false;
    if (options_.replay) {
      reset = options_.replay->resets.count(n) > 0;
    } else {
      const int64_t at = reset_at_frame_.load();
      if (at >= 0 && static_cast<int64_t>(n) >= at) {
        reset_at_frame_.store(-1);
        reset = true;
      }
      if (reinit_requested_.exchange(false)) reset = true;
    }
    if (reset) {
      tracker_->Reset();
      if (recorder_.recording()) recorder_.AddEvent({{"event", "tracker_reset"}, {"frame", n}});
      std::lock_guard<std::mutex> lock(stats_mutex_);
      ++reinit_count_;
    }
    const int64_t t0 = drivers::HostNowNs();
    if (options_.replay) {
      const auto h = options_.replay->handovers.find(n);
      if (h != options_.replay->handovers.end()) tracker_->ApplyRecordedHandover(h->second);
      if (options_.replay->recovery_waits.count(n)) tracker_->SkipNextFit();
    }
    if (w->silhouette_done_ns > 0) cost_tracker_wait_.Add(Ms(t0 - w->silhouette_done_ns));
    w->track = tracker_->Track(w->masks, w->set->ground_truth);
    const double track_ms = Ms(drivers::HostNowNs() - t0);
    cost_tracker_.Add(track_ms);
    if (!options_.deterministic &&
        backlog.OnFit(track_ms, w->track.status == TrackStatus::kTracking, q_tracker_.size(), drivers::HostNowNs()))
      stalls_bridged_.fetch_add(1);
    if (trace && track_ms > 100)
      std::fprintf(stderr, "tracker: set %llu took %.0f ms (status %s, backlog %d)\n",
                   static_cast<unsigned long long>(n), track_ms, TrackStatusName(w->track.status), q_tracker_.size());
    tracked_.fetch_add(1);
    w->masks.clear();
    // A recovery's pose applied before this set: a replay must apply the same
    // pose at the same set (the hand-over's timing depends on the machine).
    if (w->track.handed_over && w->recorded && recorder_.recording())
      recorder_.AddEvent({{"event", "recovery_handover"}, {"frame", n}, {"params", w->track.handover_params}});
    if (w->track.waited && w->recorded && recorder_.recording())
      recorder_.AddEvent({{"event", "recovery_wait"}, {"frame", n}});
    if (w->track.coverage_lost || w->track.second_start > 0 || w->track.rms_jump || w->track.roll_flip > 0) {
      std::lock_guard<std::mutex> lock(stats_mutex_);
      if (w->track.coverage_lost) ++coverage_flagged_;
      if (w->track.second_start > 0) ++second_starts_;
      if (w->track.second_start > 1) ++second_starts_kept_;
      if (w->track.rms_jump) ++rms_jumps_;
      if (w->track.roll_flip > 0) ++roll_flips_;
      if (w->track.roll_flip > 1) ++roll_flips_kept_;
    }
    // A recorded set that reached the tracker is kept in the output queue:
    // the tracker's state now depends on it, so a replay must track it too,
    // and the replay tracks exactly the sets whose pose was recorded.
    const bool keep = w->recorded;
    if (!PushQueue(&q_output_, std::move(w), keep)) break;
  }
  q_output_.Close();
}

void Pipeline::OutputLoop() {
  std::shared_ptr<Work> w;
  for (;;) {
    if (!q_output_.Pop(&w, kPoll)) {
      if (q_output_.closed() && q_output_.size() == 0) break;
      continue;
    }
    const int64_t t0 = drivers::HostNowNs();
    const FrameSet& set = *w->set;
    PoseSample s;
    s.frame = set.number;
    s.trigger = set.trigger;
    s.trigger_time_ns = set.trigger_time_ns;
    s.status = w->track.status;
    s.cameras_used = w->track.cameras_used;
    s.cameras_total = static_cast<int>(set.cameras.size());
    s.rms_px = w->track.rms_px;
    s.iterations = w->track.iterations;
    s.params = w->track.params;
    tracker_->PartsAndJoints(s.params, &s.parts, &s.joints_m);
    s.drops.camera_frames = set.camera_frames_dropped;
    s.drops.frame_sets = frame_sets_dropped();
    s.drops.recording = recorder_.status().frame_sets_dropped;
    if (!set.ground_truth.empty() && !s.params.empty()) {
      s.ground_truth_error_mm = JointCentreErrorMm(tracker_->model(), s.params, set.ground_truth);
      if (s.ground_truth_error_mm >= 0 && s.status == TrackStatus::kTracking) gt_error_mm_.Add(s.ground_truth_error_mm);
    }
    s.output_time_ns = drivers::HostNowNs();
    if (stream_.port() > 0) stream_.Publish(EncodePose(s));
    // Only poses of sets acquired during the recording: a set still in the
    // pipeline when the recording started has no frames in it to replay.
    if (w->recorded) recorder_.AddPose(s);
    published_.fetch_add(1);
    const int64_t done = drivers::HostNowNs();
    if (set.trigger_time_ns > 0 && !options_.replay) latency_.Add(Ms(done - set.trigger_time_ns));
    cost_output_.Add(Ms(done - t0));
    if (s.status == TrackStatus::kTracking) rms_px_.Add(s.rms_px);
    fps_window_.Add(Ms(done - start_ns_));
    {
      std::lock_guard<std::mutex> lock(stats_mutex_);
      last_track_ = w->track;
      last_frame_ = s.frame;
      if (s.status == TrackStatus::kLost) ++lost_frames_;
    }
    if (pose_callback_) pose_callback_(s);
  }
  finished_ = true;
}

uint64_t Pipeline::frame_sets_dropped() const {
  return q_silhouette_.dropped() + q_tracker_.dropped() + q_output_.dropped();
}

DaemonConfig Pipeline::config() const {
  std::lock_guard<std::mutex> lock(config_mutex_);
  return config_;
}

RecorderOptions Pipeline::MakeRecorderOptions() const {
  std::lock_guard<std::mutex> lock(config_mutex_);
  RecorderOptions o;
  o.base_directory = config_.RecordingDirectory();
  o.chunk_frames = config_.recording.chunk_frames;
  o.fsync = config_.recording.fsync;
  o.min_free_mb = config_.recording.min_free_mb;
  o.queue_depth = config_.recording.queue_depth;
  o.pose_tsv = config_.outputs.pose_tsv;
  o.pose_bvh = config_.outputs.pose_bvh;
  o.pose_directory = config_.outputs.pose_directory;
  return o;
}

std::string Pipeline::recording_directory() const {
  std::lock_guard<std::mutex> lock(config_mutex_);
  return config_.RecordingDirectory();
}

nlohmann::json Pipeline::SessionInfo() const {
  nlohmann::json cams = nlohmann::json::array();
  const auto names = source_->camera_names();
  for (std::size_t i = 0; i < names.size(); ++i) {
    nlohmann::json c = {{"index", i}, {"name", names[i]}};
    if (i < tracker_->rig().cameras.size()) {
      c["width"] = tracker_->rig().cameras[i].width();
      c["height"] = tracker_->rig().cameras[i].height();
    }
    cams.push_back(c);
  }
  return {{"cameras", cams},
          {"fps", config_.trigger.fps},
          {"source", source_->Describe()},
          {"config_source", config_.source},
          {"config_yaml", ConfigToYaml(config_)},
          {"body_model", tracker_->model().name()},
          {"params", skeleton_.param_names},
          {"parts", skeleton_.part_names}};
}

bool Pipeline::StartRecording(const std::string& name, std::string* error, bool raw_frames) {
  if (options_.replay) {
    *error = "cannot record while replaying";
    return false;
  }
  std::vector<FrameSetPtr> bg;
  {
    std::lock_guard<std::mutex> lock(stats_mutex_);
    if (state_ == "learning_background") {
      *error = "the background is being learnt; start the recording when status.state is \"running\"";
      return false;
    }
    bg = background_sets_;
  }
  RecorderOptions ro = MakeRecorderOptions();
  ro.raw_frames = raw_frames;
  // Armed BEFORE the recorder starts: the acquisition thread records a set as
  // soon as recorder_.recording() is true, and the first recorded set must
  // carry the tracker reset (a replay starts from a fresh tracker). Armed
  // after Start(), a set acquired in between was recorded without the reset
  // and its live pose differed from the replay's (a rare flake of
  // integration_daemon_recording_test on a loaded machine).
  // Only a session with raw frames can be replayed, so only it needs the
  // reset: a poses-only session (the demo's `--frames N` run) keeps the track
  // (a reset there cost a second ~1.2 s initialisation right after start-up).
  recording_first_pending_ = raw_frames;
  if (!recorder_.Start(name, ro, SessionInfo(), skeleton_, config_.trigger.fps, bg, error)) {
    recording_first_pending_ = false;
    return false;
  }
  return true;
}

RecorderStatus Pipeline::StopRecording(const std::string& reason) { return recorder_.Stop(reason); }

bool Pipeline::RelearnBackground(std::string* error) {
  if (options_.replay) {
    *error = "cannot relearn the background while replaying (the session's own background is used)";
    return false;
  }
  if (options_.background_loader && recorder_.recording()) {
    *error = "the background comes from the background files, which a replay of the running recording could not "
             "read again: stop the recording first";
    return false;
  }
  relearn_requested_ = true;
  return true;
}

bool Pipeline::QueueFileBackground() {
  std::vector<FrameSetPtr> sets;
  try {
    sets = options_.background_loader(learn_n_);
  } catch (const std::exception& e) {
    // The background in force stays (the files may be back for the next relearn).
    std::fprintf(stderr, "conetrackd: background relearn failed, keeping the current background: %s\n", e.what());
    std::lock_guard<std::mutex> lock(stats_mutex_);
    background_error_ = e.what();
    return true;
  }
  {
    std::lock_guard<std::mutex> lock(stats_mutex_);
    background_error_.clear();
    if (!sets.empty()) state_ = "learning_background";
  }
  for (std::size_t k = 0; k < sets.size(); ++k) {
    auto w = std::make_shared<Work>();
    w->set = sets[k];
    w->learn = true;
    w->learn_first = k == 0;
    w->learn_last = k + 1 == sets.size();
    if (!PushQueue(&q_silhouette_, std::move(w), true)) return false;
  }
  return true;
}

void Pipeline::ReinitialiseTracker() { reinit_requested_ = true; }

nlohmann::json Pipeline::Reload(const DaemonConfig& c) {
  std::lock_guard<std::mutex> lock(config_mutex_);
  nlohmann::json restart = nlohmann::json::array();
  auto differs = [](auto a, auto b) { return !(a == b); };
  if (differs(c.rig.simulation.num_cameras, config_.rig.simulation.num_cameras) ||
      differs(c.rig.calibration, config_.rig.calibration) || c.rig.cameras.size() != config_.rig.cameras.size() ||
      differs(c.rig.simulation.width, config_.rig.simulation.width) ||
      differs(c.rig.simulation.height, config_.rig.simulation.height) ||
      differs(c.rig.simulation.motion, config_.rig.simulation.motion))
    restart.push_back("rig");
  if (differs(c.trigger.fps, config_.trigger.fps) || differs(c.trigger.mode, config_.trigger.mode)) restart.push_back("trigger");
  if (differs(c.outputs.tcp_port, config_.outputs.tcp_port) || differs(c.outputs.tcp_bind, config_.outputs.tcp_bind))
    restart.push_back("outputs.tcp");
  if (differs(c.outputs.control_socket, config_.outputs.control_socket)) restart.push_back("outputs.control");
  if (differs(c.body_model.file, config_.body_model.file) || differs(c.body_model.height_m, config_.body_model.height_m))
    restart.push_back("body_model");
  if (differs(c.tracker.max_iterations, config_.tracker.max_iterations) ||
      differs(c.tracker.sliding_term, config_.tracker.sliding_term) ||
      differs(c.tracker.lost_rms_px, config_.tracker.lost_rms_px) ||
      differs(c.tracker.coverage_lost_fraction, config_.tracker.coverage_lost_fraction) ||
      differs(c.tracker.reverse_weight, config_.tracker.reverse_weight) ||
      differs(c.tracker.rematch_px, config_.tracker.rematch_px) ||
      differs(c.tracker.coverage_hull_l, config_.tracker.coverage_hull_l) ||
      differs(c.tracker.twist_soft_limit, config_.tracker.twist_soft_limit) ||
      differs(c.tracker.init_small_twist, config_.tracker.init_small_twist) ||
      differs(c.tracker.rest_model_scales, config_.tracker.rest_model_scales) ||
      differs(c.tracker.coverage_recovery, config_.tracker.coverage_recovery) ||
      differs(c.tracker.rms_jump_recovery, config_.tracker.rms_jump_recovery) ||
      differs(c.tracker.second_start, config_.tracker.second_start) ||
      differs(c.tracker.roll_flip, config_.tracker.roll_flip) ||
      differs(c.tracker.async_recovery, config_.tracker.async_recovery) ||
      differs(c.tracker.async_reinitialise, config_.tracker.async_reinitialise) ||
      differs(c.tracker.recovery_buffer, config_.tracker.recovery_buffer))
    restart.push_back("tracker");
  if (differs(c.pipeline.tracker_backlog, config_.pipeline.tracker_backlog) ||
      differs(c.pipeline.silhouette_backlog, config_.pipeline.silhouette_backlog) ||
      differs(c.pipeline.queue_depth, config_.pipeline.queue_depth))
    restart.push_back("pipeline");
  if (differs(c.silhouette.method, config_.silhouette.method)) restart.push_back("silhouette.method");
  // Applied now: recording options and pose files (next recording), silhouette thresholds (next relearn).
  config_.recording = c.recording;
  config_.outputs.pose_tsv = c.outputs.pose_tsv;
  config_.outputs.pose_bvh = c.outputs.pose_bvh;
  config_.outputs.pose_directory = c.outputs.pose_directory;
  const std::string method = config_.silhouette.method;
  config_.silhouette = c.silhouette;
  config_.silhouette.method = method;
  silhouette_reload_pending_ = !(config_.silhouette == silhouette_in_effect_);
  return {{"applied", {"recording", "outputs.pose_files",
                       "silhouette (thresholds and background_frames: from the next relearn; status.silhouette)"}},
          {"needs_restart", restart}};
}

nlohmann::json Pipeline::Accuracy() const {
  if (gt_error_mm_.Summary()["count"].get<uint64_t>() == 0) return nlohmann::json::object();
  nlohmann::json j = gt_error_mm_.Summary();
  j["metric"] = "mean joint-centre error vs simulation ground truth, mm, frames with status tracking";
  return j;
}

nlohmann::json Pipeline::StageCosts() const {
  return {{"acquisition_tap", cost_copy_.Summary()},
          {"silhouette", cost_silhouette_.Summary()},
          {"tracker_wait", cost_tracker_wait_.Summary()},
          {"tracker", cost_tracker_.Summary()},
          {"output", cost_output_.Summary()}};
}

std::string Pipeline::state() const {
  std::lock_guard<std::mutex> lock(stats_mutex_);
  return state_;
}

nlohmann::json Pipeline::Status() const {
  nlohmann::json j;
  const double up = (drivers::HostNowNs() - start_ns_) * 1e-9;
  std::vector<bool> present;
  TrackerStage::Output last;
  uint64_t last_frame, lost, reinit, flagged, second, second_kept, jumps, flips, flips_kept;
  std::string state;
  {
    std::lock_guard<std::mutex> lock(stats_mutex_);
    present = last_present_;
    last = last_track_;
    last_frame = last_frame_;
    lost = lost_frames_;
    reinit = reinit_count_;
    flagged = coverage_flagged_;
    second = second_starts_;
    second_kept = second_starts_kept_;
    jumps = rms_jumps_;
    flips = roll_flips_;
    flips_kept = roll_flips_kept_;
    state = state_;
  }
  j["state"] = state;
  j["uptime_s"] = std::round(up * 10) / 10;
  j["config"] = config_.source;
  j["source"] = source_->Describe();
  nlohmann::json cams = source_->CameraStatus();
  std::vector<std::string> missing;
  for (std::size_t i = 0; i < cams.size(); ++i) {
    const bool p = i < present.size() ? static_cast<bool>(present[i]) : false;
    cams[i]["in_last_set"] = p;
    if (!p && !present.empty()) missing.push_back(cams[i].value("name", "cam" + std::to_string(i)));
  }
  j["cameras"] = cams;
  j["degraded"] = !missing.empty();
  j["missing_cameras"] = missing;
  j["frame_sets"] = {{"acquired", acquired_.load()}, {"learnt_background", learnt_.load()},
                     {"tracked", tracked_.load()}, {"published", published_.load()},
                     {"dropped_overload", frame_sets_dropped()}, {"last_frame", last_frame}};
  j["drops"] = {{"camera_frames", camera_frames_dropped_.load()}, {"frame_sets", frame_sets_dropped()},
                {"recording", recorder_.status().frame_sets_dropped}};
  j["fps"] = {{"acquired", up > 0 ? std::round(acquired_.load() / up * 10) / 10 : 0},
              {"published", up > 0 ? std::round(published_.load() / up * 10) / 10 : 0}};
  j["queues"] = {
      {"silhouette", {{"fill", q_silhouette_.size()}, {"capacity", q_silhouette_.capacity()}, {"dropped", q_silhouette_.dropped()}}},
      {"tracker", {{"fill", q_tracker_.size()}, {"capacity", q_tracker_.capacity()}, {"dropped", q_tracker_.dropped()}}},
      {"output", {{"fill", q_output_.size()}, {"capacity", q_output_.capacity()}, {"dropped", q_output_.dropped()}}}};
  j["latency_ms"] = latency_.Summary();
  j["latency_ms"]["what"] = "trigger (or first frame arrival) to pose published on the socket";
  j["stage_ms"] = StageCosts();
  j["tracker"] = {{"status", TrackStatusName(last.status)}, {"rms_px", last.rms_px}, {"iterations", last.iterations},
                  {"cameras_used", last.cameras_used}, {"rms_px_recent", rms_px_.Summary()},
                  {"lost_frames", lost}, {"resets", reinit}, {"coverage_flagged", flagged},
                  {"second_starts", second}, {"second_starts_kept", second_kept}, {"rms_jumps", jumps},
                  {"roll_flips", flips}, {"roll_flips_kept", flips_kept}};
  j["recovery"] = tracker_->RecoveryStatus();
  j["backlog"] = {{"depth", q_tracker_.size()}, {"max_depth", q_tracker_.max_size()},
                  {"capacity", q_tracker_.capacity()}, {"dropped", q_tracker_.dropped()},
                  {"wait_ms", cost_tracker_wait_.Summary()},
                  {"stalls_bridged", stalls_bridged_.load()}, {"flushes", backlog_flushes_.load()},
                  {"silhouette", {{"depth", q_silhouette_.size()}, {"max_depth", q_silhouette_.max_size()},
                                  {"capacity", q_silhouette_.capacity()}, {"dropped", q_silhouette_.dropped()}}}};
  j["accuracy"] = Accuracy();
  const RecorderStatus r = recorder_.status();
  j["recording"] = {{"state", r.state}, {"message", r.message}, {"name", r.name}, {"directory", r.directory},
                    {"frame_sets_written", r.frame_sets_written}, {"poses_written", r.poses_written},
                    {"frame_sets_dropped", r.frame_sets_dropped}, {"bytes_written", r.bytes_written},
                    {"chunks", r.chunks}, {"seconds", std::round(r.seconds * 10) / 10}};
  std::string rec_dir;
  double min_free_mb = 0;
  {
    std::lock_guard<std::mutex> lock(config_mutex_);
    rec_dir = config_.RecordingDirectory();
    min_free_mb = config_.recording.min_free_mb;
    const SilhouetteConfig& e = silhouette_in_effect_;
    j["silhouette"] = {{"method", e.method},
                       {"background_frames", e.background_frames},
                       {"threshold_sigma", e.threshold_sigma},
                       {"min_sigma", e.min_sigma},
                       {"shadow_tolerance", e.shadow_tolerance},
                       {"open_px", e.open_px},
                       {"close_px", e.close_px},
                       {"reload_pending", silhouette_reload_pending_},
                       {"background_source", options_.background_loader ? "files" : "live"}};
  }
  {
    std::lock_guard<std::mutex> lock(stats_mutex_);
    if (!background_error_.empty()) j["silhouette"]["background_error"] = background_error_;
  }
  double free_mb = FreeSpaceMb(rec_dir);
  if (free_mb < 0) free_mb = FreeSpaceMb(".");
  j["disk"] = {{"recording_directory", rec_dir}, {"free_mb", std::round(free_mb)},
               {"min_free_mb", min_free_mb}};
  const auto st = stream_.GetStats();
  nlohmann::json clients = nlohmann::json::array();
  for (const auto& c : st.clients)
    clients.push_back({{"peer", c.peer}, {"sent", c.sent}, {"dropped", c.dropped}, {"queued", c.queued}});
  j["stream"] = {{"bind", config_.outputs.tcp_bind}, {"port", st.port}, {"clients", clients},
                 {"published", st.published}, {"dropped_total", st.dropped_total}};
  return j;
}

}  // namespace conetrack::daemon
