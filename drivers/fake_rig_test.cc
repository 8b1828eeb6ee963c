// Integration tests against fake GigE Vision cameras (ArvGvFakeCamera, real
// GVCP/GVSP) on loopback addresses 127.0.0.N. Need CAP_NET_ADMIN to add the
// addresses (skipped with a message otherwise).
#include <gtest/gtest.h>
#include <unistd.h>

#include <chrono>
#include <map>
#include <thread>

#include "drivers/acquisition.h"
#include "drivers/fake_rig.h"

namespace conetrack::drivers {
namespace {

using std::chrono::milliseconds;

bool CanAddAddresses() { return geteuid() == 0; }

#define REQUIRE_ROOT()                                                                          \
  if (!CanAddAddresses())                                                                       \
  GTEST_SKIP() << "needs root (CAP_NET_ADMIN) to add 127.0.0.N addresses to lo; run as root or " \
                  "add them with `ip addr add 127.0.0.N/32 dev lo`"

AcquisitionOptions SoftwareTriggered(const FakeGigeRig& rig, double rate_hz) {
  AcquisitionOptions o;
  o.cameras = rig.CameraConfigs(rate_hz, TriggerMode::kSoftware);
  o.trigger = TriggerKind::kSoftware;
  o.trigger_options.rate_hz = rate_hz;
  o.synchronizer.grouping = GroupingMode::kByTriggerSequence;
  o.synchronizer.set_timeout_ns = 300'000'000;
  o.output_queue_capacity = 8;
  return o;
}

TEST(FakeRig, PatternRoundTrip) {
  std::vector<uint8_t> img(800 * 600, 128);
  DrawFramePattern(123456789u, 5, img.data(), 800, 600, 800);
  uint32_t counter = 0;
  int index = -1;
  ASSERT_TRUE(DecodeFramePattern(img.data(), 800, 600, 800, &counter, &index));
  EXPECT_EQ(counter, 123456789u);
  EXPECT_EQ(index, 5);
  // A stale region (all grey) or a corrupted block is rejected, not misread.
  std::vector<uint8_t> grey(800 * 600, 128);
  EXPECT_FALSE(DecodeFramePattern(grey.data(), 800, 600, 800, &counter, &index));
  img[(8 + 4) * 800 + 8 + 4 * 8 + 4] = 128;
  for (int y = 8; y < 16; ++y)
    for (int x = 8 + 3 * 8; x < 8 + 4 * 8; ++x) img[y * 800 + x] = 128;
  EXPECT_FALSE(DecodeFramePattern(img.data(), 800, 600, 800, &counter, &index));
}

// 6 cameras, 800x600 Mono8, 30 fps (software trigger), 10 s.
TEST(FakeRig, SixCamerasThirtyFpsTenSecondsLosesNothing) {
  REQUIRE_ROOT();
  FakeRigOptions ro;
  ro.num_cameras = 6;
  ro.first_host = 2;
  FakeGigeRig rig(ro);
  std::string error;
  ASSERT_TRUE(rig.Start(&error)) << error;
  Acquisition acq(SoftwareTriggered(rig, 30.0));
  ASSERT_TRUE(acq.Open(&error)) << error;
  ASSERT_TRUE(acq.Start(&error)) << error;
  // Frames each camera made while being primed (before numbered pulse 0).
  std::vector<int64_t> offset(6);
  for (int c = 0; c < 6; ++c) offset[c] = static_cast<int64_t>(rig.stats(c).frames_generated);

  int64_t sets = 0, complete = 0, mismatched = 0, undecodable = 0;
  std::map<int64_t, int> keys;
  const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  FrameSet set;
  while (std::chrono::steady_clock::now() < end) {
    if (!acq.WaitFrameSet(&set, 100'000'000)) continue;
    ++sets;
    keys[set.key]++;
    if (set.complete()) ++complete;
    for (int c = 0; c < 6; ++c) {
      if (!set.frames[c]) continue;
      const FrameRef& f = set.frames[c];
      uint32_t counter = 0;
      int index = -1;
      if (!DecodeFramePattern(f.data(), f.info().width, f.info().height, f.info().stride, &counter, &index)) {
        ++undecodable;
        continue;
      }
      EXPECT_EQ(index, c);
      // Trigger k makes frame k + offset on every camera.
      if (static_cast<int64_t>(counter) != set.key + offset[c]) {
        if (mismatched < 20)
          std::printf("set %lld camera %d: frame number %u (camera frame id %llu)\n", (long long)set.key, c, counter,
                      (unsigned long long)f.info().camera_frame_id);
        ++mismatched;
      }
    }
  }
  // Stop the trigger first and let in-flight frames arrive.
  acq.trigger()->Stop();
  std::this_thread::sleep_for(milliseconds(400));
  while (acq.WaitFrameSet(&set, 50'000'000)) {
    ++sets;
    if (set.complete()) ++complete;
  }
  const AcquisitionStatistics st = acq.statistics();
  acq.Stop();

  const int64_t pulses = st.trigger_pulses;
  for (int c = 0; c < 6; ++c)
    std::printf("cam%d: state %s error '%s' fire errors %lld generated %llu received %llu\n", c,
                ConnectionStateName(st.cameras[c].state), st.cameras[c].last_error.c_str(),
                (long long)static_cast<SoftwareTrigger*>(acq.trigger())->fire_errors(c),
                (unsigned long long)rig.stats(c).frames_generated, (unsigned long long)st.cameras[c].frames_received);
  std::printf("pulses %lld sets %lld complete %lld\n", (long long)pulses, (long long)sets, (long long)complete);
  EXPECT_GE(pulses, 290);  // ~300 at 30 Hz over 10 s
  EXPECT_EQ(sets, pulses);
  EXPECT_EQ(complete, pulses);
  EXPECT_EQ(mismatched, 0);
  EXPECT_EQ(undecodable, 0);
  for (const auto& [k, n] : keys) EXPECT_EQ(n, 1) << "set " << k << " delivered twice";
  for (int c = 0; c < 6; ++c) {
    const CameraStatistics& cs = st.cameras[c];
    SCOPED_TRACE(cs.name);
    EXPECT_GE(offset[c], 1);
    EXPECT_LE(offset[c], 2);
    EXPECT_EQ(static_cast<int64_t>(rig.stats(c).frames_generated), pulses + offset[c]);
    EXPECT_EQ(static_cast<int64_t>(cs.frames_received), pulses + offset[c]);
    EXPECT_EQ(cs.frames_incomplete, 0u);
    EXPECT_EQ(cs.frames_missing, 0u);
    EXPECT_EQ(cs.frames_dropped_ring, 0u);
    EXPECT_EQ(cs.frames_dropped_no_buffer, 0u);
    EXPECT_EQ(cs.disconnects, 0u);
    // Aravis's own counters agree with ours.
    EXPECT_EQ(static_cast<int64_t>(cs.driver_completed), pulses + offset[c]);
    EXPECT_EQ(cs.driver_failures, 0u);
    EXPECT_EQ(cs.driver_underruns, 0u);
    EXPECT_EQ(st.synchronizer.cameras[c].missing, 0u);
    EXPECT_EQ(st.synchronizer.cameras[c].late, 0u);
    EXPECT_EQ(st.synchronizer.cameras[c].dropped, 0u);
  }
  EXPECT_EQ(static_cast<int64_t>(st.synchronizer.sets_complete), pulses);
  EXPECT_EQ(st.synchronizer.sets_partial, 0u);
  EXPECT_EQ(st.sets_dropped_output, 0u);
}

TEST(FakeRig, PacketLossOnOneCameraIsCountedAndOthersFlow) {
  REQUIRE_ROOT();
  FakeRigOptions ro;
  ro.num_cameras = 3;
  ro.first_host = 20;
  FakeGigeRig rig(ro);
  std::string error;
  ASSERT_TRUE(rig.Start(&error)) << error;
  rig.SetLostPacketRatio(1, 0.01);
  Acquisition acq(SoftwareTriggered(rig, 30.0));
  ASSERT_TRUE(acq.Open(&error)) << error;
  ASSERT_TRUE(acq.Start(&error)) << error;
  int64_t sets = 0, partial = 0;
  FrameSet set;
  const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(4);
  while (std::chrono::steady_clock::now() < end) {
    if (!acq.WaitFrameSet(&set, 100'000'000)) continue;
    ++sets;
    if (!set.complete()) ++partial;
    // The healthy cameras are always present and complete.
    ASSERT_TRUE(set.frames[0]);
    ASSERT_TRUE(set.frames[2]);
    EXPECT_EQ(set.frames[0].info().status, FrameStatus::kComplete);
    EXPECT_EQ(set.frames[2].info().status, FrameStatus::kComplete);
  }
  acq.trigger()->Stop();
  std::this_thread::sleep_for(milliseconds(400));
  const AcquisitionStatistics st = acq.statistics();
  acq.Stop();
  const int64_t pulses = st.trigger_pulses;
  EXPECT_GE(pulses, 100);
  EXPECT_GE(sets, pulses - 12);  // the last sets may still be open at Stop
  const CameraStatistics& lossy = st.cameras[1];
  std::printf("lossy camera: received %llu incomplete %llu missing %llu driver failures %llu missing packets %llu\n",
              (unsigned long long)lossy.frames_received, (unsigned long long)lossy.frames_incomplete,
              (unsigned long long)lossy.frames_missing, (unsigned long long)lossy.driver_failures,
              (unsigned long long)lossy.driver_missing_packets);
  // ~300 packets per 800x600 frame at 1 %: most frames lose a packet.
  EXPECT_GT(lossy.frames_incomplete + lossy.frames_missing, static_cast<uint64_t>(pulses / 4));
  EXPECT_GT(lossy.driver_missing_packets + lossy.driver_failures, 0u);
  for (int c : {0, 2}) {
    EXPECT_EQ(static_cast<int64_t>(st.cameras[c].frames_received), pulses) << st.cameras[c].name;
    EXPECT_EQ(st.cameras[c].frames_incomplete, 0u);
  }
}

TEST(FakeRig, KilledCameraIsDetectedWithinOneSecondAndReconnects) {
  REQUIRE_ROOT();
  FakeRigOptions ro;
  ro.num_cameras = 3;
  ro.first_host = 30;
  FakeGigeRig rig(ro);
  std::string error;
  ASSERT_TRUE(rig.Start(&error)) << error;
  AcquisitionOptions o = SoftwareTriggered(rig, 30.0);
  o.synchronizer.set_timeout_ns = 100'000'000;
  Acquisition acq(o);
  ASSERT_TRUE(acq.Open(&error)) << error;
  ASSERT_TRUE(acq.Start(&error)) << error;
  std::atomic<bool> stop{false};
  std::thread consumer([&] {
    FrameSet set;
    while (!stop) acq.WaitFrameSet(&set, 50'000'000);
  });
  std::this_thread::sleep_for(milliseconds(1500));
  ASSERT_EQ(acq.source(1).state(), ConnectionState::kStreaming);

  const auto killed_at = std::chrono::steady_clock::now();
  rig.Kill(1);  // silent: no control-lost message reaches us
  const uint64_t others_before = acq.source(0).statistics().frames_received;
  double detected_s = -1;
  while (std::chrono::steady_clock::now() - killed_at < std::chrono::seconds(3)) {
    const ConnectionState s = acq.source(1).state();
    if (s == ConnectionState::kLost || s == ConnectionState::kReconnecting) {
      detected_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - killed_at).count();
      break;
    }
    std::this_thread::sleep_for(milliseconds(5));
  }
  std::printf("silent camera detected after %.3f s\n", detected_s);
  ASSERT_GE(detected_s, 0) << "the killed camera was never declared lost";
  EXPECT_LT(detected_s, 1.0);
  std::this_thread::sleep_for(milliseconds(1000));
  // The others kept flowing during the outage (~30 fps).
  EXPECT_GT(acq.source(0).statistics().frames_received, others_before + 25);
  EXPECT_GT(acq.source(2).statistics().frames_received, others_before + 25);
  EXPECT_EQ(acq.source(1).statistics().disconnects, 1u);

