// AsyncRecovery: the tracker's silhouette-coverage recovery run off the
// tracking thread, with catch-up over the frames tracked meanwhile.
//
// Purpose: tracker::Tracker's coverage recovery (Initializer::Recover: re-fit
// the least supported limb chains, else re-initialise the body) costs
// 0.05-1.5 s on the frame it runs on; inline, it stalls the tracking thread
// and the live pipeline drops the sets that arrive meanwhile. Here the main
// tracker runs with coverage_recovery off (it still measures coverage and
// flags the frame: FrameResult::coverage_lost) and keeps tracking every set;
// a flagged frame is handed (masks + the main tracker's fitted pose) to a
// worker thread that owns its own trackers:
//
//   Start(frame S)      worker: SetPose(main pose of S) + Track(S) with
//                       coverage_recovery on  -> accepted? (recovered or a
//                       kept re-initialisation, status tracking)
//   AddFrame(S+1..K)    the main tracker's frames meanwhile, buffered (at most
//                       Options::max_buffered_frames, else the recovery is
//                       abandoned and counted)
//   catch-up            worker: a second tracker (recovery and re-init off)
//                       SetPose(recovered pose) + Track(S+1..K), ~7 ms each,
//                       until the buffer is empty (caught up to the main
//                       tracker's newest frame K)
//   better?             at the caught-up frame K the worker's unexplained
//                       foreground fraction u_w(K) must be below the main
//                       tracker's u_m(K) (same coverage measure, same masks);
//                       else the recovery is discarded ("not better")
//   TakeHandover(K)     the tracker thread, before it tracks K+1, takes the
//                       caught-up pose (Tracker::SetPose); the recovery ends.
//
// A frame added after the worker caught up simply continues the catch-up, so
// the hand-over pose always belongs to the main tracker's last frame. A catch-
// up frame the catch-up tracker loses (RMS / jump / too few points), a change
// of the camera subset, or Cancel() (tracker reset, main re-initialisation)
// ends the recovery without a hand-over.
//
// The engine (what runs on the worker) is an interface so that the unit test
// can drive the protocol with a scripted engine; TrackerRecoveryEngine is the
// real one (public tracker API only: tracker/tracker.h).
//
// Units: poses in the tracker's parameters (m, rad); unexplained fractions in
// [0, 1]; frame ids are the caller's (any increasing numbers).
// Thread-safety: Start/AddFrame/TakeHandover/Cancel/running from ONE thread
// (the tracker stage's); stats() from any thread; the engine is called on the
// worker thread only. The destructor stops and joins the worker: a running
// engine call cannot be interrupted (the tracker has no cancel), so it waits
// for it (at most one recovery, ~1.5 s); engines may poll cancelled().
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>
#include <vector>

#include <opencv2/core.hpp>

#include "calib/camera.h"
#include "tracker/body_model.h"
#include "tracker/kinematics.h"
#include "tracker/tracker.h"

namespace conetrack::daemon {

// The result of one engine step.
struct RecoveryStep {
  bool ok = false;          // Recover: accepted; CatchUp: tracked (not lost)
  tracker::Pose pose;       // the worker's pose after this frame
  double unexplained = -1;  // unexplained foreground fraction at pose (FrameResult::unexplained_fraction)
};

// Runs on the worker thread only. `subset`: bitmask of the rig cameras whose
// masks are given (rig order), so an engine can keep one tracker per subset.
class RecoveryEngine {
 public:
  virtual ~RecoveryEngine() = default;
  // The recovery proper, on the flagged frame, from the main tracker's fitted pose; with reinitialise (the
  // main tracker lost the track), a full initialisation from the silhouettes instead.
  virtual RecoveryStep Recover(uint64_t subset, const std::vector<cv::Mat>& masks, const tracker::Pose& start,
                               bool reinitialise) = 0;
  // Catch-up: the next buffered frame, from the pose of the previous step.
  virtual RecoveryStep CatchUp(uint64_t subset, const std::vector<cv::Mat>& masks) = 0;
  // Set (by AsyncRecovery) while a recovery is cancelled or the worker stops; engines may poll it.
  std::atomic<bool>* cancel_flag = nullptr;
  bool cancelled() const { return cancel_flag && cancel_flag->load(); }
};

// The real engine: per camera subset, a recovering tracker (the main
// tracker's options with coverage_recovery on, auto_reinitialise as given) and
// a catch-up tracker (coverage_recovery and auto_reinitialise off: a loss in
// catch-up ends the recovery instead of stalling it with an initialisation).
class TrackerRecoveryEngine : public RecoveryEngine {
 public:
  // options: the main tracker's; rig: the full rig (subsets are cut from it).
  TrackerRecoveryEngine(tracker::BodyModel model, calib::Rig rig, tracker::TrackerOptions options);
  ~TrackerRecoveryEngine() override;
  RecoveryStep Recover(uint64_t subset, const std::vector<cv::Mat>& masks, const tracker::Pose& start,
                       bool reinitialise) override;
  RecoveryStep CatchUp(uint64_t subset, const std::vector<cv::Mat>& masks) override;

