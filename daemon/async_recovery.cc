#include "daemon/async_recovery.h"

#include <pthread.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>

namespace conetrack::daemon {
namespace {
// CONETRACK_RECOVERY_TRACE=1: one stderr line per worker step (diagnosis).
bool Trace() {
  static const bool on = std::getenv("CONETRACK_RECOVERY_TRACE") != nullptr;
  return on;
}
}  // namespace

// ---------------------------------------------------------------- engine

TrackerRecoveryEngine::TrackerRecoveryEngine(tracker::BodyModel model, calib::Rig rig,
                                             tracker::TrackerOptions options)
    : model_(std::move(model)), rig_(std::move(rig)), options_(options) {}

TrackerRecoveryEngine::~TrackerRecoveryEngine() = default;

TrackerRecoveryEngine::Pair& TrackerRecoveryEngine::For(uint64_t subset) {
  auto it = trackers_.find(subset);
  if (it != trackers_.end()) return it->second;
  calib::Rig sub;
  sub.world_frame = rig_.world_frame;
  for (std::size_t i = 0; i < rig_.cameras.size() && i < 64; ++i)
    if (subset & (uint64_t{1} << i)) sub.cameras.push_back(rig_.cameras[i]);
  tracker::TrackerOptions rec = options_;
  rec.coverage_recovery = true;
  tracker::TrackerOptions cu = options_;
  cu.coverage_recovery = false;
  cu.auto_reinitialise = false;
  Pair p;
  p.recover = std::make_unique<tracker::Tracker>(model_, sub, rec);
  p.catch_up = std::make_unique<tracker::Tracker>(model_, sub, cu);
  return trackers_.emplace(subset, std::move(p)).first->second;
}

RecoveryStep TrackerRecoveryEngine::Recover(uint64_t subset, const std::vector<cv::Mat>& masks,
                                            const tracker::Pose& start, bool reinitialise) {
  Pair& p = For(subset);
  if (reinitialise)
    p.recover->Reset();  // the next Track() initialises from the silhouettes
  else
    p.recover->SetPose(start);
  const tracker::FrameResult r = p.recover->Track(masks);
  RecoveryStep s;
  // Accepted: a chain re-fit was kept (recovered), or the tracker re-initialised
  // the body and kept it because it explains more; either way status tracking.
  s.ok = r.status == tracker::TrackStatus::kTracking && (r.recovered || r.initialised);
  s.pose = r.pose;
  s.unexplained = r.unexplained_fraction;
  last_ = r.pose;
  need_set_pose_ = true;
  return s;
}

RecoveryStep TrackerRecoveryEngine::CatchUp(uint64_t subset, const std::vector<cv::Mat>& masks) {
  Pair& p = For(subset);
  if (need_set_pose_) {
    p.catch_up->SetPose(last_);
    need_set_pose_ = false;
  }
  const tracker::FrameResult r = p.catch_up->Track(masks);
  RecoveryStep s;
  s.ok = r.status == tracker::TrackStatus::kTracking;
  s.pose = r.pose;
  s.unexplained = r.unexplained_fraction;
  last_ = r.pose;
  return s;
}

// ---------------------------------------------------------------- protocol

AsyncRecovery::AsyncRecovery(std::unique_ptr<RecoveryEngine> engine, Options options)
    : engine_(std::move(engine)), options_(options) {
  if (options_.max_buffered_frames < 1) options_.max_buffered_frames = 1;
  engine_->cancel_flag = &cancel_;
  // The worker never takes a process signal: conetrackd waits for SIGTERM /
  // SIGINT / SIGHUP with sigtimedwait() on its main thread and blocks them
  // only after building the pipeline; a thread created before that with them
  // unblocked would receive SIGTERM and die with the default action (seen:
  // exit 143, no STOPPING=1). The new thread inherits the mask set here.
  sigset_t all, old;
  sigfillset(&all);
  pthread_sigmask(SIG_BLOCK, &all, &old);
  worker_ = std::thread([this] { Loop(); });
  pthread_sigmask(SIG_SETMASK, &old, nullptr);
}

AsyncRecovery::~AsyncRecovery() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
    cancel_ = true;
  }
  cv_.notify_all();
  if (worker_.joinable()) worker_.join();
}

