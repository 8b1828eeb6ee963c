// The simulated studio's motion sources (daemon/sources.h MakeSimulatedScene):
// the built-in motion, a real BVH clip (skipped without ../shared/data), and
// clear configuration errors for a missing or malformed BVH file; a real
// camera's settings as the drivers receive them (DriverCameraConfig).
#include "daemon/sources.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include "daemon/config.h"
#include "tracker/body_model.h"

namespace conetrack::daemon {
namespace {

std::string ErrorOf(const DaemonConfig& config) {
  try {
    MakeSimulatedScene(config, tracker::BodyModel::DefaultAdult());
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

TEST(SimulatedSceneMotion, BuiltinShowsTheSubjectAfterTheEmptyFrames) {
  DaemonConfig c = LoadDefaultConfig();
  auto scene = MakeSimulatedScene(c, tracker::BodyModel::DefaultAdult());
  ASSERT_NE(scene, nullptr);
  EXPECT_GT(scene->motion().num_frames(), 30);
  EXPECT_FALSE(scene->HasSubject(0));
  EXPECT_TRUE(scene->HasSubject(c.rig.simulation.empty_frames));
}

TEST(SimulatedSceneMotion, MissingBvhIsAConfigErrorNamingTheKeyAndFile) {
  DaemonConfig c = LoadDefaultConfig();
  c.rig.simulation.motion = "/nonexistent/clip.bvh";
  const std::string e = ErrorOf(c);
  EXPECT_NE(e.find("rig.simulation.motion"), std::string::npos) << e;
  EXPECT_NE(e.find("/nonexistent/clip.bvh"), std::string::npos) << e;
}

TEST(SimulatedSceneMotion, MalformedBvhIsAConfigErrorWithFileAndLine) {
  const std::string path = (std::filesystem::temp_directory_path() / "conetrack_sources_test_bad.bvh").string();
  {
    std::ofstream f(path);
    f << "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n";
  }
  DaemonConfig c = LoadDefaultConfig();
  c.rig.simulation.motion = path;
  const std::string e = ErrorOf(c);
  std::filesystem::remove(path);
  EXPECT_NE(e.find("rig.simulation.motion"), std::string::npos) << e;
  EXPECT_NE(e.find(path + ":"), std::string::npos) << "no file:line in: " << e;
}

TEST(SimulatedSceneMotion, RealBvhClipIsRetargetedAtTheTriggerRate) {
  const char* data = std::getenv("CONETRACK_DATA");
  const std::string clip = std::string(data ? data : "") + "/motions/16_07.bvh";
  if (!data || !std::filesystem::exists(clip)) GTEST_SKIP() << "no " << clip << " (set CONETRACK_DATA to ../shared/data)";
  DaemonConfig c = LoadDefaultConfig();
  c.rig.simulation.motion = clip;
  auto scene = MakeSimulatedScene(c, tracker::BodyModel::DefaultAdult());
  ASSERT_NE(scene, nullptr);
  // 16_07 is a few seconds at 120 fps; at the 30 fps trigger it keeps a quarter of its frames.
  EXPECT_GT(scene->motion().num_frames(), 30);
  EXPECT_NEAR(scene->motion().fps, c.trigger.fps, 1e-9);
  EXPECT_TRUE(scene->HasSubject(c.rig.simulation.empty_frames));
}

}  // namespace
}  // namespace conetrack::daemon

namespace conetrack::daemon {
namespace {

// A session replays with the tracker settings it was recorded with: keys that did not exist when it was
// recorded take the behaviour of that time, not today's defaults.
TEST(DriverCameraConfig, SettingsReachTheDriverAsNumbersAndBooleans) {
  const DaemonConfig c = ParseConfig(
      "rig:\n  calibration: r.yaml\n  cameras:\n"
      "    - {name: a, driver: video, id: a.avi, settings: {paced: false, loop: yes, realtime_priority: off, "
      "ring_capacity: 5}}\n"
      "trigger: {mode: free_run, fps: 50}\n",
      "test.yaml");
  const drivers::CameraConfig d = DriverCameraConfig(c, 0);
  EXPECT_EQ(d.driver, drivers::DriverKind::kVideo);
  EXPECT_EQ(d.id, "a.avi");
  EXPECT_FALSE(d.paced);
  EXPECT_TRUE(d.loop);
  EXPECT_FALSE(d.realtime_priority);
  EXPECT_EQ(d.ring_capacity, 5);
  EXPECT_DOUBLE_EQ(d.frame_rate_hz, 50);  // the trigger's rate where the settings give none
  EXPECT_EQ(d.trigger_mode, drivers::TriggerMode::kFreeRun);
  EXPECT_FALSE(HasBackgroundFiles(c));
  EXPECT_TRUE(IsUnpacedVideoRig(c));
  EXPECT_FALSE(IsUnpacedVideoRig(LoadDefaultConfig()));
}

TEST(ConfigFromSession, OlderSessionsKeepTheirTrackerBehaviour) {
  const std::filesystem::path dir = std::filesystem::temp_directory_path() / "conetrack_config_from_session_test";
  std::filesystem::create_directories(dir);
  auto replay_config = [&](const std::string& yaml) {
    std::string quoted;  // as a JSON string
    for (char ch : yaml) {
      if (ch == '\n') quoted += "\\n";
      else if (ch == '"' || ch == '\\') quoted += std::string("\\") + ch;
      else quoted += ch;
    }
    std::ofstream(dir / "session.json") << "{\"config_yaml\": \"" << quoted << "\"}";
    DaemonConfig c;
    std::string error;
    EXPECT_TRUE(ConfigFromSession(dir.string(), &c, &error)) << error;
    return c;
  };
  // Today's configuration round-trips: the reverse term as configured (default on).
  const DaemonConfig now = replay_config(ConfigToYaml(LoadDefaultConfig()));
  EXPECT_DOUBLE_EQ(now.tracker.reverse_weight, LoadDefaultConfig().tracker.reverse_weight);
  EXPECT_GT(now.tracker.reverse_weight, 0);
  EXPECT_TRUE(now.tracker.async_recovery);
  // A session from before tracker.reverse_weight (and the recovery keys): no reverse term, inline recovery.
  const DaemonConfig old = replay_config("tracker:\n  max_iterations: 20\n");
  EXPECT_EQ(old.tracker.reverse_weight, 0);
  EXPECT_EQ(old.tracker.rematch_px, 0);
  EXPECT_EQ(old.tracker.coverage_hull_l, 0);
  EXPECT_GT(now.tracker.coverage_hull_l, 0);
  EXPECT_EQ(old.tracker.twist_soft_limit, 0);
  EXPECT_DOUBLE_EQ(now.tracker.twist_soft_limit, LoadDefaultConfig().tracker.twist_soft_limit);
  EXPECT_GT(now.tracker.twist_soft_limit, 0);
  EXPECT_FALSE(old.tracker.init_small_twist);
  EXPECT_EQ(old.tracker.second_start, 0);
  EXPECT_DOUBLE_EQ(now.tracker.second_start, LoadDefaultConfig().tracker.second_start);
  EXPECT_GT(now.tracker.second_start, 0);
  EXPECT_EQ(old.tracker.roll_flip, 0);
  EXPECT_EQ(now.tracker.roll_flip, LoadDefaultConfig().tracker.roll_flip);
  EXPECT_GT(now.tracker.roll_flip, 0);
  EXPECT_TRUE(now.tracker.init_small_twist);
  EXPECT_FALSE(old.tracker.rest_model_scales);
  EXPECT_TRUE(now.tracker.rest_model_scales);
  EXPECT_GT(now.tracker.rematch_px, 0);
  EXPECT_FALSE(old.tracker.async_recovery);
  // Explicitly configured: kept.
  const DaemonConfig set = replay_config("tracker:\n  reverse_weight: 0.5\n  async_recovery: true\n");
  EXPECT_DOUBLE_EQ(set.tracker.reverse_weight, 0.5);
  EXPECT_TRUE(set.tracker.async_recovery);
  EXPECT_TRUE(set.tracker.async_reinitialise);  // recorded before async_reinitialise existed: worker re-init
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace conetrack::daemon