  ASSERT_TRUE(rig.Revive(1, &error)) << error;
  const auto revived_at = std::chrono::steady_clock::now();
  bool back = false;
  while (std::chrono::steady_clock::now() - revived_at < std::chrono::seconds(8)) {
    const CameraStatistics s = acq.source(1).statistics();
    if (s.reconnects >= 1 && s.state == ConnectionState::kStreaming &&
        HostNowNs() - s.last_frame_host_ns < 200'000'000)
      back = true;
    if (back) break;
    std::this_thread::sleep_for(milliseconds(20));
  }
  std::printf("reconnected after %.3f s\n",
              std::chrono::duration<double>(std::chrono::steady_clock::now() - revived_at).count());
  EXPECT_TRUE(back) << "camera 1 did not come back: " << acq.source(1).statistics().last_error;
  const uint64_t after = acq.source(1).statistics().frames_received;
  std::this_thread::sleep_for(milliseconds(500));
  EXPECT_GT(acq.source(1).statistics().frames_received, after + 10);
  stop = true;
  consumer.join();
  const AcquisitionStatistics st = acq.statistics();
  acq.Stop();
  EXPECT_GT(st.synchronizer.cameras[1].missing, 10u);  // the outage shows in the sets
  EXPECT_EQ(st.synchronizer.cameras[0].missing, 0u);
}

TEST(FakeRig, SlowConsumerDropsOldestAndReceiverNeverStalls) {
  REQUIRE_ROOT();
  FakeRigOptions ro;
  ro.num_cameras = 1;
  ro.first_host = 40;
  FakeGigeRig rig(ro);
  std::string error;
  ASSERT_TRUE(rig.Start(&error)) << error;
  CameraConfig config = rig.CameraConfigs(30.0, TriggerMode::kSoftware)[0];
  config.ring_capacity = 4;
  auto source = CreateCameraSource(config, 0, SourceOptions(), &error);
  ASSERT_TRUE(source) << error;
  ASSERT_TRUE(source->Open(&error)) << error;
  TriggerOptions to;
  to.rate_hz = 30;
  SoftwareTrigger trigger({[&](int64_t seq) { return source->FireSoftwareTrigger(seq); }}, to);
  source->SetTriggerLog(trigger.log(), trigger.period_ns());
  ASSERT_TRUE(source->Start(&error)) << error;
  ASSERT_TRUE(trigger.Start(&error)) << error;
  uint64_t popped = 0;
  int64_t last_id = -1;
  const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(3);
  while (std::chrono::steady_clock::now() < end) {
    std::this_thread::sleep_for(milliseconds(150));  // ~5 frames arrive meanwhile
    FrameRef f;
    if (source->ring().Pop(&f, 0)) {
      ++popped;
      EXPECT_GT(static_cast<int64_t>(f.info().camera_frame_id), last_id);
      last_id = static_cast<int64_t>(f.info().camera_frame_id);
    }
  }
  trigger.Stop();
  std::this_thread::sleep_for(milliseconds(300));
  const CameraStatistics s = source->statistics();
  source->Stop();
  const uint64_t generated = rig.stats(0).frames_generated;
  std::printf("generated %llu received %llu popped %llu dropped oldest %llu queued %d\n",
              (unsigned long long)generated, (unsigned long long)s.frames_received, (unsigned long long)popped,
              (unsigned long long)s.frames_dropped_ring, s.queue_fill);
  EXPECT_EQ(s.frames_received, generated);  // the receive thread kept up
  EXPECT_EQ(s.driver_underruns, 0u);
  EXPECT_GT(s.frames_dropped_ring, generated / 2);
  EXPECT_EQ(popped + s.frames_dropped_ring + static_cast<uint64_t>(s.queue_fill), s.frames_received);
}

TEST(FakeRig, MalformedConfigurationNamesCameraAndSetting) {
  REQUIRE_ROOT();
  FakeRigOptions ro;
  ro.num_cameras = 1;
  ro.first_host = 50;
  FakeGigeRig rig(ro);
  std::string error;
  ASSERT_TRUE(rig.Start(&error)) << error;
  auto open = [&](CameraConfig c) {
    std::string e;
    auto s = CreateCameraSource(c, 0, SourceOptions(), &e);
    if (s && s->Open(&e)) return std::string();
    return e;
  };
  CameraConfig good = rig.CameraConfigs(30.0, TriggerMode::kFreeRun)[0];
  good.name = "left";
  EXPECT_EQ(open(good), "");

  CameraConfig unknown = good;
  unknown.id = "127.0.0.99";
  std::string e = open(unknown);
  EXPECT_NE(e.find("camera 'left'"), std::string::npos) << e;
  EXPECT_NE(e.find("127.0.0.99"), std::string::npos) << e;
  EXPECT_NE(e.find("no such camera"), std::string::npos) << e;

  CameraConfig rate = good;
  rate.frame_rate_hz = 5000;
  e = open(rate);
  EXPECT_NE(e.find("camera 'left'"), std::string::npos) << e;
  EXPECT_NE(e.find("frame_rate_hz"), std::string::npos) << e;

  CameraConfig roi = good;
  roi.roi.width = 5000;
  e = open(roi);
  EXPECT_NE(e.find("roi"), std::string::npos) << e;

  CameraConfig format = good;
  format.pixel_format = PixelFormat::kBayerBG8;
  e = open(format);
  if (!e.empty()) {  // the fake camera offers only some Bayer layouts
    EXPECT_NE(e.find("pixel_format 'BayerBG8'"), std::string::npos) << e;
  }
}

}  // namespace
}  // namespace conetrack::drivers