bool AsyncRecovery::running() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return state_ != State::kIdle || engine_busy_;
}

bool AsyncRecovery::Start(uint64_t frame, uint64_t subset, std::vector<cv::Mat> masks,
                          const tracker::Pose& main_pose, double main_unexplained, bool reinitialise) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (stop_ || state_ != State::kIdle || engine_busy_) return false;
    start_ = Frame{frame, subset, std::move(masks), main_unexplained};
    start_pose_ = main_pose;
    reinitialise_ = reinitialise;
    if (reinitialise) ++stats_.reinit_started;
    subset_ = subset;
    buffer_.clear();
    frames_caught_up_ = 0;
    state_ = State::kRecovering;
    start_pending_ = true;
    cancel_ = false;
    ++stats_.started;
    stats_.running = true;
    stats_.buffered = 0;
  }
  cv_.notify_all();
  return true;
}

void AsyncRecovery::AddFrame(uint64_t frame, uint64_t subset, std::vector<cv::Mat> masks, double main_unexplained) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (state_ == State::kIdle) return;
    if (subset != subset_ || static_cast<int>(buffer_.size()) >= options_.max_buffered_frames) {
      AbandonLocked();
    } else {
      buffer_.push_back(Frame{frame, subset, std::move(masks), main_unexplained});
      if (state_ == State::kCaughtUp) state_ = State::kCatchingUp;
      stats_.buffered = static_cast<int>(buffer_.size());
      stats_.max_buffered = std::max(stats_.max_buffered, stats_.buffered);
    }
  }
  cv_.notify_all();
}

std::optional<AsyncRecovery::Handover> AsyncRecovery::TakeHandover(uint64_t last_frame) {
  std::unique_lock<std::mutex> lock(mutex_);
  if (state_ == State::kCatchingUp) {
    const uint64_t gen = generation_;
    cv_.wait_for(lock, std::chrono::duration<double, std::milli>(options_.max_wait_ms), [&] {
      return stop_ || gen != generation_ || state_ != State::kCatchingUp;
    });
  }
  if (state_ != State::kCaughtUp || !buffer_.empty() || caught_up_frame_ != last_frame) return std::nullopt;
  Handover h;
  h.pose = pose_;
  h.start_frame = start_.frame;
  h.caught_up_frame = caught_up_frame_;
  h.frames_caught_up = frames_caught_up_;
  h.unexplained = unexplained_;
  h.main_unexplained = caught_up_main_unexplained_;
  ++stats_.handed_over;
  if (reinitialise_) ++stats_.reinit_handed_over;
  stats_.last_frames_caught_up = frames_caught_up_;
  EndLocked();
  return h;
}

void AsyncRecovery::Cancel() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (state_ == State::kIdle) return;
    AbandonLocked();
  }
  cv_.notify_all();
}

AsyncRecovery::Stats AsyncRecovery::stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  Stats s = stats_;
  s.running = state_ != State::kIdle || engine_busy_;
  s.buffered = static_cast<int>(buffer_.size());
  return s;
}

bool AsyncRecovery::WaitSettled(double timeout_s) const {
  std::unique_lock<std::mutex> lock(mutex_);
  return cv_.wait_for(lock, std::chrono::duration<double>(timeout_s), [&] {
    return !engine_busy_ && (state_ == State::kIdle || (state_ == State::kCaughtUp && buffer_.empty()));
  });
}

void AsyncRecovery::EndLocked() {
  state_ = State::kIdle;
  start_pending_ = false;
  buffer_.clear();
  start_.masks.clear();
  ++generation_;
  stats_.running = engine_busy_;
  stats_.buffered = 0;
}

void AsyncRecovery::AbandonLocked() {
  ++stats_.abandoned;
  cancel_ = true;  // an engine that polls may return early; its step is discarded (generation)
  EndLocked();
}

