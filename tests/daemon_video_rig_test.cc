// Integration (in process): the daemon on a rig of video cameras whose recordings show the subject from the first
// frame, with the empty scene in separate background files (rig.cameras[].background, daemon/config.h).
//  - the simulated studio is written out as lossless PNG sequences per camera: an empty-scene sequence (the
//    background file) and a sequence with the subject (the camera's video), plus the rig calibration;
//  - the pipeline learns the background from the files at start-up (state "running" at once, the short background
//    file read again from its start to give silhouette.background_frames sets), so that every video frame is
//    tracked, none is spent on learning; the poses are compared with the simulation's truth; the unpaced videos
//    lose no set (the acquisition waits for the pipeline) and the pipeline finishes when they end;
//  - the session recorded meanwhile replays to the same poses; `relearn` is refused while a recording runs, and
//    on a looping rig it reads the files again while the tracking goes on;
//  - an unreadable background file fails the start with the camera and the file named.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "calib/rig_io.h"
#include "daemon/sources.h"
#include "daemon/tracker_stage.h"
#include "tests/daemon_harness.h"

namespace conetrack::tests {
namespace {

namespace fs = std::filesystem;

constexpr int kEmptyFrames = 6;   // frames in each background file
constexpr int kVideoFrames = 30;  // frames in each camera's video (all with the subject)
constexpr int kCameras = 6;
constexpr int kBackgroundFrames = 10;  // silhouette.background_frames: more than the files hold

// The studio of a small simulated rig written as image sequences; returns the simulation (for the truth).
std::shared_ptr<daemon::SimulatedScene> WriteVideoRig(const std::string& dir) {
  daemon::DaemonConfig sim = daemon::LoadDefaultConfig();
  sim.rig.simulation.num_cameras = kCameras;
  sim.rig.simulation.width = 320;
  sim.rig.simulation.height = 240;
  sim.rig.simulation.empty_frames = kEmptyFrames;
  sim.silhouette.background_frames = kEmptyFrames;
  auto scene = daemon::MakeSimulatedScene(sim, daemon::MakeBodyModel(sim));
  cv::Mat grey;
  char name[64];
  for (int c = 0; c < kCameras; ++c) {
    const std::string cam = dir + "/cam" + std::to_string(c);
    fs::create_directories(cam);
    for (int k = 0; k < kEmptyFrames; ++k) {
      scene->Render(c, k, grey);
      std::snprintf(name, sizeof name, "/empty_%03d.png", k);
      cv::imwrite(cam + name, grey);
    }
    for (int k = 0; k < kVideoFrames; ++k) {
      scene->Render(c, kEmptyFrames + k, grey);
      std::snprintf(name, sizeof name, "/video_%03d.png", k);
      cv::imwrite(cam + name, grey);
    }
  }
  calib::SaveRig(scene->rig(), dir + "/rig.yaml");
  return scene;
}

// settings: each camera's driver settings (default: unpaced, offline processing).
daemon::DaemonConfig VideoRigConfig(const std::string& dir, const std::string& settings = "{paced: false}") {
  std::string yaml = "rig:\n  calibration: " + dir + "/rig.yaml\n  cameras:\n";
  for (int c = 0; c < kCameras; ++c) {
    const std::string cam = dir + "/cam" + std::to_string(c);
    yaml += "    - {name: cam" + std::to_string(c) + ", driver: video, id: " + cam + "/video_%03d.png, background: " +
            cam + "/empty_%03d.png, settings: " + settings + "}\n";
  }
  yaml += "trigger: {mode: free_run, fps: 30}\n";
  yaml += "silhouette: {background_frames: " + std::to_string(kBackgroundFrames) + "}\n";
  yaml += "outputs:\n  tcp: {enabled: false}\n";
  yaml += "recording: {directory: " + dir + "/sessions}\n";
  return daemon::ParseConfig(yaml, "video_rig.yaml");
}

TEST(DaemonVideoRig, LearnsTheBackgroundFilesAndTracksEveryVideoFrame) {
  TempDir dir("video_rig");
  const auto scene = WriteVideoRig(dir.path());
  const daemon::DaemonConfig config = VideoRigConfig(dir.path());
  ASSERT_TRUE(daemon::HasBackgroundFiles(config));

  // The loader alone: the 6-frame files give the 10 sets asked for, frame k of a file in set k mod 6.
  const std::vector<daemon::FrameSetPtr> sets = daemon::LoadBackgroundFiles(config, kBackgroundFrames);
  ASSERT_EQ(sets.size(), static_cast<std::size_t>(kBackgroundFrames));
  cv::Mat expected;
  for (int k = 0; k < kBackgroundFrames; ++k) {
    ASSERT_EQ(sets[k]->cameras.size(), static_cast<std::size_t>(kCameras));
    EXPECT_EQ(sets[k]->number, static_cast<uint64_t>(k));
    for (int c = 0; c < kCameras; ++c) {
      const daemon::CameraFrame& f = sets[k]->cameras[c];
      ASSERT_TRUE(f.present);
      ASSERT_EQ(f.grey.type(), CV_8UC1);
      scene->Render(c, k % kEmptyFrames, expected);
      EXPECT_EQ(cv::norm(f.grey, expected, cv::NORM_INF), 0) << "set " << k << " camera " << c;
    }
  }

  // An unpaced video rig: BuildLivePipeline makes the pipeline wait instead of dropping. The session "take" is
  // recorded from the start (as `conetrackd --record take` does with background files).
  daemon::PipelineOptions options;
  options.record_at_start = "take";
  daemon::LivePipeline lp = daemon::BuildLivePipeline(config, options);
  CollectedPoses got;
  lp.pipeline->SetPoseCallback([&](const daemon::PoseSample& s) { got.Add(s); });
  std::string error;
  ASSERT_TRUE(lp.pipeline->Start(&error)) << error;
  nlohmann::json st = lp.pipeline->Status();
  EXPECT_EQ(st["state"], "running") << "learnt from the files before the first video frame";
  EXPECT_EQ(st["frame_sets"]["learnt_background"], kBackgroundFrames);
  EXPECT_EQ(st["silhouette"]["background_source"], "files");
  EXPECT_EQ(st["recording"]["state"], "recording");
  // No relearn while recording: a replay could not read the files again.
  EXPECT_FALSE(lp.pipeline->RelearnBackground(&error));
  EXPECT_NE(error.find("stop the recording first"), std::string::npos) << error;
  // The videos end after kVideoFrames sets; a second later the source ends and the pipeline finishes.
  EXPECT_TRUE(WaitFor([&] { return lp.pipeline->finished(); }, 120)) << lp.pipeline->Status().dump();
  lp.pipeline->StopRecording();
  lp.pipeline->Stop("test");
  st = lp.pipeline->Status();
  const uint64_t acquired = st["frame_sets"]["acquired"].get<uint64_t>();
  EXPECT_EQ(acquired, static_cast<uint64_t>(kVideoFrames)) << st.dump();
  EXPECT_EQ(st["frame_sets"]["learnt_background"], kBackgroundFrames) << "no video frame learnt";
  EXPECT_EQ(got.size(), static_cast<std::size_t>(kVideoFrames)) << st.dump();

  // Against the simulation's truth: the video's frame n is the studio's frame kEmptyFrames + n.
  std::vector<double> errors_mm;
  int tracking = 0;
  for (const daemon::PoseSample& s : got.poses) {
    EXPECT_LT(s.ground_truth_error_mm, 0) << "a video set carries no ground truth";
    EXPECT_EQ(s.cameras_used, kCameras) << "frame " << s.frame << ": a set without every camera's frame";
    if (s.status != daemon::TrackStatus::kTracking) continue;
    ++tracking;
    const std::vector<double> truth = scene->GroundTruth(kEmptyFrames + static_cast<int64_t>(s.frame));
    errors_mm.push_back(daemon::JointCentreErrorMm(scene->model(), s.params, truth));
    EXPECT_LT(s.rms_px, 2.0) << "frame " << s.frame;
  }
  ASSERT_FALSE(errors_mm.empty());
  ASSERT_GE(tracking, static_cast<int>(got.size()) - 1) << "frames not tracking (the first may initialise)";
  std::sort(errors_mm.begin(), errors_mm.end());
  const double median = errors_mm[errors_mm.size() / 2];
  std::printf("video rig: %zu poses, %d tracking, joint error median %.1f mm, max %.1f mm\n", got.size(), tracking,
              median, errors_mm.back());
  EXPECT_LT(median, 30.0);

  // The recorded session replays to the same poses (its background sets are the files' sets).
  const std::string session = dir / "sessions/take";
  daemon::DaemonConfig recorded;
  ASSERT_TRUE(daemon::ConfigFromSession(session, &recorded, &error)) << error;
  EXPECT_EQ(recorded.rig.cameras[0].background, config.rig.cameras[0].background);
  daemon::ReplaySource* replay_source = nullptr;
  auto replay = daemon::BuildReplayPipeline(session, recorded, 0, false, &replay_source, &error);
  ASSERT_NE(replay, nullptr) << error;
  EXPECT_EQ(replay_source->reader().background_sets().size(), static_cast<std::size_t>(kBackgroundFrames));
  const auto& live = replay_source->reader().poses();
  std::size_t compared = 0, identical = 0;
  replay->SetPoseCallback([&](const daemon::PoseSample& s) {
    const auto it = live.find(s.frame);
    if (it == live.end()) return;
    ++compared;
    identical += it->second.params == s.params && it->second.status == s.status;
  });
  ASSERT_TRUE(replay->Start(&error)) << error;
  EXPECT_TRUE(WaitFor([&] { return replay->finished(); }, 120));
  replay->Stop("test");
  std::printf("video rig: %zu recorded poses, %zu replayed and compared, %zu identical\n", live.size(), compared,
              identical);
  EXPECT_EQ(live.size(), static_cast<std::size_t>(kVideoFrames)) << "every set recorded";
  EXPECT_EQ(compared, live.size());
  EXPECT_EQ(identical, compared);
}

TEST(DaemonVideoRig, RelearnReadsTheBackgroundFilesAgain) {
  TempDir dir("video_rig_relearn");
  WriteVideoRig(dir.path());
  // Paced and looping: the pipeline keeps running for the relearn.
  const daemon::DaemonConfig config = VideoRigConfig(dir.path(), "{loop: true}");
  daemon::LivePipeline lp = daemon::BuildLivePipeline(config, {});
  std::string error;
  ASSERT_TRUE(lp.pipeline->Start(&error)) << error;
  EXPECT_EQ(lp.pipeline->Status()["frame_sets"]["learnt_background"], kBackgroundFrames);
  EXPECT_TRUE(WaitFor([&] { return lp.pipeline->poses_published() >= 5; }, 60));
  ASSERT_TRUE(lp.pipeline->RelearnBackground(&error)) << error;
  EXPECT_TRUE(WaitFor([&] { return lp.pipeline->Status()["frame_sets"]["learnt_background"] == 2 * kBackgroundFrames; },
                      60))
      << lp.pipeline->Status().dump();
  EXPECT_TRUE(WaitFor([&] { return lp.pipeline->state() == "running"; }, 30));
  const uint64_t after = lp.pipeline->poses_published();
  EXPECT_TRUE(WaitFor([&] { return lp.pipeline->poses_published() >= after + 5; }, 60)) << "tracking goes on";
  const nlohmann::json st = lp.pipeline->Status();
  lp.pipeline->Stop("test");
  EXPECT_EQ(st["frame_sets"]["learnt_background"], 2 * kBackgroundFrames) << st.dump();
  EXPECT_FALSE(st["silhouette"].contains("background_error")) << st.dump();
}

TEST(DaemonVideoRig, AnUnreadableBackgroundFileFailsTheStartNamingCameraAndFile) {
  TempDir dir("video_rig_bad");
  WriteVideoRig(dir.path());
  daemon::DaemonConfig config = VideoRigConfig(dir.path());
  config.rig.cameras[2].background = dir.path() + "/cam2/missing.avi";
  daemon::LivePipeline lp = daemon::BuildLivePipeline(config, {});
  std::string error;
  EXPECT_FALSE(lp.pipeline->Start(&error));
  EXPECT_NE(error.find("rig.cameras[2] (cam2)"), std::string::npos) << error;
  EXPECT_NE(error.find("missing.avi"), std::string::npos) << error;
  EXPECT_NE(error.find("cannot open"), std::string::npos) << error;

  // A background of another size than the camera's video.
  config = VideoRigConfig(dir.path());
  const std::string small = dir.path() + "/small.png";
  cv::imwrite(small, cv::Mat(120, 160, CV_8UC1, cv::Scalar(90)));
  config.rig.cameras[1].background = small;
  try {
    daemon::LoadBackgroundFiles(config, 3);
    ADD_FAILURE() << "no error for a 160x120 background of a 320x240 video";
  } catch (const daemon::ConfigError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("rig.cameras[1] (cam1)"), std::string::npos) << m;
    EXPECT_NE(m.find("160x120"), std::string::npos) << m;
    EXPECT_NE(m.find("320x240"), std::string::npos) << m;
  }
}

}  // namespace
}  // namespace conetrack::tests
