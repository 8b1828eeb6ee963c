// AsyncRecovery's protocol, driven by a scripted engine (no tracker, no
// timing): the recovery blocks on a gate the test opens, so "the recovery
// finishes after N frames" is exact. Pose x (root_translation_m.x) counts:
// the recovery returns 100, each catch-up frame adds 1, so a hand-over after
// N buffered frames must carry 100 + N.
#include "daemon/async_recovery.h"

#include <gtest/gtest.h>

#include <chrono>
#include <condition_variable>
#include <mutex>

namespace conetrack::daemon {
namespace {

struct Script {
  std::mutex mutex;
  std::condition_variable cv;
  bool gate_open = false;
  bool in_recover = false;
  bool saw_cancel = false;
  bool gave_up = false;  // safety only: the gate never opened nor was the recovery cancelled in 60 s
  int recover_calls = 0, catch_up_calls = 0;
  bool recover_ok = true;
  double recover_unexplained = 0.01;
  double catch_up_unexplained = 0.01;
  int lose_at_catch_up = -1;  // this catch-up call (1-based) reports a loss
  uint64_t last_subset = 0;
  bool reinitialise = false;
  void Open() {
    std::lock_guard<std::mutex> lock(mutex);
    gate_open = true;
    cv.notify_all();
  }
};

tracker::Pose PoseX(double x) {
  tracker::Pose p;
  p.root_translation_m.x() = x;
  return p;
}

class ScriptedEngine : public RecoveryEngine {
 public:
  explicit ScriptedEngine(Script* s) : s_(s) {}
  RecoveryStep Recover(uint64_t subset, const std::vector<cv::Mat>& masks, const tracker::Pose& start,
                       bool reinitialise) override {
    std::unique_lock<std::mutex> lock(s_->mutex);
    ++s_->recover_calls;
    s_->reinitialise = reinitialise;
    s_->in_recover = true;
    s_->last_subset = subset;
    s_->cv.notify_all();
    const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(60);
    while (!s_->gate_open && !cancelled()) {
      if (s_->cv.wait_until(lock, std::min(give_up, std::chrono::steady_clock::now() + std::chrono::milliseconds(5))) ==
              std::cv_status::timeout &&
          std::chrono::steady_clock::now() >= give_up) {
        s_->gave_up = true;
        break;
      }
    }
    s_->saw_cancel = cancelled();
    s_->in_recover = false;
    EXPECT_EQ(masks.size(), 2u);
    EXPECT_DOUBLE_EQ(start.root_translation_m.x(), 7.0) << "the worker starts from the main tracker's pose";
    x_ = 100;
    return {s_->recover_ok, PoseX(x_), s_->recover_unexplained};
  }
  RecoveryStep CatchUp(uint64_t subset, const std::vector<cv::Mat>&) override {
    std::lock_guard<std::mutex> lock(s_->mutex);
    ++s_->catch_up_calls;
    s_->last_subset = subset;
    x_ += 1;
    return {s_->catch_up_calls != s_->lose_at_catch_up, PoseX(x_), s_->catch_up_unexplained};
  }

