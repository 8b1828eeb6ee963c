#include "daemon/config.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>
#include <string>

namespace conetrack::daemon {
namespace {

std::string ErrorOf(const std::string& yaml) {
  try {
    ParseConfig(yaml, "test.yaml");
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

TEST(Config, EmbeddedDefaultIsSimulatedSixCameraRig) {
  DaemonConfig c = LoadDefaultConfig();
  EXPECT_TRUE(c.rig.simulated);
  EXPECT_EQ(c.rig.simulation.num_cameras, 6);
  EXPECT_EQ(c.rig.simulation.width, 800);
  EXPECT_EQ(c.rig.simulation.height, 600);
  EXPECT_EQ(c.rig.simulation.motion, "builtin");
  EXPECT_EQ(c.outputs.tcp_bind, "127.0.0.1");
  EXPECT_EQ(c.outputs.tcp_port, 7400);
}

TEST(Config, ShippedExampleParsesAndMatchesDefaultsWhereDocumented) {
  const char* src = std::getenv("CONETRACK_SOURCE_DIR");
  ASSERT_NE(src, nullptr);
  DaemonConfig c = LoadConfigFile(std::string(src) + "/daemon/conetrackd.example.yaml");
  EXPECT_TRUE(c.rig.simulated);
  EXPECT_EQ(c.rig.simulation.num_cameras, 6);
  EXPECT_EQ(c.outputs.tcp_port, 7400);
  EXPECT_EQ(c.outputs.tcp_bind, "127.0.0.1");
}

TEST(Config, RoundTripsThroughYaml) {
  DaemonConfig c = LoadDefaultConfig();
  c.tracker.max_iterations = 7;
  c.tracker.coverage_lost_fraction = 0.08;
  c.tracker.reverse_weight = 0.7;
  c.tracker.rematch_px = 0.25;
  c.tracker.coverage_hull_l = 2.5;
  c.tracker.twist_soft_limit = 250;
  c.tracker.init_small_twist = false;
  c.tracker.rest_model_scales = false;
  c.tracker.coverage_recovery = false;
  c.tracker.rms_jump_recovery = 2.5;
  c.tracker.second_start = 1.5;
  c.tracker.roll_flip = 9;
  c.tracker.async_recovery = false;
  c.outputs.tcp_port = 9001;
  c.outputs.control_socket_mode = 0600;
  c.rig.cameras.push_back({"left", "aravis", "Basler-123", {{"exposure_us", "4000"}}});
  c.rig.calibration = "rig.yaml";
  DaemonConfig d = ParseConfig(ConfigToYaml(c), "roundtrip");
  EXPECT_EQ(d.tracker.max_iterations, 7);
  EXPECT_DOUBLE_EQ(d.tracker.coverage_lost_fraction, 0.08);
  EXPECT_DOUBLE_EQ(d.tracker.reverse_weight, 0.7);
  EXPECT_DOUBLE_EQ(d.tracker.rematch_px, 0.25);
  EXPECT_DOUBLE_EQ(d.tracker.coverage_hull_l, 2.5);
  EXPECT_DOUBLE_EQ(d.tracker.twist_soft_limit, 250);
  EXPECT_FALSE(d.tracker.init_small_twist);
  EXPECT_FALSE(d.tracker.rest_model_scales);
  EXPECT_FALSE(d.tracker.coverage_recovery);
  EXPECT_DOUBLE_EQ(d.tracker.rms_jump_recovery, 2.5);
  EXPECT_DOUBLE_EQ(d.tracker.second_start, 1.5);
  EXPECT_EQ(d.tracker.roll_flip, 9);
  EXPECT_EQ(ConfigToYaml(c).find("0000000"), std::string::npos) << "doubles printed with noise digits";
  EXPECT_EQ(d.outputs.tcp_port, 9001);
  EXPECT_EQ(d.outputs.control_socket_mode, 0600);
  ASSERT_EQ(d.rig.cameras.size(), 1u);
  EXPECT_EQ(d.rig.cameras[0].settings.at("exposure_us"), "4000");
  EXPECT_FALSE(d.rig.simulated);
  EXPECT_EQ(ConfigToYaml(d), ConfigToYaml(c));
}

TEST(Config, WrongTypeNamesKeyLineAndExpectation) {
  std::string e = ErrorOf("outputs:\n  tcp:\n    port: seventy\n");
  EXPECT_NE(e.find("test.yaml:3"), std::string::npos) << e;
  EXPECT_NE(e.find("outputs.tcp.port"), std::string::npos) << e;
  EXPECT_NE(e.find("an integer"), std::string::npos) << e;
  EXPECT_NE(e.find("seventy"), std::string::npos) << e;
}

TEST(Config, OutOfRange) {
  std::string e = ErrorOf("outputs:\n  tcp:\n    port: 70000\n");
  EXPECT_NE(e.find("[0, 65535]"), std::string::npos) << e;
  e = ErrorOf("trigger:\n  fps: -3\n");
  EXPECT_NE(e.find("trigger.fps"), std::string::npos) << e;
  // The residual-jump factor is 0 (off) or at least 1: below 1 every frame would be a jump.
  e = ErrorOf("tracker:\n  rms_jump_recovery: 0.5\n");
  EXPECT_NE(e.find("test.yaml:2: key 'tracker.rms_jump_recovery': expected 0 (off) or a factor of at least 1"),
            std::string::npos) << e;
  EXPECT_NE(ErrorOf("tracker:\n  rms_jump_recovery: -1\n").find("[0, 100]"), std::string::npos);
  EXPECT_EQ(LoadDefaultConfig().tracker.rms_jump_recovery, 0);
  EXPECT_NE(ErrorOf("tracker:\n  second_start: 0.9\n").find("tracker.second_start': expected 0 (off) or a factor"),
            std::string::npos);
  EXPECT_EQ(ParseConfig("tracker:\n  rms_jump_recovery: 2.5\n  async_recovery: false\n", "t.yaml")
                .tracker.rms_jump_recovery, 2.5);
  e = ErrorOf("tracker:\n  rms_jump_recovery: 2.5\n");  // the off-thread recovery is on by default
  EXPECT_NE(e.find("test.yaml:2: key 'tracker.rms_jump_recovery': expected 0 while tracker.async_recovery is true"),
            std::string::npos) << e;
}

TEST(Config, UnknownKeyIsReportedWithLine) {
  std::string e = ErrorOf("tracker:\n  max_iterations: 5\n  max_iteration: 3\n");
  EXPECT_NE(e.find("test.yaml:3"), std::string::npos) << e;
  EXPECT_NE(e.find("unknown key 'tracker.max_iteration'"), std::string::npos) << e;
  EXPECT_NE(e.find("max_iterations"), std::string::npos) << e;  // lists what is expected
}

TEST(Config, BadChoice) {
  std::string e = ErrorOf("silhouette:\n  method: magic\n");
  EXPECT_NE(e.find("silhouette.method"), std::string::npos) << e;
  EXPECT_NE(e.find("statistical"), std::string::npos) << e;
}

TEST(Config, SyntaxErrorHasLine) {
  std::string e = ErrorOf("rig:\n  simulation: {num_cameras: 3\n");
  EXPECT_NE(e.find("YAML syntax error"), std::string::npos) << e;
  EXPECT_NE(e.find("test.yaml:"), std::string::npos) << e;
}

TEST(Config, RealCamerasNeedIdAndCalibration) {
  std::string e = ErrorOf("rig:\n  cameras:\n    - name: a\n      driver: aravis\n");
  EXPECT_NE(e.find("rig.cameras[0].id"), std::string::npos) << e;
  e = ErrorOf("rig:\n  cameras:\n    - {name: a, driver: aravis, id: x}\n");
  EXPECT_NE(e.find("rig.calibration"), std::string::npos) << e;
  e = ErrorOf("rig:\n  calibration: r.yaml\n  cameras:\n    - {name: a, driver: aravis, id: x}\n    - {name: a, driver: aravis, id: y}\n");
  EXPECT_NE(e.find("unique"), std::string::npos) << e;
}

TEST(Config, BackgroundFilesAreForVideoCamerasAllOrNone) {
  const std::string head = "rig:\n  calibration: r.yaml\n  cameras:\n";
  DaemonConfig c = ParseConfig(head + "    - {name: a, driver: video, id: a.avi, background: a_bg.avi}\n"
                                      "    - {name: b, driver: video, id: b_%03d.png, background: b_bg.png}\n",
                               "test.yaml");
  ASSERT_EQ(c.rig.cameras.size(), 2u);
  EXPECT_EQ(c.rig.cameras[0].background, "a_bg.avi");
  EXPECT_EQ(c.rig.cameras[1].background, "b_bg.png");
  const DaemonConfig d = ParseConfig(ConfigToYaml(c), "roundtrip");
  EXPECT_EQ(d.rig.cameras[1].background, "b_bg.png");
  // Not for live cameras.
  std::string e = ErrorOf(head + "    - {name: a, driver: aravis, id: x, background: a_bg.avi}\n");
  EXPECT_NE(e.find("test.yaml:4: key 'rig.cameras[0].background'"), std::string::npos) << e;
  EXPECT_NE(e.find("video driver"), std::string::npos) << e;
  // Every camera or none: the camera without one is named.
  e = ErrorOf(head + "    - {name: a, driver: video, id: a.avi, background: a_bg.avi}\n"
                     "    - {name: b, driver: video, id: b.avi}\n");
  EXPECT_NE(e.find("rig.cameras[1].background"), std::string::npos) << e;
  EXPECT_NE(e.find("every camera or for none"), std::string::npos) << e;
  EXPECT_NE(e.find("none for b"), std::string::npos) << e;
  e = ErrorOf(head + "    - {name: a, driver: video, id: a.avi}\n"
                     "    - {name: b, driver: video, id: b.avi, background: b_bg.avi}\n");
  EXPECT_NE(e.find("rig.cameras[0].background"), std::string::npos) << e;
}

TEST(Config, MissingFile) {
  try {
    LoadConfigFile("/nonexistent/conetrackd.yaml");
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/conetrackd.yaml"), std::string::npos);
  }
}

TEST(Config, ControlModeIsOctal) {
  EXPECT_EQ(ParseConfig("outputs:\n  control:\n    mode: \"0600\"\n", "x").outputs.control_socket_mode, 0600);
  EXPECT_NE(ErrorOf("outputs:\n  control:\n    mode: \"rw\"\n").find("octal"), std::string::npos);
}

TEST(Config, TrackerInitChoicesAndGroundTruthOnlyInSimulation) {
  EXPECT_EQ(LoadDefaultConfig().tracker.init, "silhouettes");
  EXPECT_EQ(ParseConfig("tracker:\n  init: ground_truth\n", "t.yaml").tracker.init, "ground_truth");
  const std::string bad = ErrorOf("tracker:\n  init: psychic\n");
  EXPECT_NE(bad.find("test.yaml:2"), std::string::npos) << bad;
  EXPECT_NE(bad.find("tracker.init"), std::string::npos) << bad;
  EXPECT_NE(bad.find("ground_truth"), std::string::npos) << "the error lists the choices: " << bad;
  const std::string real = ErrorOf(
      "rig:\n  calibration: rig.json\n  cameras:\n    - {name: c0, driver: aravis, id: x}\n"
      "tracker:\n  init: ground_truth\n");
  EXPECT_NE(real.find("tracker.init"), std::string::npos) << real;
  // Round trip through ConfigToYaml (sessions store the configuration this way).
  DaemonConfig c = ParseConfig("tracker:\n  init: ground_truth\n", "t.yaml");
  EXPECT_EQ(ParseConfig(ConfigToYaml(c), "again").tracker.init, "ground_truth");
  EXPECT_EQ(LoadDefaultConfig().pipeline.queue_depth, 1);
}

TEST(Config, BacklogAndAsyncRecoveryKeys) {
  const DaemonConfig d = LoadDefaultConfig();
  EXPECT_TRUE(d.tracker.async_recovery);
  EXPECT_FALSE(d.tracker.async_reinitialise);
  EXPECT_EQ(d.tracker.recovery_buffer, 90);
  EXPECT_EQ(d.pipeline.tracker_backlog, 90);
  EXPECT_EQ(d.pipeline.silhouette_backlog, 8);
  const DaemonConfig c = ParseConfig(
      "tracker:\n  async_recovery: false\n  async_reinitialise: true\n  recovery_buffer: 7\npipeline:\n  tracker_backlog: 5\n"
      "  silhouette_backlog: 3\n", "t.yaml");
  EXPECT_FALSE(c.tracker.async_recovery);
  EXPECT_TRUE(c.tracker.async_reinitialise);
  EXPECT_EQ(c.tracker.recovery_buffer, 7);
  EXPECT_EQ(c.pipeline.tracker_backlog, 5);
  EXPECT_EQ(c.pipeline.silhouette_backlog, 3);
  // Round trip (sessions store the configuration as YAML; replay reads async_recovery from it).
  const DaemonConfig r = ParseConfig(ConfigToYaml(c), "again");
  EXPECT_FALSE(r.tracker.async_recovery);
  EXPECT_TRUE(r.tracker.async_reinitialise);
  EXPECT_EQ(r.tracker.recovery_buffer, 7);
  EXPECT_EQ(r.pipeline.tracker_backlog, 5);
  EXPECT_EQ(r.pipeline.silhouette_backlog, 3);
  const std::string bad = ErrorOf("pipeline:\n  tracker_backlog: 0\n");
  EXPECT_NE(bad.find("pipeline.tracker_backlog"), std::string::npos) << bad;
  EXPECT_NE(ErrorOf("tracker:\n  recovery_buffer: -1\n").find("tracker.recovery_buffer"), std::string::npos);
}

}  // namespace
}  // namespace conetrack::daemon
