// Tests of the camera configuration (parsing, validation, messages that name
// the camera and the setting), the driver factory and the frame-id gap counter.
#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <thread>

#include <nlohmann/json.hpp>

#include "drivers/camera_source.h"
#include "drivers/sources_internal.h"
#include "drivers/usb_hotplug.h"

namespace conetrack::drivers {
namespace {

bool Contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

TEST(CameraConfig, ParsesAFullEntry) {
  const auto j = nlohmann::json::parse(R"({"name": "cam3", "driver": "aravis", "id": "127.0.0.5",
      "pixel_format": "BayerRG8", "roi": [8, 16, 640, 480], "exposure_us": 5000, "gain_db": 3,
      "frame_rate_hz": 60, "trigger": "hardware", "trigger_source": "Line1", "packet_size": 1500,
      "socket_buffer": 1048576, "ring_capacity": 12, "stall_timeout_ms": 400,
      "software_trigger_hold_ms": 0})");
  CameraConfig c;
  std::string e;
  ASSERT_TRUE(ParseCameraConfig(j, "rig.json: cameras[3]", &c, &e)) << e;
  EXPECT_EQ(c.name, "cam3");
  EXPECT_EQ(c.driver, DriverKind::kAravis);
  EXPECT_EQ(c.id, "127.0.0.5");
  EXPECT_EQ(c.pixel_format, PixelFormat::kBayerRG8);
  EXPECT_EQ(c.roi.x, 8);
  EXPECT_EQ(c.roi.height, 480);
  EXPECT_DOUBLE_EQ(c.exposure_us, 5000);
  EXPECT_DOUBLE_EQ(c.frame_rate_hz, 60);
  EXPECT_EQ(c.trigger_mode, TriggerMode::kHardware);
  EXPECT_EQ(c.trigger_source, "Line1");
  EXPECT_EQ(c.packet_size_bytes, 1500);
  EXPECT_EQ(c.ring_capacity, 12);
  EXPECT_EQ(c.pool_size(), c.stream_buffers + 12 + c.downstream_buffers);
  EXPECT_DOUBLE_EQ(c.effective_stall_timeout_ms(), 400);
  EXPECT_DOUBLE_EQ(c.software_trigger_hold_ms, 0);
  EXPECT_DOUBLE_EQ(CameraConfig().software_trigger_hold_ms, -1);  // automatic by default
}

TEST(CameraConfig, MalformedEntriesNameTheCameraAndTheSetting) {
  struct Case {
    const char* json;
    std::vector<std::string> expect;
  };
  const std::vector<Case> cases = {
      {R"({"name": "left", "id": "x", "pixel_format": "RGB8"})", {"rig.json: cameras[0]", "left", "pixel_format 'RGB8'", "Mono8"}},
      {R"({"name": "left", "id": "x", "frame_rate_hz": -5})", {"left", "frame_rate_hz"}},
      {R"({"name": "left", "id": "x", "frame_rate_hz": 1e6})", {"left", "frame_rate_hz", "impossible"}},
      {R"({"name": "left", "id": "x", "exposure_us": 50000, "frame_rate_hz": 30})", {"left", "exposure_us"}},
      {R"({"name": "left", "id": "x", "frobnicate": 1})", {"unknown key 'frobnicate'"}},
      {R"({"name": "left", "id": "x", "roi": [1, 2, 3]})", {"left", "roi"}},
      {R"({"name": "left", "id": "x", "trigger": "sometimes"})", {"left", "trigger 'sometimes'"}},
      {R"({"name": "left", "driver": "v4l2", "id": "x"})", {"left", "driver 'v4l2'"}},
      {R"({"name": "left", "id": "x", "ring_capacity": 0})", {"left", "ring_capacity"}},
      {R"({"name": "left", "id": "x", "packet_size": 100})", {"left", "packet_size"}},
      {R"({"name": "left", "id": "x", "software_trigger_hold_ms": 1e9})", {"left", "software_trigger_hold_ms"}},
      {R"({"name": "left", "driver": "aravis"})", {"left", "id: required"}},
      {R"({"name": "left", "id": "x", "frame_rate_hz": "fast"})", {"rig.json: cameras[0]", "wrong type"}},
      {R"({"id": "x"})", {"'name' is required"}},
      {R"({"name": "v", "driver": "video", "id": "a.avi", "pixel_format": "BayerRG8"})", {"'v'", "pixel_format", "video"}},
  };
  for (const auto& c : cases) {
    CameraConfig config;
    std::string e;
    EXPECT_FALSE(ParseCameraConfig(nlohmann::json::parse(c.json), "rig.json: cameras[0]", &config, &e)) << c.json;
    for (const auto& part : c.expect) EXPECT_TRUE(Contains(e, part)) << c.json << " -> " << e;
  }
}

TEST(CameraConfig, StallTimeoutDefaultsToSixPeriods) {
  CameraConfig c;
  c.frame_rate_hz = 10;
  EXPECT_DOUBLE_EQ(c.effective_stall_timeout_ms(), 600);
  c.frame_rate_hz = 100;
  EXPECT_DOUBLE_EQ(c.effective_stall_timeout_ms(), 500);
}

TEST(CameraConfig, NamesRoundTrip) {
  for (auto k : {DriverKind::kAravis, DriverKind::kDc1394, DriverKind::kVideo, DriverKind::kSynthetic}) {
    DriverKind p;
    ASSERT_TRUE(ParseDriverKind(DriverKindName(k), &p));
    EXPECT_EQ(p, k);
  }
  for (auto m : {TriggerMode::kFreeRun, TriggerMode::kSoftware, TriggerMode::kHardware}) {
    TriggerMode p;
    ASSERT_TRUE(ParseTriggerMode(TriggerModeName(m), &p));
    EXPECT_EQ(p, m);
  }
  for (auto f : {PixelFormat::kMono8, PixelFormat::kBayerRG8, PixelFormat::kBayerGR8, PixelFormat::kBayerGB8,
                 PixelFormat::kBayerBG8}) {
    PixelFormat p;
    ASSERT_TRUE(ParsePixelFormat(PixelFormatName(f), &p));
    EXPECT_EQ(p, f);
  }
  PixelFormat p;
  EXPECT_FALSE(ParsePixelFormat("mono8", &p));  // GenICam names are case-sensitive
}

TEST(CreateCameraSource, ErrorsNameTheCamera) {
  std::string e;
  CameraConfig synth;
  synth.name = "s0";
  synth.driver = DriverKind::kSynthetic;
  EXPECT_FALSE(CreateCameraSource(synth, 0, SourceOptions(), &e));
  EXPECT_TRUE(Contains(e, "'s0'") && Contains(e, "renderer")) << e;

  CameraConfig video;
  video.name = "v0";
  video.driver = DriverKind::kVideo;
  video.id = "/nonexistent/conetrack/video.avi";
  auto source = CreateCameraSource(video, 0, SourceOptions(), &e);
  ASSERT_TRUE(source) << e;
  EXPECT_FALSE(source->Open(&e));
  EXPECT_TRUE(Contains(e, "'v0'") && Contains(e, "/nonexistent/conetrack/video.avi")) << e;

  CameraConfig aravis;
  aravis.name = "g0";
  aravis.id = "Conetrack-No-Such-Camera-4711";
  source = CreateCameraSource(aravis, 0, SourceOptions(), &e);
  ASSERT_TRUE(source) << e;
  EXPECT_FALSE(source->Open(&e));
  EXPECT_TRUE(Contains(e, "camera 'g0'") && Contains(e, "no such camera") && Contains(e, "Cameras found")) << e;
  EXPECT_EQ(source->state(), ConnectionState::kClosed);

  // libdc1394: built in or a clear "not built in" message; with it built in,
  // Open fails cleanly here (no FireWire bus or no camera on this machine).
  CameraConfig fw;
  fw.name = "f0";
  fw.driver = DriverKind::kDc1394;
  source = CreateCameraSource(fw, 0, SourceOptions(), &e);
  if (!source) {
    EXPECT_TRUE(Contains(e, "'f0'") && Contains(e, "dc1394")) << e;
  } else {
    EXPECT_FALSE(source->Open(&e));
    EXPECT_TRUE(Contains(e, "camera 'f0'")) << e;
  }
}

TEST(FrameIdGapCounter, CountsGapsAndHandlesSixteenBitWrap) {
  internal::FrameIdGapCounter g;
  EXPECT_EQ(g.Add(10), 0u);
  EXPECT_EQ(g.Add(11), 0u);
  EXPECT_EQ(g.Add(14), 2u);
  EXPECT_EQ(g.Add(65534), 65519u);
  g.Reset();
  EXPECT_EQ(g.Add(65534), 0u);
  EXPECT_EQ(g.Add(65535), 0u);
  EXPECT_EQ(g.Add(1), 0u);  // GVSP 1.x block ids skip 0 when they wrap
  EXPECT_EQ(g.Add(2), 0u);
  g.Reset();
  EXPECT_EQ(g.Add(65535), 0u);
  EXPECT_EQ(g.Add(3), 2u);  // 1 and 2 lost across the wrap
  // 64-bit ids (GigE Vision 2): a large backwards jump is a counter reset.
  g.Reset();
  EXPECT_EQ(g.Add(1'000'000), 0u);
  EXPECT_EQ(g.Add(5), 0u);
  // Out of order (a frame that waited for resends comes after a newer one):
  // not a wrap of 65534 frames.
  g.Reset();
  EXPECT_EQ(g.Add(100), 0u);
  EXPECT_EQ(g.Add(102), 1u);
  EXPECT_EQ(g.Add(101), 0u);
  EXPECT_EQ(g.Add(103), 0u);
}

TEST(FpsMeter, MeasuresRateOverTheLastSecond) {
  internal::FpsMeter m;
  const int64_t t0 = 1'000'000'000'000;
  for (int k = 0; k < 100; ++k) m.Add(t0 + k * 20'000'000);  // 50 Hz for 2 s
  EXPECT_NEAR(m.Fps(t0 + 99 * 20'000'000), 50.0, 0.5);
  EXPECT_EQ(m.Fps(t0 + 10'000'000'000LL), 0.0);  // silent for 8 s
}

TEST(UsbHotplugMonitor, StartsAndStopsOrExplainsWhy) {
  // No USB3 Vision camera on this machine: only the libusb set-up and
  // tear-down run here (arrival / departure were not exercised).
  UsbHotplugMonitor monitor;
  std::string e;
  int calls = 0;
  if (monitor.Start([&](const UsbHotplugEvent&) { ++calls; }, &e)) {
    EXPECT_TRUE(UsbHotplugMonitor::Supported());
    EXPECT_TRUE(monitor.running());
    std::this_thread::sleep_for(std::chrono::milliseconds(150));
    monitor.Stop();
    EXPECT_FALSE(monitor.running());
    EXPECT_EQ(static_cast<int>(monitor.events().size()), calls);
  } else {
    EXPECT_EQ(e.rfind("USB hot-plug: ", 0), 0u) << e;
    std::printf("USB hot-plug monitor unavailable here: %s\n", e.c_str());
  }
  monitor.Stop();  // idempotent
}

}  // namespace
}  // namespace conetrack::drivers