 private:
  Script* s_;
  double x_ = 0;
};

std::vector<cv::Mat> Masks() { return {cv::Mat(4, 4, CV_8UC1, cv::Scalar(0)), cv::Mat(4, 4, CV_8UC1, cv::Scalar(255))}; }

std::unique_ptr<AsyncRecovery> Make(Script* s, int buffer = 60) {
  AsyncRecovery::Options o;
  o.max_buffered_frames = buffer;
  return std::make_unique<AsyncRecovery>(std::make_unique<ScriptedEngine>(s), o);
}

constexpr double kSettle = 60;  // generous: a safety against a hang, not a speed requirement
constexpr uint64_t kAll = 3;    // camera subset bitmask

TEST(AsyncRecovery, ARecoveryThatFinishesAfterNFramesHandsOverTheCaughtUpPose) {
  Script s;
  auto r = Make(&s);
  EXPECT_FALSE(r->running());
  ASSERT_TRUE(r->Start(10, kAll, Masks(), PoseX(7), 0.2));
  EXPECT_TRUE(r->running());
  EXPECT_FALSE(r->Start(11, kAll, Masks(), PoseX(7), 0.2)) << "one recovery at a time";
  const int n = 5;
  for (int i = 1; i <= n; ++i) {
    r->AddFrame(10 + i, kAll, Masks(), 0.2);
    EXPECT_FALSE(r->TakeHandover(10 + i)) << "no hand-over while the recovery runs (frame " << 10 + i << ")";
  }
  EXPECT_EQ(r->stats().buffered, n);
  s.Open();
  ASSERT_TRUE(r->WaitSettled(kSettle));
  EXPECT_FALSE(r->TakeHandover(14)) << "only for the main tracker's newest frame";
  // A frame tracked after the worker caught up continues the catch-up.
  r->AddFrame(16, kAll, Masks(), 0.2);
  ASSERT_TRUE(r->WaitSettled(kSettle));
  const auto h = r->TakeHandover(16);
  ASSERT_TRUE(h.has_value());
  EXPECT_DOUBLE_EQ(h->pose.root_translation_m.x(), 100.0 + n + 1) << "recovered, then caught up over 6 frames";
  EXPECT_EQ(h->start_frame, 10u);
  EXPECT_EQ(h->caught_up_frame, 16u);
  EXPECT_EQ(h->frames_caught_up, n + 1);
  EXPECT_LT(h->unexplained, h->main_unexplained);
  const auto st = r->stats();
  EXPECT_EQ(st.started, 1u);
  EXPECT_EQ(st.handed_over, 1u);
  EXPECT_EQ(st.catch_up_frames, static_cast<uint64_t>(n + 1));
  EXPECT_EQ(st.max_buffered, n);
  EXPECT_FALSE(st.running);
  EXPECT_FALSE(r->running());
  EXPECT_FALSE(r->TakeHandover(16)) << "handed over once";
  EXPECT_EQ(s.recover_calls, 1);
  EXPECT_FALSE(s.gave_up);
  // And the next recovery can start.
  EXPECT_TRUE(r->Start(20, kAll, Masks(), PoseX(7), 0.2));
}

TEST(AsyncRecovery, AReinitialisationAfterALossIsHandedOverWhenTheMainTrackerIsStillLost) {
  Script s;
  s.catch_up_unexplained = 0.3;  // any tracked pose beats a lost main tracker (main_unexplained 1)
  auto r = Make(&s);
  ASSERT_TRUE(r->Start(1, kAll, Masks(), PoseX(7), 1.0, /*reinitialise=*/true));
  r->AddFrame(2, kAll, Masks(), 1.0);
  s.Open();
  ASSERT_TRUE(r->WaitSettled(kSettle));
  EXPECT_TRUE(s.reinitialise) << "the engine was asked to re-initialise";
  const auto h = r->TakeHandover(2);
  ASSERT_TRUE(h.has_value());
  EXPECT_DOUBLE_EQ(h->pose.root_translation_m.x(), 101.0);
  EXPECT_EQ(r->stats().reinit_started, 1u);
  EXPECT_EQ(r->stats().reinit_handed_over, 1u);
}

TEST(AsyncRecovery, ARecoveredPoseThatIsNotBetterAfterCatchUpIsDiscarded) {
  Script s;
  s.catch_up_unexplained = 0.3;  // worse than the main tracker's 0.2 at the caught-up frame
  auto r = Make(&s);
  ASSERT_TRUE(r->Start(1, kAll, Masks(), PoseX(7), 0.2));
  r->AddFrame(2, kAll, Masks(), 0.2);
  r->AddFrame(3, kAll, Masks(), 0.2);
  s.Open();
  ASSERT_TRUE(r->WaitSettled(kSettle));
  EXPECT_FALSE(r->TakeHandover(3));
  const auto st = r->stats();
  EXPECT_EQ(st.not_better, 1u);
  EXPECT_EQ(st.handed_over, 0u);
  EXPECT_EQ(st.catch_up_frames, 2u);
  EXPECT_FALSE(r->running());
}

TEST(AsyncRecovery, ARecoveryTheTrackerRejectsEndsWithoutCatchUp) {
  Script s;
  s.recover_ok = false;
  auto r = Make(&s);
  ASSERT_TRUE(r->Start(1, kAll, Masks(), PoseX(7), 0.2));
  r->AddFrame(2, kAll, Masks(), 0.2);
  s.Open();
  ASSERT_TRUE(r->WaitSettled(kSettle));
  EXPECT_FALSE(r->TakeHandover(2));
  EXPECT_EQ(r->stats().rejected, 1u);
  EXPECT_EQ(s.catch_up_calls, 0);
  EXPECT_FALSE(r->running());
}

TEST(AsyncRecovery, ALossDuringCatchUpEndsTheRecovery) {
  Script s;
  s.lose_at_catch_up = 2;
  auto r = Make(&s);
  ASSERT_TRUE(r->Start(1, kAll, Masks(), PoseX(7), 0.2));
  for (uint64_t f = 2; f <= 4; ++f) r->AddFrame(f, kAll, Masks(), 0.2);
  s.Open();
  ASSERT_TRUE(r->WaitSettled(kSettle));
  EXPECT_FALSE(r->TakeHandover(4));
  EXPECT_EQ(r->stats().lost_in_catch_up, 1u);
  EXPECT_EQ(s.catch_up_calls, 2) << "stops at the lost frame";
}

TEST(AsyncRecovery, AFullBufferOrACameraSubsetChangeAbandonsTheRecovery) {
  {
    Script s;
    auto r = Make(&s, 3);
    ASSERT_TRUE(r->Start(1, kAll, Masks(), PoseX(7), 0.2));
    for (uint64_t f = 2; f <= 5; ++f) r->AddFrame(f, kAll, Masks(), 0.2);  // the 4th does not fit
    ASSERT_TRUE(r->WaitSettled(kSettle));  // the engine (if it had started) saw the cancel and returned
    if (s.recover_calls > 0) {
      EXPECT_TRUE(s.saw_cancel);
    }
    EXPECT_FALSE(s.gave_up);
    EXPECT_FALSE(r->TakeHandover(5));
    EXPECT_EQ(r->stats().abandoned, 1u);
    EXPECT_EQ(r->stats().max_buffered, 3);
    EXPECT_EQ(s.catch_up_calls, 0);
    EXPECT_FALSE(r->running());
  }
  {
    Script s;
    auto r = Make(&s);
    ASSERT_TRUE(r->Start(1, kAll, Masks(), PoseX(7), 0.2));
    r->AddFrame(2, kAll, Masks(), 0.2);
    r->AddFrame(3, 1, Masks(), 0.2);  // a camera disappeared
    ASSERT_TRUE(r->WaitSettled(kSettle));
    EXPECT_EQ(r->stats().abandoned, 1u);
    EXPECT_FALSE(r->TakeHandover(3));
    EXPECT_EQ(s.catch_up_calls, 0);
  }
}

TEST(AsyncRecovery, ShutdownWhileARecoveryRunsJoinsCleanly) {
  Script s;
  {
    auto r = Make(&s);
    ASSERT_TRUE(r->Start(1, kAll, Masks(), PoseX(7), 0.2));
    r->AddFrame(2, kAll, Masks(), 0.2);
    {
      std::unique_lock<std::mutex> lock(s.mutex);
      ASSERT_TRUE(s.cv.wait_for(lock, std::chrono::seconds(60), [&] { return s.in_recover; }));
    }
    EXPECT_TRUE(r->running());
    // r is destroyed here, the engine inside Recover.
  }
  EXPECT_TRUE(s.saw_cancel) << "the destructor cancels the running recovery";
  EXPECT_FALSE(s.gave_up);
  EXPECT_EQ(s.recover_calls, 1);
  EXPECT_EQ(s.catch_up_calls, 0) << "no catch-up after shutdown";
}

TEST(AsyncRecovery, CancelDuringTheRecoveryDiscardsItsResult) {
  Script s;
  auto r = Make(&s);
  ASSERT_TRUE(r->Start(1, kAll, Masks(), PoseX(7), 0.2));
  {
    std::unique_lock<std::mutex> lock(s.mutex);
    ASSERT_TRUE(s.cv.wait_for(lock, std::chrono::seconds(60), [&] { return s.in_recover; }));
  }
  r->Cancel();
  ASSERT_TRUE(r->WaitSettled(kSettle));
  EXPECT_FALSE(r->TakeHandover(1));
  EXPECT_EQ(r->stats().abandoned, 1u);
  EXPECT_FALSE(r->running());
}

}  // namespace
}  // namespace conetrack::daemon