 private:
  struct Pair {
    std::unique_ptr<tracker::Tracker> recover, catch_up;
  };
  Pair& For(uint64_t subset);
  tracker::BodyModel model_;
  calib::Rig rig_;
  tracker::TrackerOptions options_;
  std::map<uint64_t, Pair> trackers_;
  tracker::Pose last_;
  bool need_set_pose_ = false;
};

class AsyncRecovery {
 public:
  struct Options {
    // Frames tracked by the main tracker while a recovery runs that are kept
    // for the catch-up; one more abandons the recovery. A frame holds one
    // CV_8UC1 mask per camera (6 x 800x600: 2.9 MB), shared with nothing else.
    int max_buffered_frames = 60;
    // nice increment of the worker thread (Linux, per thread); 0: as the pipeline's threads.
    int nice = 0;
    double max_wait_ms = 250;  // see TakeHandover
  };
  struct Handover {
    tracker::Pose pose;          // the worker's pose at caught_up_frame
    uint64_t start_frame = 0;    // the flagged frame the recovery ran on
    uint64_t caught_up_frame = 0;
    int frames_caught_up = 0;    // frames re-tracked after start_frame
    double unexplained = -1;     // worker's at caught_up_frame
    double main_unexplained = -1;  // main tracker's at caught_up_frame
  };
  struct Stats {
    uint64_t started = 0;
    uint64_t reinit_started = 0;    // of which: full re-initialisations after a loss
    uint64_t reinit_handed_over = 0;
    uint64_t handed_over = 0;     // accepted, caught up, better: the main tracker took the pose
    uint64_t rejected = 0;        // the tracker's recovery found nothing better on the flagged frame
    uint64_t not_better = 0;      // caught up, but not better than the main tracker there
    uint64_t lost_in_catch_up = 0;
    uint64_t abandoned = 0;       // buffer full, camera subset changed, or cancelled
    uint64_t catch_up_frames = 0; // frames re-tracked by the worker (all recoveries)
    int buffered = 0;             // frames waiting for the catch-up now
    int max_buffered = 0;         // most frames buffered at once
    bool running = false;
    double last_recover_ms = 0;   // duration of the last engine Recover call
    double max_recover_ms = 0;
    int last_frames_caught_up = 0;
  };

  AsyncRecovery(std::unique_ptr<RecoveryEngine> engine, Options options);
  ~AsyncRecovery();
  AsyncRecovery(const AsyncRecovery&) = delete;
  AsyncRecovery& operator=(const AsyncRecovery&) = delete;

  // True from Start() until the recovery ends (hand-over taken, discarded,
  // abandoned, cancelled and the engine call returned).
  bool running() const;
  // Starts a recovery on frame `frame` (masks are shared, not copied: the
  // caller must not write into them). False when one is running.
  // reinitialise: the main tracker lost the track (status lost): the worker
  // initialises from the silhouettes instead of recovering from main_pose;
  // pass main_unexplained 1 for frames the main tracker has lost (any tracked
  // pose of the worker is better there).
  bool Start(uint64_t frame, uint64_t subset, std::vector<cv::Mat> masks, const tracker::Pose& main_pose,
             double main_unexplained, bool reinitialise = false);
  // A frame the main tracker tracked while the recovery runs (no-op when none
  // runs). Abandons the recovery when the buffer is full or the subset differs.
  void AddFrame(uint64_t frame, uint64_t subset, std::vector<cv::Mat> masks, double main_unexplained);
  // The caught-up, better pose when the worker has re-tracked every frame up
  // to and including last_frame (the main tracker's newest); ends the recovery.
  // When the recovery was accepted and the worker is catching up, waits for
  // it to finish (at most Options::max_wait_ms per call; ~7 ms per buffered
  // frame): the main tracker and the worker track at the same speed on the
  // same cores, so while the main tracker drains a backlog without pause a
  // worker running beside it would never catch up (seen: 123 catch-up frames
  // and no hand-over). Waiting costs no throughput (the waiting thread
  // leaves its core to the worker) and the frames after it start from the
  // recovered pose; the expensive part, the recovery itself, runs while the
  // main tracker goes on.
  std::optional<Handover> TakeHandover(uint64_t last_frame);
  // Ends the running recovery without hand-over (its engine call finishes in the background).
  void Cancel();
  Stats stats() const;
  // Tests: waits until the worker is idle, or caught up with nothing buffered
  // (a hand-over is then ready or the recovery ended). False on timeout.
  bool WaitSettled(double timeout_s) const;

 private:
  enum class State { kIdle, kRecovering, kCatchingUp, kCaughtUp };
  struct Frame {
    uint64_t frame = 0;
    uint64_t subset = 0;
    std::vector<cv::Mat> masks;
    double main_unexplained = -1;
  };
  void Loop();
  void EndLocked();  // back to idle: buffer cleared
  void AbandonLocked();
  // After a step with an empty buffer: better -> kCaughtUp, else end (not better).
  // The worker's pose is now that of frame f (recovered or caught up): keep it, settle when the buffer is empty.
  void AdvanceLocked(const RecoveryStep& step, const Frame& f);
  void SettleLocked();

  std::unique_ptr<RecoveryEngine> engine_;
  Options options_;
  mutable std::mutex mutex_;
  mutable std::condition_variable cv_;
  int catching_up_ = 0;       // 1 while the engine runs a catch-up step
  State state_ = State::kIdle;
  bool engine_busy_ = false;  // an engine call is running (state may already be idle: cancelled)
  bool start_pending_ = false;
  bool stop_ = false;
  uint64_t generation_ = 0;   // incremented by every end; a step of an older generation is discarded
  std::atomic<bool> cancel_{false};
  Frame start_;
  tracker::Pose start_pose_;
  bool reinitialise_ = false;
  std::deque<Frame> buffer_;
  uint64_t subset_ = 0;
  // Worker's result so far.
  tracker::Pose pose_;
  double unexplained_ = -1;
  uint64_t caught_up_frame_ = 0;
  double caught_up_main_unexplained_ = -1;
  int frames_caught_up_ = 0;
  Stats stats_;
  std::thread worker_;
};

}  // namespace conetrack::daemon
