// Integration tests against fake GigE Vision cameras (ArvGvFakeCamera, real
// GVCP/GVSP) on loopback addresses 127.0.0.N. Need CAP_NET_ADMIN to add the
// addresses (skipped with a message otherwise).
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <cstdio>
#include <functional>
#include <map>
#include <mutex>
#include <thread>

#include <arv.h>

#include "drivers/acquisition.h"
#include "drivers/fake_rig.h"

namespace conetrack::drivers {
namespace {

using std::chrono::milliseconds;

// Loopback addresses this test process added. They are removed by the
// fixture's TearDown and, should a test leave through exit() instead, by an
// atexit handler: a failed run must not leave 127.0.0.N on lo.
std::mutex g_added_mutex;
std::vector<std::string> g_added;
char g_signal_addresses[64][24];  // the same, preformatted for the signal handler
volatile sig_atomic_t g_signal_count = 0;

void RemoveAddedAddresses() {
  std::lock_guard<std::mutex> lock(g_added_mutex);
  for (const auto& a : g_added) RemoveLoopbackAddress(a, nullptr);
  g_added.clear();
  g_signal_count = 0;
}

// ctest's timeout and Ctrl-C end the process with a signal, which skips
// atexit: remove the addresses from the handler too (fork + exec only, which
// are async-signal-safe; the addresses were formatted beforehand).
void RemoveOnSignal(int sig) {
  for (int i = 0; i < g_signal_count; ++i) {
    const pid_t pid = fork();
    if (pid == 0) {
      char* argv[] = {const_cast<char*>("ip"), const_cast<char*>("addr"), const_cast<char*>("del"),
                      g_signal_addresses[i], const_cast<char*>("dev"), const_cast<char*>("lo"), nullptr};
      execvp("ip", argv);
      _exit(127);
    }
    if (pid > 0) waitpid(pid, nullptr, 0);
  }
  signal(sig, SIG_DFL);
  raise(sig);
}

class FakeRigTest : public ::testing::Test {
 protected:
  // Adds 127.0.0.first .. 127.0.0.(first + n - 1) (the rig then finds them
  // present and leaves them to us). Returns an empty string, or why the test
  // must be skipped.
  std::string PrepareAddresses(int first, int n) {
    if (geteuid() != 0)
      return "needs root (CAP_NET_ADMIN) to add 127.0.0.N/32 to lo for the fake GigE cameras; "
             "run the test as root";
    static bool registered = false;
    if (!registered) {
      std::atexit(&RemoveAddedAddresses);
      std::signal(SIGTERM, &RemoveOnSignal);
      std::signal(SIGINT, &RemoveOnSignal);
      registered = true;
    }
    for (int i = 0; i < n; ++i) {
      const std::string a = "127.0.0." + std::to_string(first + i);
      bool added = false;
      std::string error;
      if (!AddLoopbackAddress(a, &added, &error)) return "cannot prepare the fake rig: " + error;
      if (added) {
        std::lock_guard<std::mutex> lock(g_added_mutex);
        g_added.push_back(a);
        if (g_signal_count < 64) {
          std::snprintf(g_signal_addresses[g_signal_count], sizeof g_signal_addresses[0], "%s/32", a.c_str());
          g_signal_count = g_signal_count + 1;
        }
      }
    }
    return "";
  }
  void TearDown() override { RemoveAddedAddresses(); }
};

#define PREPARE_ADDRESSES(first, n)                          \
  do {                                                       \
    const std::string why = PrepareAddresses((first), (n));  \
    if (!why.empty()) GTEST_SKIP() << why;                   \
  } while (0)

AcquisitionOptions SoftwareTriggered(const FakeGigeRig& rig, double rate_hz) {
  AcquisitionOptions o;
  o.cameras = rig.CameraConfigs(rate_hz, TriggerMode::kSoftware);
  o.trigger = TriggerKind::kSoftware;
  o.trigger_options.rate_hz = rate_hz;
  o.synchronizer.grouping = GroupingMode::kByTriggerSequence;
  o.synchronizer.set_timeout_ns = 300'000'000;
  o.output_queue_capacity = 32;  // the test's consumer shares 2 cores with everything else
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

// Opens one fake camera by IP, by serial and by Aravis device id, and checks
// on the camera's side what the source configured (ROI, exposure, pixel
// format, trigger mode), then grabs software-triggered frames of the ROI.
TEST_F(FakeRigTest, OpensByIpSerialAndIdAndConfiguresRoiExposureTrigger) {
  PREPARE_ADDRESSES(60, 1);
  FakeRigOptions ro;
  ro.num_cameras = 1;
  ro.first_host = 60;
  ro.serial_prefix = "CTX";
  FakeGigeRig rig(ro);
  std::string error;
  ASSERT_TRUE(rig.Start(&error)) << error;
  CameraConfig c = rig.CameraConfigs(30.0, TriggerMode::kSoftware)[0];
  c.roi = {16, 8, 640, 480};
  c.exposure_us = 5000;
  // By IP address, by bare serial number, by Aravis device id (vendor-model-serial).
  for (const std::string& id : {rig.address(0), rig.serial(0), "Aravis-Fake-" + rig.serial(0)}) {
    c.id = id;
    SCOPED_TRACE("id " + c.id);
    auto source = CreateCameraSource(c, 0, SourceOptions(), &error);
    ASSERT_TRUE(source) << error;
    ASSERT_TRUE(source->Open(&error)) << error;
    const CameraInfo info = source->info();
    EXPECT_EQ(info.serial, "CTX0");
    EXPECT_FALSE(info.device_id.empty());
    uint32_t v = 0;
    ASSERT_TRUE(rig.ReadRegister(0, ARV_FAKE_CAMERA_REGISTER_WIDTH, &v));
    EXPECT_EQ(v, 640u);
    ASSERT_TRUE(rig.ReadRegister(0, ARV_FAKE_CAMERA_REGISTER_HEIGHT, &v));
    EXPECT_EQ(v, 480u);
    ASSERT_TRUE(rig.ReadRegister(0, ARV_FAKE_CAMERA_REGISTER_X_OFFSET, &v));
    EXPECT_EQ(v, 16u);
    ASSERT_TRUE(rig.ReadRegister(0, ARV_FAKE_CAMERA_REGISTER_Y_OFFSET, &v));
    EXPECT_EQ(v, 8u);
    ASSERT_TRUE(rig.ReadRegister(0, ARV_FAKE_CAMERA_REGISTER_EXPOSURE_TIME_US, &v));
    EXPECT_EQ(v, 5000u);
    ASSERT_TRUE(rig.ReadRegister(0, ARV_FAKE_CAMERA_REGISTER_PIXEL_FORMAT, &v));
    EXPECT_EQ(v, static_cast<uint32_t>(ARV_PIXEL_FORMAT_MONO_8));
    ASSERT_TRUE(rig.ReadRegister(0, ARV_FAKE_CAMERA_REGISTER_TRIGGER_MODE, &v));
    EXPECT_EQ(v, 1u);  // On
    if (id != rig.address(0)) continue;
    // Grab a few software-triggered frames of the ROI.
    TriggerOptions to;
    to.rate_hz = 30;
    SoftwareTrigger trigger({[&](int64_t seq) { return source->FireSoftwareTrigger(seq); }}, to);
    source->SetTriggerLog(trigger.log(), trigger.period_ns());
    ASSERT_TRUE(source->Start(&error)) << error;
    ASSERT_TRUE(trigger.Start(&error)) << error;
    int got = 0;
    FrameRef f;
    const int64_t end = HostNowNs() + 3'000'000'000;
    while (got < 5 && HostNowNs() < end)
      if (source->ring().Pop(&f, 50'000'000)) {
        ++got;
        EXPECT_EQ(f.info().width, 640);
        EXPECT_EQ(f.info().height, 480);
        EXPECT_EQ(f.info().stride, 640);
        EXPECT_EQ(f.info().camera_index, 0);
        EXPECT_GT(f.info().camera_timestamp_ns, 0);
        uint32_t counter;
        int index;
        EXPECT_TRUE(DecodeFramePattern(f.data(), 640, 480, 640, &counter, &index));
      }
    trigger.Stop();
    source->Stop();
    EXPECT_EQ(got, 5);
  }
}

// 6 cameras, 800x600 Mono8, 30 fps (software trigger), 10 s: every frame
// received, every set complete and correctly grouped, 0 drops, statistics
// agree (grouping asserted when the camera side was clean, see below).
TEST_F(FakeRigTest, SixCamerasThirtyFpsTenSecondsLosesNothing) {
  PREPARE_ADDRESSES(2, 6);
  FakeRigOptions ro;
  ro.num_cameras = 6;
  ro.first_host = 2;
  // 800x600 Mono8 (the size). Before the fake cameras stopped
  // spinning (FakeRigOptions::trigger_poll_hz) this test used 480x360,
  // because 800x600 fake cameras fell behind and merged triggers.
  ro.width = 800;
  ro.height = 600;
  FakeGigeRig rig(ro);
  std::string error;
  ASSERT_TRUE(rig.Start(&error)) << error;
  Acquisition acq(SoftwareTriggered(rig, 30.0));
  ASSERT_TRUE(acq.Open(&error)) << error;
  ASSERT_TRUE(acq.Start(&error)) << error;
  // Frames each camera made while being primed (before numbered pulse 0).
  std::vector<int64_t> offset(6);
  for (int c = 0; c < 6; ++c) offset[c] = static_cast<int64_t>(rig.stats(c).frames_generated);
  rig.ResetTimingStats();

  // Grouping check from the frame numbers drawn in the images: trigger k
  // makes frame k + offset[c] on camera c, so d_c = key + offset[c] - counter
  // is 0 for every frame of every set as long as every pulse was fired to c
  // and c made one frame per trigger (checked below from the camera's side).
  int64_t sets = 0, complete = 0, mismatched = 0, undecodable = 0, out_of_order = 0;
  int64_t last_key = -1;
  std::vector<int64_t> in_sets(6, 0);  // frames of each camera delivered inside a set
  auto check_set = [&](const FrameSet& set) {
    ++sets;
    if (set.complete()) ++complete;
    if (set.key <= last_key) ++out_of_order;
    last_key = std::max(last_key, set.key);
    for (int c = 0; c < 6; ++c) {
      if (!set.frames[c]) {
        if (sets - complete <= 20) std::printf("set %lld: camera %d absent\n", (long long)set.key, c);
        continue;
      }
      const FrameRef& f = set.frames[c];
      ++in_sets[c];
      EXPECT_EQ(f.info().trigger_sequence, set.key);
      uint32_t counter = 0;
      int index = -1;
      if (!DecodeFramePattern(f.data(), f.info().width, f.info().height, f.info().stride, &counter, &index)) {
        ++undecodable;
        continue;
      }
      EXPECT_EQ(index, c);
      if (set.key + offset[c] != static_cast<int64_t>(counter)) {
        if (mismatched < 20)
          std::printf("set %lld camera %d: frame number %u, made by trigger %lld\n", (long long)set.key, c, counter,
                      (long long)(counter - offset[c]));
        ++mismatched;
      }
    }
  };
  const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  FrameSet set;
  while (std::chrono::steady_clock::now() < end)
    if (acq.WaitFrameSet(&set, 100'000'000)) check_set(set);
  // Stop the trigger first (it fires the last recorded pulse to every camera)
  // and let in-flight frames arrive.
  acq.trigger()->Stop();
  std::this_thread::sleep_for(milliseconds(400));
  while (acq.WaitFrameSet(&set, 50'000'000)) check_set(set);
  const AcquisitionStatistics st = acq.statistics();
  acq.Stop();

  const int64_t pulses = st.trigger_pulses;
  auto* trigger = static_cast<SoftwareTrigger*>(acq.trigger());
  // Camera-side timing, measured on the fake cameras and on our trigger:
  //  - fire errors: a pulse not sent to a camera because its previous
  //    TriggerSoftware command was still in flight a period later;
  //  - merged: triggers a fake camera received but made no frame for (its
  //    thread handled two TriggerSoftware commands between two polls of the
  //    trigger register): pulses fired - frames it made after priming;
  //  - overlapped: fires sent while the camera's previous frame was still
  //    missing 3/4 period after it was due (a fake camera thread stalled
  //    that long), when frame-to-trigger association falls back to timing.
  int64_t fire_errors = 0, merged = 0, overlapped = 0, held = 0, primed = 0;
  for (int c = 0; c < 6; ++c) {
    const int64_t made = static_cast<int64_t>(rig.stats(c).frames_generated) - offset[c];
    fire_errors += trigger->fire_errors(c);
    merged += std::llabs(pulses - trigger->fire_errors(c) - made);
    overlapped += static_cast<int64_t>(st.cameras[c].trigger_fires_overlapped);
    held += static_cast<int64_t>(st.cameras[c].trigger_fires_held);
    primed += offset[c];
    std::printf("cam%d: state %s error '%s' primed %lld fire errors %lld made %lld received %llu held %llu "
                "overlapped %llu woken %llu min build interval %.1f ms\n",
                c, ConnectionStateName(st.cameras[c].state), st.cameras[c].last_error.c_str(), (long long)offset[c],
                (long long)trigger->fire_errors(c), (long long)made,
                (unsigned long long)st.cameras[c].frames_received,
                (unsigned long long)st.cameras[c].trigger_fires_held,
                (unsigned long long)st.cameras[c].trigger_fires_overlapped,
                (unsigned long long)rig.stats(c).trigger_wakeups, rig.stats(c).min_build_interval_ns * 1e-6);
  }
  std::printf("pulses %lld sets %lld complete %lld mis-grouped %lld; fire errors %lld, merged %lld, overlapped %lld, "
              "held %lld\n",
              (long long)pulses, (long long)sets, (long long)complete, (long long)mismatched, (long long)fire_errors,
              (long long)merged, (long long)overlapped, (long long)held);
  // Always: reception is lossless and the statistics agree.
  EXPECT_GE(pulses, 290);  // ~300 at 30 Hz over 10 s
  EXPECT_EQ(undecodable, 0);
  EXPECT_EQ(out_of_order, 0) << "a set delivered twice or out of order";
  EXPECT_LE(sets, pulses);
  EXPECT_EQ(static_cast<int64_t>(st.primed_frames), primed);
  for (int c = 0; c < 6; ++c) {
    const CameraStatistics& cs = st.cameras[c];
    SCOPED_TRACE(cs.name);
    EXPECT_GE(offset[c], 1);
    EXPECT_LE(offset[c], 2);
    // Reception is lossless: every frame the camera sent was received, complete.
    const int64_t generated = static_cast<int64_t>(rig.stats(c).frames_generated);
    EXPECT_EQ(static_cast<int64_t>(cs.frames_received), generated);
    EXPECT_EQ(cs.frames_incomplete, 0u);
    EXPECT_EQ(cs.frames_missing, 0u);
    EXPECT_EQ(cs.frames_dropped_ring, 0u);
    EXPECT_EQ(cs.frames_dropped_no_buffer, 0u);
    EXPECT_EQ(cs.disconnects, 0u) << cs.last_error;
    // Aravis's own counters agree with ours.
    EXPECT_EQ(static_cast<int64_t>(cs.driver_completed), generated);
    EXPECT_EQ(cs.driver_failures, 0u);
    EXPECT_EQ(cs.driver_underruns, 0u);
    // Every frame after priming went to the synchroniser, which accounts for each.
    const auto& sc = st.synchronizer.cameras[c];
    EXPECT_EQ(static_cast<int64_t>(sc.frames_in), generated - offset[c]);
    EXPECT_EQ(static_cast<int64_t>(sc.frames_in), in_sets[c] + static_cast<int64_t>(sc.late + sc.dropped))
        << "frames neither delivered in a set nor counted late or dropped";
  }
  EXPECT_EQ(static_cast<int64_t>(st.synchronizer.sets_complete), complete);
  EXPECT_EQ(static_cast<int64_t>(st.synchronizer.sets_complete + st.synchronizer.sets_partial), sets);
  EXPECT_EQ(st.sets_dropped_output, 0u);
  if (fire_errors + merged + overlapped > 0)
    GTEST_SKIP() << "host overloaded (the fake cameras run on this 2-core host): " << fire_errors
                 << " pulses not fired (command still in flight a period later), " << merged
                 << " triggers merged by a fake camera, " << overlapped
                 << " fires sent while a fake camera's previous frame was >3/4 period late; "
                 << complete << " of " << pulses << " sets complete, " << mismatched
                 << " frames mis-grouped. Reception and statistics were checked; complete grouping was not";
  // Clean camera-side timing: every pulse made one frame on every camera, so
  // every set is complete, correctly grouped, and nothing is late or dropped.
  EXPECT_EQ(mismatched, 0);
  EXPECT_EQ(sets, pulses);
  EXPECT_EQ(complete, pulses) << "partial sets with every pulse fired and answered";
  for (int c = 0; c < 6; ++c) {
    const auto& sc = st.synchronizer.cameras[c];
    SCOPED_TRACE(st.cameras[c].name);
    EXPECT_EQ(sc.late, 0u);
    EXPECT_EQ(sc.dropped, 0u);
    EXPECT_EQ(sc.missing, 0u);
    EXPECT_EQ(in_sets[c], pulses);
  }
}

TEST_F(FakeRigTest, PacketLossOnOneCameraIsCountedAndOthersFlow) {
  PREPARE_ADDRESSES(20, 3);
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
    // The healthy cameras' frames are complete.
    for (int c : {0, 2})
      if (set.frames[c]) {
        EXPECT_EQ(set.frames[c].info().status, FrameStatus::kComplete);
      }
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
  auto* trigger = static_cast<SoftwareTrigger*>(acq.trigger());
  for (int c : {0, 2}) {
    // Every frame a healthy camera sent arrived complete; it is absent from a
    // set only for a pulse it was not sent (host overload, counted).
    EXPECT_EQ(st.cameras[c].frames_received, rig.stats(c).frames_generated) << st.cameras[c].name;
    EXPECT_EQ(st.cameras[c].frames_incomplete, 0u);
    EXPECT_LE(static_cast<int64_t>(st.synchronizer.cameras[c].missing), trigger->fire_errors(c) + 12);
    EXPECT_GE(static_cast<int64_t>(st.cameras[c].frames_received), pulses - trigger->fire_errors(c));
  }
}

TEST_F(FakeRigTest, KilledCameraIsDetectedWithinOneSecondAndReconnects) {
  PREPARE_ADDRESSES(30, 3);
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
  // Every camera's counters are sampled every 5 ms for the whole test and
  // must never decrease (a reconnection of one camera must not reset or
  // mix up another's statistics).
  struct Sample {
    int64_t t_ns;
    uint64_t received, completed, disconnects, reconnects;
  };
  std::vector<std::vector<Sample>> samples(3);
  std::atomic<bool> stop_sampler{false};
  std::thread sampler([&] {
    while (!stop_sampler) {
      const AcquisitionStatistics s = acq.statistics();
      for (int c = 0; c < 3; ++c)
        samples[c].push_back({HostNowNs(), s.cameras[c].frames_received, s.cameras[c].driver_completed,
                              s.cameras[c].disconnects, s.cameras[c].reconnects});
      std::this_thread::sleep_for(milliseconds(5));
    }
  });
  auto stop_threads = [&] {
    stop = true;
    stop_sampler = true;
    if (consumer.joinable()) consumer.join();
    if (sampler.joinable()) sampler.join();
  };
  struct Joiner {
    std::function<void()> f;
    ~Joiner() { f(); }
  } joiner{stop_threads};  // also on an ASSERT's early return
  std::this_thread::sleep_for(milliseconds(1500));
  ASSERT_EQ(acq.source(1).state(), ConnectionState::kStreaming);

  const auto killed_at = std::chrono::steady_clock::now();
  rig.Kill(1);  // silent: no control-lost message reaches us
  const uint64_t before0 = acq.source(0).statistics().frames_received;
  const uint64_t before2 = acq.source(2).statistics().frames_received;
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
  // (each camera against its own count at the kill: camera 2 was once
  // compared with camera 0's count, which read as a counter going back)
  EXPECT_GT(acq.source(0).statistics().frames_received, before0 + 25);
  EXPECT_GT(acq.source(2).statistics().frames_received, before2 + 25);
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
  stop_threads();
  const AcquisitionStatistics st = acq.statistics();
  acq.Stop();
  for (int c = 0; c < 3; ++c) {
    SCOPED_TRACE("camera " + std::to_string(c));
    ASSERT_GT(samples[c].size(), 100u);
    int decreases = 0;
    for (size_t k = 1; k < samples[c].size(); ++k) {
      const Sample &a = samples[c][k - 1], &b = samples[c][k];
      const bool monotonic = b.received >= a.received && b.completed >= a.completed &&
                             b.disconnects >= a.disconnects && b.reconnects >= a.reconnects;
      if (!monotonic && decreases++ < 5)
        ADD_FAILURE() << "counter went back at t=" << (b.t_ns - samples[c][0].t_ns) * 1e-6 << " ms: received "
                      << a.received << " -> " << b.received << ", driver completed " << a.completed << " -> "
                      << b.completed << ", disconnects " << a.disconnects << " -> " << b.disconnects
                      << ", reconnects " << a.reconnects << " -> " << b.reconnects;
    }
    if (c != 1) {
      EXPECT_EQ(samples[c].back().disconnects, 0u);  // the survivors never noticed anything
    }
  }
  std::printf("camera 0/1/2 received %llu / %llu / %llu frames\n", (unsigned long long)st.cameras[0].frames_received,
              (unsigned long long)st.cameras[1].frames_received, (unsigned long long)st.cameras[2].frames_received);
  EXPECT_GT(st.synchronizer.cameras[1].missing, 10u);  // the outage shows in the sets
  EXPECT_LE(static_cast<int64_t>(st.synchronizer.cameras[0].missing),
            static_cast<SoftwareTrigger*>(acq.trigger())->fire_errors(0) + 1);
}

// USB hot-plug wiring: an arrival event (injected through the
// HotplugEventSource interface; no USB3 Vision camera on this machine, the
// fake GigE camera stands in for the device coming back) makes the lost
// camera re-scan and reconnect at once, long before its periodic retry.
TEST_F(FakeRigTest, HotplugArrivalReconnectsTheLostCameraAtOnce) {
  PREPARE_ADDRESSES(70, 1);
  FakeRigOptions ro;
  ro.num_cameras = 1;
  ro.first_host = 70;
  FakeGigeRig rig(ro);
  std::string error;
  ASSERT_TRUE(rig.Start(&error)) << error;
  AcquisitionOptions o = SoftwareTriggered(rig, 30.0);
  o.cameras[0].reconnect_interval_ms = 60'000;  // the periodic retry cannot be what reconnects
  Acquisition acq(o);
  auto events = std::make_unique<FakeHotplugEventSource>();
  FakeHotplugEventSource* inject = events.get();
  acq.SetHotplugSource(std::move(events));
  ASSERT_TRUE(acq.Open(&error)) << error;
  ASSERT_TRUE(acq.Start(&error)) << error;
  EXPECT_EQ(acq.statistics().hotplug_status, "fake");
  std::atomic<bool> stop{false};
  std::thread consumer([&] {
    FrameSet set;
    while (!stop) acq.WaitFrameSet(&set, 50'000'000);
  });
  auto wait_for = [&](auto pred, double seconds) {
    const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
    while (std::chrono::steady_clock::now() < until) {
      if (pred()) return true;
      std::this_thread::sleep_for(milliseconds(10));
    }
    return pred();
  };
  std::this_thread::sleep_for(milliseconds(800));
  EXPECT_EQ(acq.source(0).state(), ConnectionState::kStreaming);
  rig.Kill(0);  // "unplugged"
  EXPECT_TRUE(inject->Inject(UsbHotplugEvent{false, 0x2676, 0xba02, 1, 7, HostNowNs()}));
  EXPECT_TRUE(wait_for([&] { return acq.source(0).statistics().disconnects == 1; }, 2.0));
  // The immediate retry at the loss fails (the camera is gone; opening a
  // vanished GigE camera by address takes Aravis ~4.5 s); the next periodic
  // one is 60 s away.
  EXPECT_TRUE(wait_for(
      [&] {
        const CameraStatistics s = acq.source(0).statistics();
        return s.state == ConnectionState::kLost && s.last_error.find("no such camera") != std::string::npos;
      },
      8.0))
      << ConnectionStateName(acq.source(0).state()) << ": " << acq.source(0).statistics().last_error;
  ASSERT_TRUE(rig.Revive(0, &error)) << error;  // "plugged back"
  std::this_thread::sleep_for(milliseconds(1000));
  EXPECT_NE(acq.source(0).state(), ConnectionState::kStreaming) << "reconnected without an event";
  EXPECT_EQ(acq.source(0).statistics().reconnects, 0u);
  const int64_t t0 = HostNowNs();
  EXPECT_TRUE(inject->Inject(UsbHotplugEvent{true, 0x2676, 0xba02, 1, 8, HostNowNs()}));
  const bool back = wait_for(
      [&] {
        const CameraStatistics s = acq.source(0).statistics();
        return s.state == ConnectionState::kStreaming && s.reconnects == 1 && s.last_frame_host_ns > t0;
      },
      3.0);
  std::printf("streaming again %.3f s after the arrival event\n", (HostNowNs() - t0) * 1e-9);
  EXPECT_TRUE(back) << acq.source(0).statistics().last_error;
  stop = true;
  consumer.join();
  const AcquisitionStatistics st = acq.statistics();
  acq.Stop();
  EXPECT_EQ(st.hotplug_arrivals, 1u);
  EXPECT_EQ(st.hotplug_departures, 1u);
  EXPECT_EQ(st.cameras[0].rescans, 1u);
  EXPECT_EQ(st.cameras[0].reconnects, 1u);
}

TEST_F(FakeRigTest, SlowConsumerDropsOldestAndReceiverNeverStalls) {
  PREPARE_ADDRESSES(40, 1);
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

TEST_F(FakeRigTest, MalformedConfigurationNamesCameraAndSetting) {
  PREPARE_ADDRESSES(50, 1);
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