void AsyncRecovery::AdvanceLocked(const RecoveryStep& step, const Frame& f) {
  pose_ = step.pose;
  unexplained_ = step.unexplained;
  caught_up_frame_ = f.frame;
  caught_up_main_unexplained_ = f.main_unexplained;
  if (buffer_.empty()) SettleLocked();
  cv_.notify_all();
}

void AsyncRecovery::SettleLocked() {
  if (unexplained_ >= 0 && caught_up_main_unexplained_ >= 0 && unexplained_ < caught_up_main_unexplained_) {
    state_ = State::kCaughtUp;
  } else {
    ++stats_.not_better;
    stats_.last_frames_caught_up = frames_caught_up_;
    EndLocked();
  }
}

void AsyncRecovery::Loop() {
  if (options_.nice != 0) {
    // Per-thread nice value on Linux (setpriority on the thread id); failure only means normal priority.
    (void)setpriority(PRIO_PROCESS, static_cast<id_t>(syscall(SYS_gettid)), options_.nice);
  }
  std::unique_lock<std::mutex> lock(mutex_);
  for (;;) {
    cv_.wait(lock, [&] {
      return stop_ || start_pending_ || (state_ == State::kCatchingUp && !buffer_.empty());
    });
    if (stop_) break;
    const uint64_t gen = generation_;
    if (start_pending_) {
      start_pending_ = false;
      Frame f = start_;  // masks shared (cv::Mat reference counts)
      const tracker::Pose start_pose = start_pose_;
      const bool reinit = reinitialise_;
      engine_busy_ = true;
      lock.unlock();
      const auto t0 = std::chrono::steady_clock::now();
      RecoveryStep step = engine_->Recover(f.subset, f.masks, start_pose, reinit);
      const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      f.masks.clear();
      lock.lock();
      engine_busy_ = false;
      if (Trace())
        std::fprintf(stderr, "recovery: frame %llu %s %s in %.0f ms, unexplained %.4f (main %.4f)\n",
                     static_cast<unsigned long long>(f.frame), reinit ? "re-initialisation" : "recovery",
                     step.ok ? "accepted" : "rejected", ms,
                     step.unexplained, f.main_unexplained);
      stats_.last_recover_ms = ms;
      stats_.max_recover_ms = std::max(stats_.max_recover_ms, ms);
      if (gen != generation_ || stop_) {
        stats_.running = state_ != State::kIdle;
        cv_.notify_all();
        continue;
      }
      if (!step.ok) {
        ++stats_.rejected;
        EndLocked();
        cv_.notify_all();
        continue;
      }
      state_ = State::kCatchingUp;
      AdvanceLocked(step, f);
      continue;
    }
    // Catch-up: one buffered frame.
    Frame f = std::move(buffer_.front());
    buffer_.pop_front();
    stats_.buffered = static_cast<int>(buffer_.size());
    engine_busy_ = true;
    catching_up_ = 1;
    lock.unlock();
    RecoveryStep step = engine_->CatchUp(f.subset, f.masks);
    f.masks.clear();
    lock.lock();
    engine_busy_ = false;
    catching_up_ = 0;
    ++stats_.catch_up_frames;
    if (Trace())
      std::fprintf(stderr, "recovery: frame %llu catch-up %s, unexplained %.4f (main %.4f), %zu buffered\n",
                   static_cast<unsigned long long>(f.frame), step.ok ? "ok" : "LOST", step.unexplained,
                   f.main_unexplained, buffer_.size());
    if (gen != generation_ || stop_) {
      stats_.running = state_ != State::kIdle;
      cv_.notify_all();
      continue;
    }
    ++frames_caught_up_;
    if (!step.ok) {
      ++stats_.lost_in_catch_up;
      stats_.last_frames_caught_up = frames_caught_up_;
      EndLocked();
      cv_.notify_all();
      continue;
    }
    AdvanceLocked(step, f);
  }
  engine_busy_ = false;
  cv_.notify_all();
}

}  // namespace conetrack::daemon
