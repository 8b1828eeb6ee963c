// Tests of the video-file and synthetic sources, and of Acquisition over
// synthetic sources (no network, no hardware).
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <thread>

#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "drivers/acquisition.h"
#include "drivers/camera_source.h"

namespace conetrack::drivers {
namespace {

namespace fs = std::filesystem;

// Frame k of the test video: uniform grey 20 + 7k with a white square at x = 10 k.
cv::Mat TestImage(int k, int w, int h) {
  cv::Mat bgr(h, w, CV_8UC3, cv::Scalar::all(20 + 7 * k));
  cv::rectangle(bgr, cv::Rect(10 * k, 20, 16, 16), cv::Scalar::all(255), cv::FILLED);
  return bgr;
}

std::string WriteTestVideo(int frames, int w, int h) {
  const std::string path =
      (fs::temp_directory_path() / ("conetrack_sources_test_" + std::to_string(getpid()) + ".avi")).string();
  cv::VideoWriter writer(path, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 25.0, cv::Size(w, h), true);
  if (!writer.isOpened()) return "";
  for (int k = 0; k < frames; ++k) writer.write(TestImage(k, w, h));
  writer.release();
  return path;
}

std::vector<FrameRef> Collect(CameraSource& s, int n, int64_t timeout_ns) {
  std::vector<FrameRef> out;
  const int64_t end = HostNowNs() + timeout_ns;
  FrameRef f;
  while (static_cast<int>(out.size()) < n && HostNowNs() < end)
    if (s.ring().Pop(&f, 20'000'000)) out.push_back(std::move(f));
  return out;
}

TEST(VideoSource, DeliversEveryFrameOfAFileWrittenByOpenCV) {
  const int w = 160, h = 120, n = 12;
  const std::string path = WriteTestVideo(n, w, h);
  if (path.empty()) GTEST_SKIP() << "OpenCV cannot write MJPG .avi here (no videoio backend)";
  CameraConfig c;
  c.name = "file0";
  c.driver = DriverKind::kVideo;
  c.id = path;
  c.paced = false;  // as fast as consumed; a file waits for the consumer instead of dropping
  c.ring_capacity = 4;
  std::string e;
  auto source = CreateCameraSource(c, 2, SourceOptions(), &e);
  ASSERT_TRUE(source) << e;
  ASSERT_TRUE(source->Open(&e)) << e;
  EXPECT_EQ(source->info().sensor_width, w);
  EXPECT_EQ(source->info().sensor_height, h);
  ASSERT_TRUE(source->Start(&e)) << e;
  std::vector<FrameRef> frames;
  FrameRef f;
  const int64_t end = HostNowNs() + 10'000'000'000;
  while (static_cast<int>(frames.size()) < n && HostNowNs() < end) {
    if (!source->ring().Pop(&f, 20'000'000)) continue;
    frames.push_back(f);
    std::this_thread::sleep_for(std::chrono::milliseconds(5));  // a slow consumer: the file waits
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  const CameraStatistics st = source->statistics();
  source->Stop();
  std::remove(path.c_str());
  ASSERT_EQ(static_cast<int>(frames.size()), n);
  EXPECT_EQ(st.frames_received, static_cast<uint64_t>(n));
  EXPECT_EQ(st.frames_dropped_ring, 0u);
  EXPECT_EQ(st.frames_dropped_no_buffer, 0u);
  for (int k = 0; k < n; ++k) {
    const FrameInfo& i = frames[k].info();
    EXPECT_EQ(i.camera_index, 2);
    EXPECT_EQ(i.camera_frame_id, static_cast<uint64_t>(k));
    EXPECT_EQ(i.trigger_sequence, k);
    EXPECT_EQ(i.width, w);
    EXPECT_EQ(i.height, h);
    EXPECT_EQ(i.status, FrameStatus::kComplete);
    // Content: the grey level and the square of frame k (MJPG is lossy).
    cv::Mat grey = frames[k].grey();
    EXPECT_NEAR(grey.at<uint8_t>(100, 150), 20 + 7 * k, 6) << "frame " << k;
    EXPECT_GT(grey.at<uint8_t>(28, 10 * k + 8), 200) << "frame " << k;
  }
  EXPECT_EQ(source->state(), ConnectionState::kOpen);
}

TEST(VideoSource, RoiAndLoop) {
  const int w = 160, h = 120, n = 5;
  const std::string path = WriteTestVideo(n, w, h);
  if (path.empty()) GTEST_SKIP() << "OpenCV cannot write MJPG .avi here";
  CameraConfig c;
  c.name = "file1";
  c.driver = DriverKind::kVideo;
  c.id = path;
  c.paced = false;
  c.loop = true;
  c.roi = {10, 20, 64, 32};
  std::string e;
  auto source = CreateCameraSource(c, 0, SourceOptions(), &e);
  ASSERT_TRUE(source && source->Open(&e)) << e;
  ASSERT_TRUE(source->Start(&e)) << e;
  auto frames = Collect(*source, 2 * n + 1, 10'000'000'000);
  source->Stop();
  std::remove(path.c_str());
  ASSERT_EQ(static_cast<int>(frames.size()), 2 * n + 1);
  EXPECT_EQ(frames[0].info().width, 64);
  EXPECT_EQ(frames[0].info().height, 32);
  // Frame 0's square (x 0..15, y 20..35) starts at the ROI's top-left corner.
  EXPECT_GT(frames[0].grey().at<uint8_t>(4, 2), 200);
  // Looping: frame n shows frame 0 again; ids keep counting.
  EXPECT_EQ(frames[n].info().camera_frame_id, static_cast<uint64_t>(n));
  EXPECT_GT(frames[n].grey().at<uint8_t>(4, 2), 200);

  // An ROI outside the picture is refused at Open, naming the camera.
  const std::string path2 = WriteTestVideo(2, w, h);
  c.id = path2;
  c.roi = {100, 100, 100, 100};
  source = CreateCameraSource(c, 0, SourceOptions(), &e);
  ASSERT_TRUE(source) << e;
  EXPECT_FALSE(source->Open(&e));
  EXPECT_NE(e.find("roi"), std::string::npos) << e;
  EXPECT_NE(e.find("'file1'"), std::string::npos) << e;
  std::remove(path2.c_str());
}

TEST(VideoSource, UtrechtRecording) {
  const char* data = std::getenv("CONETRACK_DATA");
  if (!data) GTEST_SKIP() << "CONETRACK_DATA is not set (run through ctest)";
  fs::path video = fs::path(data) / "utrecht" / "cam1" / "video.avi";
  if (!fs::exists(video)) video = fs::path(data) / "utrecht" / "cam1" / "background.avi";
  if (!fs::exists(video))
    GTEST_SKIP() << "no " << (fs::path(data) / "utrecht" / "cam1" / "video.avi") << " or background.avi";
  CameraConfig c;
  c.name = "utrecht1";
  c.driver = DriverKind::kVideo;
  c.id = video.string();
  c.paced = false;
  std::string e;
  auto source = CreateCameraSource(c, 0, SourceOptions(), &e);
  ASSERT_TRUE(source && source->Open(&e)) << e;
  ASSERT_TRUE(source->Start(&e)) << e;
  auto frames = Collect(*source, 20, 20'000'000'000);
  source->Stop();
  std::printf("%s: %dx%d\n", video.c_str(), source->info().sensor_width, source->info().sensor_height);
  ASSERT_EQ(frames.size(), 20u);
  for (int k = 0; k < 20; ++k) {
    EXPECT_EQ(frames[k].info().camera_frame_id, static_cast<uint64_t>(k));
    EXPECT_EQ(frames[k].info().width, source->info().sensor_width);
    const cv::Scalar mean = cv::mean(frames[k].grey());
    EXPECT_GT(mean[0], 5) << "a black frame";
  }
}

RenderFn CounterRender() {
  return [](int camera, int64_t k, cv::Mat& out) {
    out.setTo(static_cast<uint8_t>(k % 200));
    out.at<uint8_t>(0, 0) = static_cast<uint8_t>(camera);
  };
}

TEST(SyntheticSource, PacedAtTheRigRate) {
  CameraConfig c;
  c.name = "syn0";
  c.driver = DriverKind::kSynthetic;
  c.frame_rate_hz = 50;
  SourceOptions so;
  so.render = CounterRender();
  so.synthetic_width = 80;
  so.synthetic_height = 60;
  std::string e;
  auto source = CreateCameraSource(c, 1, so, &e);
  ASSERT_TRUE(source && source->Open(&e)) << e;
  const int64_t start = HostNowNs();
  ASSERT_TRUE(source->Start(&e)) << e;
  auto frames = Collect(*source, 10, 5'000'000'000);
  source->Stop();
  ASSERT_EQ(frames.size(), 10u);
  const int64_t period = 20'000'000;
  for (int k = 0; k < 10; ++k) {
    const FrameInfo& i = frames[k].info();
    EXPECT_EQ(i.trigger_sequence, k);
    EXPECT_EQ(i.camera_frame_id, static_cast<uint64_t>(k));
    EXPECT_EQ(i.camera_timestamp_ns, k * period);
    EXPECT_EQ(i.width, 80);
    EXPECT_EQ(frames[k].grey().at<uint8_t>(5, 5), k % 200);
    EXPECT_EQ(frames[k].grey().at<uint8_t>(0, 0), 1);
    // Paced on absolute deadlines: frame k is never delivered before
    // start + k periods (an upper bound would be a timed assertion).
    EXPECT_GE(i.host_timestamp_ns, start + k * period) << "frame " << k << " early";
  }
}

TEST(SyntheticSource, UnpacedWaitsForTheConsumerInsteadOfDropping) {
  CameraConfig c;
  c.name = "syn1";
  c.driver = DriverKind::kSynthetic;
  c.paced = false;
  c.ring_capacity = 2;
  SourceOptions so;
  so.render = CounterRender();
  std::string e;
  auto source = CreateCameraSource(c, 0, so, &e);
  ASSERT_TRUE(source && source->Open(&e)) << e;
  ASSERT_TRUE(source->Start(&e)) << e;
  uint64_t popped = 0;
  FrameRef f;
  const int64_t end = HostNowNs() + 10'000'000'000;
  while (popped < 30 && HostNowNs() < end) {
    if (!source->ring().Pop(&f, 100'000'000)) continue;
    EXPECT_EQ(f.info().camera_frame_id, popped) << "a frame was skipped";
    ++popped;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));  // slower than the renderer
  }
  source->Stop();
  EXPECT_EQ(popped, 30u);
  EXPECT_EQ(source->statistics().frames_dropped_ring, 0u);
  EXPECT_EQ(source->statistics().frames_dropped_no_buffer, 0u);
}

TEST(Acquisition, SyntheticRigGivesCompleteNumberedSets) {
  AcquisitionOptions o;
  for (int i = 0; i < 4; ++i) {
    CameraConfig c;
    c.name = "syn" + std::to_string(i);
    c.driver = DriverKind::kSynthetic;
    c.frame_rate_hz = 100;
    o.cameras.push_back(c);
  }
  o.source_options.render = CounterRender();
  o.source_options.synthetic_width = 64;
  o.source_options.synthetic_height = 48;
  o.synchronizer.grouping = GroupingMode::kByTriggerSequence;
  o.output_queue_capacity = 64;
  Acquisition acq(o);
  std::string e;
  ASSERT_TRUE(acq.Open(&e)) << e;
  ASSERT_TRUE(acq.Start(&e)) << e;
  std::vector<FrameSet> sets;
  FrameSet set;
  while (sets.size() < 20 && acq.WaitFrameSet(&set, 2'000'000'000)) sets.push_back(std::move(set));
  const AcquisitionStatistics st = acq.statistics();
  acq.Stop();
  ASSERT_EQ(sets.size(), 20u);
  for (size_t k = 0; k < sets.size(); ++k) {
    EXPECT_TRUE(sets[k].complete());
    if (k > 0) {
      EXPECT_EQ(sets[k].key, sets[k - 1].key + 1);
    }
    for (int c = 0; c < 4; ++c) {
      EXPECT_EQ(sets[k].frames[c].info().trigger_sequence, sets[k].key);
      EXPECT_EQ(sets[k].frames[c].grey().at<uint8_t>(0, 0), c);
    }
  }
  ASSERT_EQ(st.cameras.size(), 4u);
  EXPECT_GE(st.synchronizer.sets_complete, 20u);
  EXPECT_EQ(st.synchronizer.sets_partial, 0u);
  for (const auto& c : st.cameras) EXPECT_GT(c.arrival_to_pop.count, 0u) << c.name;
}

TEST(Acquisition, HotplugEventsAreDeliveredWhileRunningAndCounted) {
  AcquisitionOptions o;
  CameraConfig c;
  c.name = "syn0";
  c.driver = DriverKind::kSynthetic;
  c.frame_rate_hz = 100;
  o.cameras.push_back(c);
  o.source_options.render = CounterRender();
  o.source_options.synthetic_width = 64;
  o.source_options.synthetic_height = 48;
  {
    // No aravis camera: no monitor is started.
    Acquisition acq(o);
    std::string e;
    ASSERT_TRUE(acq.Open(&e)) << e;
    ASSERT_TRUE(acq.Start(&e)) << e;
    EXPECT_EQ(acq.statistics().hotplug_status, "off");
    acq.Stop();
  }
  Acquisition acq(o);
  auto events = std::make_unique<FakeHotplugEventSource>();
  FakeHotplugEventSource* inject = events.get();
  acq.SetHotplugSource(std::move(events));
  std::string e;
  ASSERT_TRUE(acq.Open(&e)) << e;
  EXPECT_FALSE(inject->Inject(UsbHotplugEvent{}));  // not started before Start()
  ASSERT_TRUE(acq.Start(&e)) << e;
  EXPECT_EQ(acq.statistics().hotplug_status, "fake");
  EXPECT_TRUE(inject->Inject(UsbHotplugEvent{true, 0x2676, 0xba02, 1, 5, HostNowNs()}));
  EXPECT_TRUE(inject->Inject(UsbHotplugEvent{false, 0x2676, 0xba02, 1, 5, HostNowNs()}));
  EXPECT_TRUE(inject->Inject(UsbHotplugEvent{true, 0x2676, 0xba02, 1, 6, HostNowNs()}));
  const AcquisitionStatistics st = acq.statistics();
  EXPECT_EQ(st.hotplug_arrivals, 2u);
  EXPECT_EQ(st.hotplug_departures, 1u);
  EXPECT_EQ(st.cameras[0].rescans, 0u);  // a synthetic source has nothing to re-scan
  acq.Stop();
  EXPECT_FALSE(inject->Inject(UsbHotplugEvent{}));  // stopped with the acquisition
}

TEST(Acquisition, InvalidConfigurationIsRejectedBeforeOpeningAnything) {
  AcquisitionOptions o;
  std::string e;
  Acquisition empty(o);
  EXPECT_FALSE(empty.Open(&e));
  EXPECT_NE(e.find("no cameras"), std::string::npos) << e;
  CameraConfig c;
  c.name = "same";
  c.driver = DriverKind::kSynthetic;
  o.cameras = {c, c};
  o.source_options.render = CounterRender();
  Acquisition dup(o);
  EXPECT_FALSE(dup.Open(&e));
  EXPECT_NE(e.find("two cameras are named 'same'"), std::string::npos) << e;
}

}  // namespace
}  // namespace conetrack::drivers
