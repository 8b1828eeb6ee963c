#include "daemon/backlog_policy.h"

#include <gtest/gtest.h>

namespace conetrack::daemon {
namespace {

constexpr int64_t kMs = 1000000;  // ns

// 30 fps: a period of 33.3 ms, a stall above 100 ms. The tracker keeps up (8 ms fits), then one fit of 60 ms
// leaves two sets queued: they are kept (draining) and the drain ends once the queue is back to its depth.
TEST(BacklogPolicy, OneSlowFitOfAFastTrackerIsBridged) {
  BacklogPolicy b(1, 30);
  int64_t t = 0;
  for (int i = 0; i < 40; ++i) {
    EXPECT_TRUE(b.ShouldTrim(1, t, false));
    EXPECT_FALSE(b.OnFit(8, true, 0, t += 33 * kMs));
  }
  EXPECT_NEAR(b.recent_fit_ms(), 8, 1e-9);
  EXPECT_TRUE(b.OnFit(60, true, 2, t += 60 * kMs)) << "one to three periods behind a fast mean";
  EXPECT_TRUE(b.draining());
  EXPECT_FALSE(b.ShouldTrim(2, t, false)) << "the two queued sets are kept";
  EXPECT_FALSE(b.OnFit(8, true, 1, t += 8 * kMs));
  bool cut = true;
  EXPECT_TRUE(b.ShouldTrim(1, t, false, &cut)) << "drained down to the depth";
  EXPECT_FALSE(cut);
  EXPECT_FALSE(b.draining());
}

// Sustained overload: every fit a little slower than the period. The mean is high, so no fit of one to three
// periods starts a drain and the queue is trimmed before every pop (latency stays bounded).
TEST(BacklogPolicy, SustainedOverloadIsNotBridged) {
  BacklogPolicy b(1, 30);
  int64_t t = 0;
  for (int i = 0; i < 100; ++i) {
    EXPECT_TRUE(b.ShouldTrim(2, t, false));
    EXPECT_FALSE(b.OnFit(40, true, 2, t += 40 * kMs)) << "fit " << i;
  }
  EXPECT_NEAR(b.recent_fit_ms(), 40, 1e-9);
}

// A stall (over three periods, the start-up initialisation) is bridged whatever the mean; a failed fit (not
// tracking) is not; nor is a slow fit with nothing queued behind it.
TEST(BacklogPolicy, StallsAreBridgedFailuresAndEmptyQueuesAreNot) {
  {
    BacklogPolicy b(1, 30);
    EXPECT_TRUE(b.OnFit(1200, true, 36, 0)) << "the first fit: no mean yet";
    EXPECT_LT(b.recent_fit_ms(), 0) << "a stall does not enter the mean";
  }
  {
    BacklogPolicy b(1, 30);
    EXPECT_FALSE(b.OnFit(1200, false, 36, 0));
    EXPECT_FALSE(b.OnFit(1200, true, 1, 0)) << "nothing beyond the depth is queued";
  }
  {
    BacklogPolicy b(1, 30);
    EXPECT_FALSE(b.OnFit(60, true, 2, 0)) << "no mean yet: a fit under three periods is not a stall";
  }
}

// A drain that does not catch up is cut back: the backlog grows by more than a second of sets beyond its size
// at the slow fit, or outlasts twice the slow fit (at least 2 s); stopping ends it without a cut-back.
TEST(BacklogPolicy, ADrainThatDoesNotCatchUpIsCutBack) {
  {
    BacklogPolicy b(1, 30);
    ASSERT_TRUE(b.OnFit(1200, true, 36, 0));
    bool cut = false;
    EXPECT_FALSE(b.ShouldTrim(66, 100 * kMs, false, &cut)) << "36 + 30 sets: still within a second's growth";
    EXPECT_TRUE(b.ShouldTrim(67, 100 * kMs, false, &cut));
    EXPECT_TRUE(cut);
  }
  {
    BacklogPolicy b(1, 30);
    ASSERT_TRUE(b.OnFit(1200, true, 36, 0));
    bool cut = false;
    EXPECT_FALSE(b.ShouldTrim(20, 2400 * kMs, false, &cut)) << "2 x 1.2 s";
    EXPECT_TRUE(b.ShouldTrim(20, 2401 * kMs, false, &cut));
    EXPECT_TRUE(cut);
  }
  {
    BacklogPolicy b(1, 30);
    ASSERT_TRUE(b.OnFit(1200, true, 36, 0));
    bool cut = true;
    EXPECT_TRUE(b.ShouldTrim(20, 1, true, &cut));
    EXPECT_FALSE(cut) << "stopping is not a cut-back";
  }
}

// Only the first slow fit of a drain sets its limits.
TEST(BacklogPolicy, ASecondSlowFitWhileDrainingDoesNotMoveTheLimits) {
  BacklogPolicy b(1, 30);
  ASSERT_TRUE(b.OnFit(1200, true, 36, 0));
  EXPECT_FALSE(b.OnFit(1200, true, 60, 1300 * kMs));
  EXPECT_EQ(b.drain_start_size(), 36);
  EXPECT_TRUE(b.ShouldTrim(20, 2401 * kMs, false)) << "the first fit's deadline";
}

}  // namespace
}  // namespace conetrack::daemon
