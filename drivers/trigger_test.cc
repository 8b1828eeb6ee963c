// Tests of the triggers and of trigger numbering. The GPIO trigger runs on a
// FakeGpioOutputLine behind the same GpioOutputLine interface as the real
// libgpiod 1.6 GpiodOutputLine (this machine has no GPIO chip and no
// gpio-mockup / gpio-sim module; the real line is only checked to fail
// cleanly). A test camera source stands in for a hardware-triggered camera:
// it "exposes" a frame on every rising edge of the fake line.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <deque>
#include <mutex>
#include <thread>

#include "drivers/camera_source.h"
#include "drivers/trigger.h"

namespace conetrack::drivers {
namespace {

using std::chrono::milliseconds;

// A CameraSource without a device: exposes the protected trigger association
// so that tests can play the role of a receive thread.
class TestSource : public CameraSource {
 public:
  explicit TestSource(TriggerMode mode) : CameraSource(MakeConfig(mode), 0) {}
  static CameraConfig MakeConfig(TriggerMode mode) {
    CameraConfig c;
    c.name = "test";
    c.driver = DriverKind::kSynthetic;
    c.trigger_mode = mode;
    return c;
  }
  bool Open(std::string*) override { return true; }
  bool Start(std::string*) override { return true; }
  void Stop() override {}
  CameraStatistics statistics() const override { return {}; }
  ConnectionState state() const override { return ConnectionState::kStreaming; }
  CameraInfo info() const override { return {}; }
  bool FireSoftwareTrigger(int64_t sequence) override {
    NoteTriggerFired(sequence);
    return true;
  }
  int64_t FrameArrived(int64_t host_ns, uint64_t skipped = 0) { return TriggerSequenceFor(host_ns, skipped); }
  int64_t FrameArrivedWithStamp(int64_t host_ns, int64_t camera_ns) { return TriggerSequenceFor(host_ns, 0, camera_ns); }
  // A fire recorded at an explicit host time (tests of the camera-clock match).
  void FireAt(int64_t sequence) { NoteTriggerFired(sequence); }
  void Withdraw(int64_t sequence) { WithdrawTriggerFired(sequence); }
  bool Await(int64_t timeout_ns) { return AwaitOutstandingFrame(timeout_ns); }
};

TEST(TriggerLog, SequenceForArrival) {
  TriggerLog log(8);
  for (int k = 0; k < 20; ++k) log.Record(k, 1000 + k * 100);
  EXPECT_EQ(log.count(), 20);
  EXPECT_EQ(log.Last().sequence, 19);
  EXPECT_EQ(log.SequenceForArrival(1000 + 15 * 100 + 30, 80), 15);
  EXPECT_EQ(log.SequenceForArrival(1000 + 15 * 100 + 90, 80), -1);  // too long after any pulse
  EXPECT_EQ(log.SequenceForArrival(1000 + 19 * 100 + 5, 80), 19);
  EXPECT_EQ(log.SequenceForArrival(500, 1'000'000), -1);  // before every remembered pulse
  const auto snap = log.Snapshot();
  ASSERT_EQ(snap.size(), 8u);  // bounded
  EXPECT_EQ(snap.front().sequence, 12);
  EXPECT_EQ(snap.back().sequence, 19);
}

TEST(TriggerOptions, Validation) {
  TriggerOptions o;
  std::string e;
  EXPECT_TRUE(o.IsValid(&e));
  o.rate_hz = 0;
  EXPECT_FALSE(o.IsValid(&e));
  EXPECT_NE(e.find("rate_hz"), std::string::npos) << e;
  o.rate_hz = 100;
  o.pulse_width_us = 20000;  // 20 ms at 10 ms period
  EXPECT_FALSE(o.IsValid(&e));
  EXPECT_NE(e.find("pulse_width_us"), std::string::npos) << e;
}

TEST(GpioTrigger, NumberedPulseTrainOnFakeLine) {
  auto line = std::make_unique<FakeGpioOutputLine>();
  FakeGpioOutputLine* fake = line.get();
  TriggerOptions o;
  o.rate_hz = 200;
  o.pulse_width_us = 1000;
  o.realtime_priority = false;
  GpioTrigger trigger(std::move(line), o);
  std::string error;
  ASSERT_TRUE(trigger.Start(&error)) << error;
  EXPECT_TRUE(fake->is_open());
  std::this_thread::sleep_for(milliseconds(300));
  trigger.Stop();
  EXPECT_FALSE(trigger.running());
  const auto t = fake->transitions();
  const auto pulses = trigger.log()->Snapshot();
  ASSERT_GE(pulses.size(), 10u);
  EXPECT_EQ(trigger.pulses_emitted(), static_cast<int64_t>(pulses.size()));
  // Initial low, then (high, low) per pulse, and low after Stop.
  ASSERT_GE(t.size(), 2 * pulses.size() + 1);
  EXPECT_EQ(t.front().value, 0);
  EXPECT_EQ(t.back().value, 0);
  std::vector<int64_t> rises, falls;
  for (size_t i = 1; i < t.size(); ++i) {
    if (t[i].value == 1) {
      EXPECT_EQ(t[i - 1].value, 0) << "two rising edges in a row";
      rises.push_back(t[i].host_ns);
    } else if (t[i - 1].value == 1) {
      falls.push_back(t[i].host_ns);
    }
  }
  ASSERT_EQ(rises.size(), pulses.size());
  for (size_t k = 0; k < pulses.size(); ++k) {
    EXPECT_EQ(pulses[k].sequence, static_cast<int64_t>(k));  // numbered 0, 1, 2, ... without gaps
    // Logged at the rising edge (just before the line write).
    EXPECT_LE(pulses[k].host_ns, rises[k]);
    EXPECT_LT(rises[k] - pulses[k].host_ns, 5'000'000);
    // Every pulse goes low again after it went high.
    if (k < falls.size()) {
      EXPECT_GT(falls[k], rises[k]);
    }
  }
  EXPECT_EQ(trigger.line_errors(), 0);
  // Numbering continues after a restart.
  ASSERT_TRUE(trigger.Start(&error)) << error;
  std::this_thread::sleep_for(milliseconds(50));
  trigger.Stop();
  const auto more = trigger.log()->Snapshot();
  ASSERT_GT(more.size(), pulses.size());
  EXPECT_EQ(more[pulses.size()].sequence, static_cast<int64_t>(pulses.size()));
}

TEST(GpioTrigger, LineFaultsAreCountedNotFatal) {
  auto line = std::make_unique<FakeGpioOutputLine>();
  FakeGpioOutputLine* fake = line.get();
  TriggerOptions o;
  o.rate_hz = 500;
  o.pulse_width_us = 200;
  o.realtime_priority = false;
  GpioTrigger trigger(std::move(line), o);
  std::string error;
  fake->set_fail(true);
  EXPECT_FALSE(trigger.Start(&error));  // cannot even drive it low: a clear error
  EXPECT_NE(error.find("fake GPIO line"), std::string::npos) << error;
  fake->set_fail(false);
  ASSERT_TRUE(trigger.Start(&error)) << error;
  std::this_thread::sleep_for(milliseconds(30));
  fake->set_fail(true);
  std::this_thread::sleep_for(milliseconds(30));
  fake->set_fail(false);
  trigger.Stop();
  EXPECT_GT(trigger.line_errors(), 0);
  EXPECT_GT(trigger.pulses_emitted(), 5);  // pulses kept being numbered
}

TEST(GpiodOutputLine, MissingChipGivesAClearError) {
  // Real libgpiod code; no GPIO chip on this machine (or not this one).
  GpiodOutputLine line("gpiochip-conetrack-none", 17);
  std::string error;
  EXPECT_FALSE(line.Open(&error));
  EXPECT_NE(error.find("gpiochip-conetrack-none"), std::string::npos) << error;
  EXPECT_NE(error.find("gpiodetect"), std::string::npos) << error;
  EXPECT_FALSE(line.SetValue(1));
  EXPECT_EQ(line.description(), "gpiochip-conetrack-none line 17");
  GpiodEdgeMonitor monitor("gpiochip-conetrack-none", 3);
  EXPECT_FALSE(monitor.Start(&error));
  EXPECT_NE(error.find("gpiochip-conetrack-none"), std::string::npos) << error;
  // And a GPIO trigger on it fails at Start with that message.
  TriggerOptions o;
  o.realtime_priority = false;
  GpioTrigger trigger(std::make_unique<GpiodOutputLine>("gpiochip-conetrack-none", 17), o);
  EXPECT_FALSE(trigger.Start(&error));
  EXPECT_NE(error.find("GPIO trigger"), std::string::npos) << error;
}

// Hardware-trigger path end to end without hardware: the fake line's rising
// edges "expose" frames of a simulated camera, which arrive some time later;
// the source numbers them from the trigger log and frame-counter continuity.
TEST(HardwareTrigger, FramesGetTheirPulseNumberFromTheFakeLine) {
  auto line = std::make_unique<FakeGpioOutputLine>();
  FakeGpioOutputLine* fake = line.get();
  TriggerOptions o;
  o.rate_hz = 100;
  o.pulse_width_us = 500;
  o.realtime_priority = false;
  GpioTrigger trigger(std::move(line), o);
  TestSource camera(TriggerMode::kHardware);
  camera.SetTriggerLog(trigger.log(), trigger.period_ns());

  // Edges are queued by the line callback; a "camera thread" turns each into a
  // frame 2 ms later (exposure + readout), skipping the 10th exposure (a frame
  // lost in transport: the camera's frame counter jumps by 2).
  std::mutex m;
  std::deque<int64_t> edges;
  fake->set_on_transition([&](int value, int64_t host_ns) {
    if (value != 1) return;
    std::lock_guard<std::mutex> lock(m);
    edges.push_back(host_ns);
  });
  std::atomic<bool> stop{false};
  std::vector<int64_t> numbers;
  std::vector<int> exposure_index;
  std::thread cam([&] {
    int exposure = 0;
    uint64_t skipped = 0;
    while (!stop) {
      int64_t edge = -1;
      {
        std::lock_guard<std::mutex> lock(m);
        if (!edges.empty()) {
          edge = edges.front();
          edges.pop_front();
        }
      }
      if (edge < 0) {
        std::this_thread::sleep_for(std::chrono::microseconds(200));
        continue;
      }
      while (HostNowNs() < edge + 2'000'000) std::this_thread::sleep_for(std::chrono::microseconds(100));
      if (exposure == 9) {
        ++skipped;
        ++exposure;
        continue;
      }
      numbers.push_back(camera.FrameArrived(HostNowNs(), skipped));
      exposure_index.push_back(exposure);
      skipped = 0;
      ++exposure;
    }
  });
  std::string error;
  ASSERT_TRUE(trigger.Start(&error)) << error;
  std::this_thread::sleep_for(milliseconds(250));
  trigger.Stop();
  std::this_thread::sleep_for(milliseconds(20));
  stop = true;
  cam.join();
  ASSERT_GE(numbers.size(), 10u);
  for (size_t i = 0; i < numbers.size(); ++i)
    EXPECT_EQ(numbers[i], exposure_index[i]) << "frame " << i << " got the number of another pulse";
  EXPECT_EQ(std::count(exposure_index.begin(), exposure_index.end(), 9), 0);
}

TEST(SoftwareTrigger, EveryFunctionGetsEveryNumberInOrder) {
  std::mutex m;
  std::vector<std::vector<int64_t>> seen(3);
  std::vector<SoftwareTrigger::FireFn> fire;
  for (int i = 0; i < 3; ++i)
    fire.push_back([&, i](int64_t s) {
      std::lock_guard<std::mutex> lock(m);
      seen[i].push_back(s);
      return i != 2;  // camera 2's control channel fails every time
    });
  TriggerOptions o;
  o.rate_hz = 100;
  o.realtime_priority = false;
  SoftwareTrigger trigger(std::move(fire), o);
  EXPECT_STREQ(trigger.kind(), "software");
  std::string error;
  ASSERT_TRUE(trigger.Start(&error)) << error;
  std::this_thread::sleep_for(milliseconds(200));
  trigger.Stop();
  const int64_t n = trigger.pulses_emitted();
  ASSERT_GE(n, 5);
  std::lock_guard<std::mutex> lock(m);
  for (int i = 0; i < 3; ++i) {
    // Each worker fires the pulses in order; a pulse it was too busy for is
    // skipped and counted as a fire error (never fired late, never twice).
    for (size_t k = 1; k < seen[i].size(); ++k) EXPECT_GT(seen[i][k], seen[i][k - 1]);
    const int64_t skipped = n - static_cast<int64_t>(seen[i].size());
    EXPECT_GE(skipped, 0);
    // Stop fires the last recorded pulse too: every pulse in the log was
    // fired to every function or counted.
    if (i < 2) {
      EXPECT_EQ(trigger.fire_errors(i), skipped);
    }
    ASSERT_FALSE(seen[i].empty());
    EXPECT_EQ(seen[i].back(), n - 1) << "the last pulse was not fired at Stop";
  }
  EXPECT_EQ(trigger.fire_errors(2), n);  // every fire of camera 2 failed
  EXPECT_GE(trigger.fire_errors(2), static_cast<int64_t>(seen[2].size()));  // each failed fire counted
}

TEST(SoftwareTrigger, FrameGetsTheSequenceOfItsFire) {
  TestSource camera(TriggerMode::kSoftware);
  camera.SetTriggerLog(std::make_shared<TriggerLog>(), 10'000'000);
  const int64_t t = HostNowNs();
  camera.FireSoftwareTrigger(0);
  camera.FireSoftwareTrigger(1);
  EXPECT_EQ(camera.FrameArrived(t + 1'000'000), 0);
  EXPECT_EQ(camera.FrameArrived(t + 2'000'000), 1);
  // A fire whose command failed is withdrawn and numbers nothing.
  camera.FireSoftwareTrigger(2);
  camera.Withdraw(2);
  camera.FireSoftwareTrigger(3);
  EXPECT_EQ(camera.FrameArrived(HostNowNs()), 3);
  // A frame lost in transport (the frame counter skipped one): the next frame
  // belongs to the fire after the lost one.
  camera.FireSoftwareTrigger(4);
  camera.FireSoftwareTrigger(5);
  EXPECT_EQ(camera.FrameArrived(HostNowNs(), /*skipped=*/1), 5);
  camera.ResetTriggerAssociation();
  camera.FireSoftwareTrigger(6);
  EXPECT_EQ(camera.FrameArrived(HostNowNs()), 6);
}

TEST(SoftwareTrigger, HandshakeHoldsTheNextFireUntilTheFrameArrived) {
  TestSource camera(TriggerMode::kSoftware);
  camera.SetTriggerLog(std::make_shared<TriggerLog>(), 10'000'000);
  EXPECT_TRUE(camera.Await(0));  // nothing outstanding: not held
  EXPECT_EQ(camera.trigger_fires_held(), 0u);
  camera.FireSoftwareTrigger(0);
  // The frame of fire 0 arrives 20 ms later, from another thread: the
  // waiting fire is released then, well before its 2 s limit.
  std::thread receiver([&] {
    std::this_thread::sleep_for(milliseconds(20));
    EXPECT_EQ(camera.FrameArrived(HostNowNs()), 0);
  });
  const int64_t t0 = HostNowNs();
  EXPECT_TRUE(camera.Await(2'000'000'000));
  const int64_t waited = HostNowNs() - t0;
  receiver.join();
  EXPECT_GE(waited, 15'000'000);
  EXPECT_LT(waited, 1'000'000'000);
  EXPECT_EQ(camera.trigger_fires_held(), 1u);
  EXPECT_EQ(camera.trigger_fires_overlapped(), 0u);
  // A frame that never comes: the fire is let through after the limit and
  // counted as overlapped.
  camera.FireSoftwareTrigger(1);
  EXPECT_FALSE(camera.Await(5'000'000));
  EXPECT_EQ(camera.trigger_fires_held(), 2u);
  EXPECT_EQ(camera.trigger_fires_overlapped(), 1u);
  // A withdrawn fire (command failed) releases the hold as well.
  camera.ResetTriggerAssociation();
  camera.FireSoftwareTrigger(2);
  std::thread withdraw([&] {
    std::this_thread::sleep_for(milliseconds(10));
    camera.Withdraw(2);
  });
  EXPECT_TRUE(camera.Await(2'000'000'000));
  withdraw.join();
}

TEST(SoftwareTrigger, CameraClockMatchSkipsMergedFiresDespiteLateArrival) {
  // Fires every 10 ms; the camera made frames for fires 0, 1, 3 and 4 (it
  // merged fire 2), and the frames arrive 35 ms (3.5 periods) late, so
  // arrival time alone cannot tell which fire made which frame.
  TestSource camera(TriggerMode::kSoftware);
  camera.SetTriggerLog(std::make_shared<TriggerLog>(), 10'000'000);
  std::vector<int64_t> fire_ns;
  for (int k = 0; k < 5; ++k) {
    fire_ns.push_back(HostNowNs());
    camera.FireAt(k);
    while (HostNowNs() < fire_ns.back() + 10'000'000) std::this_thread::sleep_for(std::chrono::microseconds(200));
  }
  // Camera clock: another origin, exposure 0.3 ms after each fire it acted on.
  const int64_t cam0 = 777'000'000'000;
  auto stamp = [&](int k) { return cam0 + (fire_ns[k] - fire_ns[0]) + 300'000; };
  const int64_t late = HostNowNs() + 35'000'000;
  EXPECT_EQ(camera.FrameArrivedWithStamp(late, stamp(0)), 0);
  EXPECT_EQ(camera.FrameArrivedWithStamp(late + 1, stamp(1)), 1);
  EXPECT_EQ(camera.FrameArrivedWithStamp(late + 2, stamp(3)), 3);  // fire 2 made no frame
  EXPECT_EQ(camera.FrameArrivedWithStamp(late + 3, stamp(4)), 4);
}

TEST(FreeRunTrigger, NumbersNothing) {
  FreeRunTrigger trigger;
  std::string error;
  EXPECT_TRUE(trigger.Start(&error));
  EXPECT_TRUE(trigger.running());
  EXPECT_EQ(trigger.period_ns(), 0);
  trigger.Stop();
  EXPECT_EQ(trigger.pulses_emitted(), 0);
  TestSource camera(TriggerMode::kFreeRun);
  EXPECT_EQ(camera.FrameArrived(HostNowNs()), -1);
}

}  // namespace
}  // namespace conetrack::drivers
