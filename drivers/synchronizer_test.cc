// Tests of FrameSynchronizer: grouping by trigger number and by timestamp
// within a tolerance, partial vs. dropped sets on timeout, per-camera missing /
// late / dropped counters, and the camera-clock-to-host mapping estimate.
#include <gtest/gtest.h>

#include <algorithm>
#include <random>
#include <vector>

#include "drivers/synchronizer.h"

namespace conetrack::drivers {
namespace {

struct Rig {
  explicit Rig(int n) {
    for (int i = 0; i < n; ++i) pools.push_back(FramePool::Create(64, 16));
  }
  FrameRef Frame(int camera, int64_t sequence, int64_t host_ns, int64_t camera_ns = 0) {
    FrameRef f = pools[camera]->TryAcquire();
    EXPECT_TRUE(f) << "test pool exhausted";
    FrameInfo* i = f.mutable_info();
    i->camera_index = camera;
    i->trigger_sequence = sequence;
    i->host_timestamp_ns = host_ns;
    i->camera_timestamp_ns = camera_ns;
    i->camera_frame_id = static_cast<uint64_t>(sequence + 1);
    i->width = 4;
    i->height = 4;
    i->stride = 4;
    return f;
  }
  std::vector<std::shared_ptr<FramePool>> pools;
};

SynchronizerOptions Options(int n, GroupingMode mode) {
  SynchronizerOptions o;
  o.num_cameras = n;
  o.grouping = mode;
  o.set_timeout_ns = 50'000'000;
  return o;
}

std::vector<FrameSet> Drain(FrameSynchronizer& s) {
  std::vector<FrameSet> out;
  FrameSet set;
  while (s.Next(&set)) out.push_back(std::move(set));
  return out;
}

TEST(Synchronizer, GroupsByTriggerSequenceInAnyArrivalOrder) {
  Rig rig(3);
  FrameSynchronizer sync(Options(3, GroupingMode::kByTriggerSequence));
  std::vector<std::pair<int, int64_t>> arrivals;
  for (int64_t k = 0; k < 20; ++k)
    for (int c = 0; c < 3; ++c) arrivals.push_back({c, k});
  // Interleave cameras with up to 3 sets of skew, but each camera in order.
  std::mt19937 rng(3);
  std::vector<std::vector<int64_t>> per_cam(3);
  for (auto& [c, k] : arrivals) per_cam[c].push_back(k);
  std::vector<size_t> next(3, 0);
  const int64_t t0 = HostNowNs();
  while (next[0] < 20 || next[1] < 20 || next[2] < 20) {
    const int c = static_cast<int>(rng() % 3);
    if (next[c] >= 20) continue;
    const int64_t k = per_cam[c][next[c]++];
    sync.AddFrame(rig.Frame(c, k, t0 + k * 1000 + c));
  }
  const auto sets = Drain(sync);
  ASSERT_EQ(sets.size(), 20u);
  for (int64_t k = 0; k < 20; ++k) {
    EXPECT_EQ(sets[k].key, k);
    EXPECT_TRUE(sets[k].by_trigger);
    EXPECT_TRUE(sets[k].complete());
    for (int c = 0; c < 3; ++c) {
      EXPECT_EQ(sets[k].frames[c].info().camera_index, c);
      EXPECT_EQ(sets[k].frames[c].info().trigger_sequence, k);
    }
  }
  const auto st = sync.statistics();
  EXPECT_EQ(st.sets_complete, 20u);
  EXPECT_EQ(st.sets_partial + st.sets_dropped, 0u);
  for (int c = 0; c < 3; ++c) {
    EXPECT_EQ(st.cameras[c].frames_in, 20u);
    EXPECT_EQ(st.cameras[c].missing + st.cameras[c].late + st.cameras[c].dropped, 0u);
  }
  EXPECT_EQ(st.receive_to_set.count, 60u);
}

TEST(Synchronizer, IncompleteSetTimesOutAsPartial) {
  Rig rig(3);
  FrameSynchronizer sync(Options(3, GroupingMode::kByTriggerSequence));
  const int64_t t = HostNowNs();
  sync.AddFrame(rig.Frame(0, 0, t));
  sync.AddFrame(rig.Frame(2, 0, t));  // camera 1 never delivers set 0
  sync.Poll(HostNowNs());
  EXPECT_TRUE(Drain(sync).empty()) << "delivered before the timeout";
  sync.Poll(HostNowNs() + 60'000'000);
  auto sets = Drain(sync);
  ASSERT_EQ(sets.size(), 1u);
  EXPECT_EQ(sets[0].key, 0);
  EXPECT_FALSE(sets[0].complete());
  EXPECT_EQ(sets[0].num_present(), 2);
  EXPECT_FALSE(sets[0].frames[1]);
  auto st = sync.statistics();
  EXPECT_EQ(st.sets_partial, 1u);
  EXPECT_EQ(st.cameras[1].missing, 1u);
  EXPECT_EQ(st.cameras[0].missing, 0u);
  // Camera 1's frame for set 0 arrives after all: late, discarded.
  sync.AddFrame(rig.Frame(1, 0, t + 70'000'000));
  EXPECT_TRUE(Drain(sync).empty());
  st = sync.statistics();
  EXPECT_EQ(st.cameras[1].late, 1u);
  EXPECT_EQ(st.open_sets, 0);
}

TEST(Synchronizer, IncompleteSetTimesOutAsDroppedByPolicy) {
  Rig rig(2);
  SynchronizerOptions o = Options(2, GroupingMode::kByTriggerSequence);
  o.partial_policy = PartialPolicy::kDrop;
  FrameSynchronizer sync(o);
  auto pool_free_before = rig.pools[0]->num_free();
  const int64_t t = HostNowNs();
  sync.AddFrame(rig.Frame(0, 5, t));
  sync.Poll(HostNowNs() + 60'000'000);
  EXPECT_TRUE(Drain(sync).empty());
  const auto st = sync.statistics();
  EXPECT_EQ(st.sets_dropped, 1u);
  EXPECT_EQ(st.sets_partial, 0u);
  EXPECT_EQ(st.cameras[1].missing, 1u);
  EXPECT_EQ(rig.pools[0]->num_free(), pool_free_before) << "dropped set's buffer not released";
}

TEST(Synchronizer, CompletingANewerSetFlushesOlderIncompleteOnes) {
  // Cameras deliver in order: once set 3 is complete, set 2 (still missing
  // camera 1) can never complete and goes out first, without waiting.
  Rig rig(2);
  FrameSynchronizer sync(Options(2, GroupingMode::kByTriggerSequence));
  const int64_t t = HostNowNs();
  sync.AddFrame(rig.Frame(0, 2, t));
  sync.AddFrame(rig.Frame(0, 3, t + 1));
  sync.AddFrame(rig.Frame(1, 3, t + 2));
  const auto sets = Drain(sync);
  ASSERT_EQ(sets.size(), 2u);
  EXPECT_EQ(sets[0].key, 2);
  EXPECT_FALSE(sets[0].complete());
  EXPECT_EQ(sets[1].key, 3);
  EXPECT_TRUE(sets[1].complete());
  EXPECT_EQ(sync.statistics().cameras[1].missing, 1u);
}

TEST(Synchronizer, DuplicatesAndUnnumberedFramesAreCountedAsDropped) {
  Rig rig(2);
  FrameSynchronizer sync(Options(2, GroupingMode::kByTriggerSequence));
  const int64_t t = HostNowNs();
  sync.AddFrame(rig.Frame(0, 1, t));
  sync.AddFrame(rig.Frame(0, 1, t + 1));   // duplicate
  sync.AddFrame(rig.Frame(1, -1, t + 2));  // no trigger number in trigger mode
  auto st = sync.statistics();
  EXPECT_EQ(st.cameras[0].dropped, 1u);
  EXPECT_EQ(st.cameras[1].dropped, 1u);
  sync.AddFrame(rig.Frame(1, 1, t + 3));
  const auto sets = Drain(sync);
  ASSERT_EQ(sets.size(), 1u);
  EXPECT_TRUE(sets[0].complete());
}

TEST(Synchronizer, MaxOpenSetsForcesOldestOut) {
  Rig rig(2);
  SynchronizerOptions o = Options(2, GroupingMode::kByTriggerSequence);
  o.max_open_sets = 4;
  o.set_timeout_ns = 60'000'000'000;  // never by time in this test
  FrameSynchronizer sync(o);
  const int64_t t = HostNowNs();
  for (int64_t k = 0; k < 10; ++k) sync.AddFrame(rig.Frame(0, k, t + k));  // camera 1 is dead
  const auto sets = Drain(sync);
  ASSERT_EQ(sets.size(), 6u);
  for (int i = 0; i < 6; ++i) EXPECT_EQ(sets[i].key, i);
  EXPECT_EQ(sync.statistics().open_sets, 4);
  EXPECT_EQ(sync.statistics().cameras[1].missing, 6u);
  sync.Flush();
  EXPECT_EQ(Drain(sync).size(), 4u);
  EXPECT_EQ(sync.statistics().cameras[1].missing, 10u);
}

TEST(Synchronizer, GroupsFreeRunningFramesByTimestampWithinTolerance) {
  Rig rig(3);
  SynchronizerOptions o = Options(3, GroupingMode::kByTimestamp);
  o.timestamp_tolerance_ns = 4'000'000;  // period 20 ms: +-4 ms
  FrameSynchronizer sync(o);
  const int64_t t0 = HostNowNs();
  const int64_t period = 20'000'000;
  std::mt19937 rng(7);
  std::uniform_int_distribution<int64_t> jitter(-1'500'000, 1'500'000);
  for (int k = 0; k < 30; ++k)
    for (int c = 0; c < 3; ++c) sync.AddFrame(rig.Frame(c, -1, t0 + k * period + jitter(rng)));
  const auto sets = Drain(sync);
  ASSERT_EQ(sets.size(), 30u);
  for (int k = 0; k < 30; ++k) {
    EXPECT_FALSE(sets[k].by_trigger);
    EXPECT_EQ(sets[k].key, k);  // numbered in delivery order
    ASSERT_TRUE(sets[k].complete());
    for (int c = 0; c < 3; ++c)
      EXPECT_NEAR(static_cast<double>(sets[k].frames[c].info().host_timestamp_ns - t0), k * period, 1.6e6);
  }
}

TEST(Synchronizer, TimestampBeyondToleranceOpensANewSet) {
  Rig rig(2);
  SynchronizerOptions o = Options(2, GroupingMode::kByTimestamp);
  o.timestamp_tolerance_ns = 2'000'000;
  FrameSynchronizer sync(o);
  const int64_t t = HostNowNs();
  sync.AddFrame(rig.Frame(0, -1, t));
  sync.AddFrame(rig.Frame(1, -1, t + 3'000'000));  // 3 ms > 2 ms: not the same instant
  EXPECT_TRUE(Drain(sync).empty());
  EXPECT_EQ(sync.statistics().open_sets, 2);
  sync.AddFrame(rig.Frame(1, -1, t - 1'500'000));  // within 2 ms of the first set
  auto sets = Drain(sync);
  ASSERT_EQ(sets.size(), 1u);
  EXPECT_TRUE(sets[0].complete());
  EXPECT_EQ(sets[0].reference_host_ns, t);
  // A frame older than a delivered set (beyond tolerance) is late.
  sync.Flush();
  Drain(sync);
  sync.AddFrame(rig.Frame(0, -1, t - 10'000'000));
  EXPECT_GE(sync.statistics().cameras[0].late, 1u);
}

TEST(Synchronizer, AutoModeUsesTriggerNumberWhenKnown) {
  Rig rig(2);
  FrameSynchronizer sync(Options(2, GroupingMode::kAuto));
  const int64_t t = HostNowNs();
  // Same trigger number, arrival 30 ms apart (beyond any timestamp tolerance).
  sync.AddFrame(rig.Frame(0, 4, t));
  sync.AddFrame(rig.Frame(1, 4, t + 30'000'000));
  auto sets = Drain(sync);
  ASSERT_EQ(sets.size(), 1u);
  EXPECT_TRUE(sets[0].by_trigger);
  EXPECT_EQ(sets[0].key, 4);
  // Unnumbered frames fall back to timestamps.
  sync.AddFrame(rig.Frame(0, -1, t + 100'000'000));
  sync.AddFrame(rig.Frame(1, -1, t + 101'000'000));
  sets = Drain(sync);
  ASSERT_EQ(sets.size(), 1u);
  EXPECT_FALSE(sets[0].by_trigger);
}

TEST(ClockMapping, RecoversOffsetAndDriftDespiteTransportJitterAndOutliers) {
  // camera clock: origin far from the host's, running 80 ppm fast.
  std::mt19937 rng(11);
  std::exponential_distribution<double> transport(1.0 / 50e3);  // mean 50 us, positive
  std::vector<int64_t> cam, host;
  const int64_t host0 = 5'000'000'000'000;
  const int64_t cam0 = 123'456'789;
  const double drift = 80e-6;
  for (int64_t k = 0; k < 300; ++k) {
    const int64_t c = cam0 + k * 33'333'333;
    double h = host0 + (1.0 / (1.0 + drift)) * (c - cam0) + 200e3 + transport(rng);
    if (k % 37 == 5) h += 20e6;  // a 20 ms hiccup (scheduling), an outlier
    cam.push_back(c);
    host.push_back(static_cast<int64_t>(h));
  }
  const ClockMapping m = FitClockMapping(cam, host);
  ASSERT_TRUE(m.valid);
  // host = offset + (1 + d) (cam - ref), with 1 + d = 1 / (1 + 80 ppm).
  EXPECT_NEAR(m.drift, 1.0 / (1.0 + drift) - 1.0, 5e-6);
  EXPECT_LT(m.num_samples, 300);  // the hiccups were rejected
  EXPECT_GT(m.num_samples, 200);
  // Mapped camera time predicts host time to within the transport spread.
  const int64_t predicted = m.CameraToHost(cam0 + 150 * 33'333'333LL);
  const double truth = host0 + (1.0 / (1.0 + drift)) * (150 * 33'333'333.0) + 200e3;
  EXPECT_NEAR(static_cast<double>(predicted), truth, 300e3);
  EXPECT_LT(m.residual_rms_ns, 400e3);
}

TEST(ClockMapping, SynchronizerExposesPerCameraMapping) {
  Rig rig(2);
  SynchronizerOptions o = Options(2, GroupingMode::kByTriggerSequence);
  FrameSynchronizer sync(o);
  EXPECT_FALSE(sync.clock_mapping(0).valid);
  const int64_t t0 = HostNowNs();
  for (int k = 0; k < 40; ++k) {
    // camera 0: host = cam + 1 ms; camera 1: host = cam - 7 s (another origin), 100 ppm slow.
    const int64_t h = t0 + k * 10'000'000;
    sync.AddFrame(rig.Frame(0, k, h, h - t0 - 1'000'000 + 1'000'000'000));
    sync.AddFrame(rig.Frame(1, k, h, static_cast<int64_t>((h - t0) * (1 - 100e-6)) + 7'000'000'000));
    Drain(sync);
  }
  const ClockMapping m0 = sync.clock_mapping(0), m1 = sync.clock_mapping(1);
  ASSERT_TRUE(m0.valid);
  ASSERT_TRUE(m1.valid);
  EXPECT_NEAR(m0.drift, 0, 1e-9);
  EXPECT_NEAR(m1.drift, 1.0 / (1 - 100e-6) - 1, 1e-7);
  EXPECT_NEAR(static_cast<double>(m0.CameraToHost(1'000'000'000 + 50'000'000 - 1'000'000)),
              static_cast<double>(t0 + 50'000'000), 10);
  EXPECT_NEAR(static_cast<double>(m1.CameraToHost(7'000'000'000 + 99'990'000)), static_cast<double>(t0 + 100'000'000),
              1000);
}

TEST(Synchronizer, OptionsValidation) {
  SynchronizerOptions o;
  std::string e;
  EXPECT_FALSE(o.IsValid(&e));
  EXPECT_NE(e.find("num_cameras"), std::string::npos) << e;
  o.num_cameras = 2;
  EXPECT_TRUE(o.IsValid(&e));
  o.set_timeout_ns = 0;
  EXPECT_FALSE(o.IsValid(&e));
  EXPECT_NE(e.find("set_timeout_ns"), std::string::npos) << e;
}

}  // namespace
}  // namespace conetrack::drivers
