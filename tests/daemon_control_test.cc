// Integration: conetrackd's control API, configuration errors and the systemd
// notify protocol, against the real binary on the simulated rig.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/stat.h>

#include <filesystem>

#include "tests/daemon_harness.h"

namespace conetrack::tests {
namespace {

bool Running(const nlohmann::json& s) { return s.value("state", "") == "running"; }

TEST(DaemonControl, EveryCommandAndBadRequestsGetClearReplies) {
  TempDir dir("control");
  WriteFile(dir / "c.yaml", TestRigYaml(dir.path()));
  DaemonProcess d;
  ASSERT_TRUE(d.Start(dir.path(), {"--config", dir / "c.yaml", "--no-record", "--quiet"}));
  ASSERT_TRUE(d.WaitControl(30)) << d.Log();
  // The socket file carries the configured permissions.
  struct stat sb {};
  ASSERT_EQ(stat(d.socket_path().c_str(), &sb), 0);
  EXPECT_TRUE(S_ISSOCK(sb.st_mode));
  EXPECT_EQ(sb.st_mode & 0777, 0660u);

  nlohmann::json s;
  ASSERT_TRUE(d.WaitStatus([](const nlohmann::json& j) {
    return Running(j) && j["frame_sets"]["published"].get<int>() > 5;
  }, 40, &s)) << s.dump() << d.Log();
  // status: the documented fields.
  for (const char* k : {"state", "uptime_s", "cameras", "frame_sets", "drops", "fps", "queues", "latency_ms",
                        "stage_ms", "tracker", "recording", "disk", "stream", "degraded"})
    EXPECT_TRUE(s.contains(k)) << "status lacks '" << k << "': " << s.dump();
  ASSERT_EQ(s["cameras"].size(), 6u);
  for (const auto& c : s["cameras"]) {
    EXPECT_TRUE(c.contains("fps") && c.contains("dropped") && c.contains("queue_fill")) << c.dump();
  }
  EXPECT_TRUE(s["latency_ms"].contains("median") && s["latency_ms"].contains("p99"));
  EXPECT_TRUE(s["tracker"].contains("rms_px") && s["tracker"].contains("iterations"));
  // The tracker's second starts, roll flips and residual jumps are counted (tracker.second_start, tracker.roll_flip,
  // tracker.rms_jump_recovery).
  ASSERT_TRUE(s["tracker"].contains("second_starts") && s["tracker"].contains("second_starts_kept") &&
              s["tracker"].contains("roll_flips") && s["tracker"].contains("roll_flips_kept") &&
              s["tracker"].contains("rms_jumps"))
      << s["tracker"].dump();
  EXPECT_LE(s["tracker"]["second_starts_kept"].get<int>(), s["tracker"]["second_starts"].get<int>());
  EXPECT_LE(s["tracker"]["roll_flips_kept"].get<int>(), s["tracker"]["roll_flips"].get<int>());
  EXPECT_TRUE(s["disk"].contains("free_mb"));
  EXPECT_EQ(s["recording"]["state"], "idle");

  // help lists every command.
  const nlohmann::json help = d.Command({{"cmd", "help"}});
  ASSERT_TRUE(help.value("ok", false)) << help.dump();
  for (const char* c : {"status", "record.start", "record.stop", "background.relearn", "tracker.reinit", "config.reload"})
    EXPECT_TRUE(help["commands"].contains(c)) << c;

  // record.start / record.stop.
  nlohmann::json r = d.Command({{"cmd", "record.start"}, {"name", "take1"}});
  ASSERT_TRUE(r.value("ok", false)) << r.dump();
  EXPECT_EQ(r["recording"]["state"], "recording");
  r = d.Command({{"cmd", "record.start"}, {"name", "take2"}});
  EXPECT_FALSE(r.value("ok", true)) << "a second recording while one runs must be refused: " << r.dump();
  EXPECT_FALSE(r.value("error", "").empty());
  ASSERT_TRUE(d.WaitStatus([](const nlohmann::json& j) {
    return j["recording"]["frame_sets_written"].get<int>() >= 20;
  }, 30, &s)) << s.dump();
  r = d.Command({{"cmd", "record.stop"}});
  ASSERT_TRUE(r.value("ok", false)) << r.dump();
  EXPECT_EQ(r["recording"]["name"], "take1");
  EXPECT_GE(r["recording"]["frame_sets_written"].get<int>(), 20);
  EXPECT_TRUE(std::filesystem::exists(dir / "sessions/take1/session.json"));
  EXPECT_TRUE(std::filesystem::exists(dir / "sessions/take1/frames.ctrk"));
  EXPECT_TRUE(std::filesystem::exists(dir / "sessions/take1/poses.tsv"));
  EXPECT_TRUE(std::filesystem::exists(dir / "sessions/take1/poses.bvh"));
  r = d.Command({{"cmd", "record.stop"}});
  EXPECT_FALSE(r.value("ok", true)) << "stop with no recording: " << r.dump();
  r = d.Command({{"cmd", "record.start"}, {"name", "take1"}});
  EXPECT_FALSE(r.value("ok", true)) << "an existing session name must be refused: " << r.dump();
  r = d.Command({{"cmd", "record.start"}, {"name", "../escape"}});
  EXPECT_FALSE(r.value("ok", true)) << r.dump();

  // tracker.reinit: the reset count goes up.
  const int resets0 = d.Status()["tracker"]["resets"].get<int>();
  r = d.Command({{"cmd", "tracker.reinit"}});
  ASSERT_TRUE(r.value("ok", false)) << r.dump();
  EXPECT_TRUE(d.WaitStatus([&](const nlohmann::json& j) { return j["tracker"]["resets"].get<int>() > resets0; }, 20,
                           &s)) << s.dump();

  // background.relearn: learning again, then running.
  const int learnt0 = d.Status()["frame_sets"]["learnt_background"].get<int>();
  r = d.Command({{"cmd", "background.relearn"}});
  ASSERT_TRUE(r.value("ok", false)) << r.dump();
  EXPECT_TRUE(d.WaitStatus([&](const nlohmann::json& j) {
    return Running(j) && j["frame_sets"]["learnt_background"].get<int>() >= learnt0 + 10;
  }, 30, &s)) << s.dump();

  // config.reload: re-reads the file; a broken file is refused and the old configuration stays.
  r = d.Command({{"cmd", "config.reload"}});
  ASSERT_TRUE(r.value("ok", false)) << r.dump();
  EXPECT_TRUE(r.contains("applied") && r.contains("needs_restart")) << r.dump();
  // Reloaded silhouette thresholds are pending until the next relearn, then in effect.
  s = d.Status();
  ASSERT_TRUE(s.contains("silhouette")) << s.dump();
  EXPECT_FALSE(s["silhouette"]["reload_pending"].get<bool>()) << s.dump();
  EXPECT_DOUBLE_EQ(s["silhouette"]["threshold_sigma"].get<double>(), 3.0) << s.dump();
  WriteFile(dir / "c.yaml", TestRigYaml(dir.path()) + "silhouette:\n  threshold_sigma: 4.5\n");
  r = d.Command({{"cmd", "config.reload"}});
  ASSERT_TRUE(r.value("ok", false)) << r.dump();
  s = d.Status();
  EXPECT_TRUE(s["silhouette"]["reload_pending"].get<bool>()) << s.dump();
  EXPECT_DOUBLE_EQ(s["silhouette"]["threshold_sigma"].get<double>(), 3.0) << "applied before the relearn: " << s.dump();
  const int learnt1 = s["frame_sets"]["learnt_background"].get<int>();
  r = d.Command({{"cmd", "background.relearn"}});
  ASSERT_TRUE(r.value("ok", false)) << r.dump();
  EXPECT_TRUE(d.WaitStatus([&](const nlohmann::json& j) {
    return Running(j) && j["frame_sets"]["learnt_background"].get<int>() >= learnt1 + 10 &&
           !j["silhouette"]["reload_pending"].get<bool>() && j["silhouette"]["threshold_sigma"].get<double>() == 4.5;
  }, 30, &s)) << "reloaded threshold not in effect after the relearn: " << s.dump();
  WriteFile(dir / "c.yaml", TestRigYaml(dir.path()) + "tracker_typo: 1\n");
  r = d.Command({{"cmd", "config.reload"}});
  EXPECT_FALSE(r.value("ok", true)) << r.dump();
  EXPECT_NE(r.value("error", "").find("tracker_typo"), std::string::npos) << r.dump();

  // Bad requests: clear errors, the daemon goes on.
  const std::vector<std::pair<std::string, std::string>> bad = {
      {"{not json", "JSON"},
      {"[1,2]", "object"},
      {"{\"name\":\"x\"}", "cmd"},
      {"{\"cmd\":\"fly\"}", "unknown command"},
      {"{\"cmd\":\"record.start\"}", "name"},
      {"{\"cmd\":\"record.start\",\"name\":7}", "string"},
      {"{\"cmd\":\"status\",\"bogus\":1}", "bogus"},
  };
  for (const auto& [req, expect] : bad) {
    r = d.CommandLine(req);
    EXPECT_FALSE(r.value("ok", true)) << req << " -> " << r.dump();
    const std::string e = r.value("error", "");
    EXPECT_NE(e.find(expect), std::string::npos) << req << " -> " << e;
    EXPECT_EQ(e.find("transport"), std::string::npos) << "the daemon must answer: " << e;
  }
  const uint64_t before = d.Status()["frame_sets"]["published"].get<uint64_t>();
  EXPECT_TRUE(d.WaitStatus([&](const nlohmann::json& j) {
    return j["frame_sets"]["published"].get<uint64_t>() > before + 5;
  }, 20)) << "the daemon goes on after bad requests";

  // The CLI client.
  std::string out;
  EXPECT_EQ(RunProgram({ConetrackPath(), "ctl", "--socket", d.socket_path(), "status", "--line"}, &out, 20), 0) << out;
  EXPECT_NE(out.find("fps"), std::string::npos) << out;
  EXPECT_NE(RunProgram({ConetrackPath(), "ctl", "--socket", d.socket_path(), "raw", "{\"cmd\":\"fly\"}"}, &out, 20), 0);
  EXPECT_NE(out.find("unknown command"), std::string::npos) << out;
  EXPECT_EQ(RunProgram({ConetrackPath(), "ctl", "stream", "--port", std::to_string(d.stream_port()), "--count", "3"},
                       &out, 20), 0) << out;
  EXPECT_NE(out.find("frame"), std::string::npos) << out;

  d.Signal(SIGTERM);
  EXPECT_EQ(d.Wait(30), 0) << d.Log();
  EXPECT_FALSE(std::filesystem::exists(d.socket_path())) << "the control socket is removed at exit";
}

TEST(DaemonControl, ConfigurationErrorNamesTheKeyAndExitsNonZero) {
  TempDir dir("badconfig");
  struct Case {
    std::string yaml, expect;
  } cases[] = {
      {"tracker:\n  max_iterations: -3\n", "tracker.max_iterations"},
      {"trigger:\n  fps: fast\n", "trigger.fps"},
      {"outputs:\n  tcp:\n    prot: 7400\n", "outputs.tcp.prot"},
      {"rig:\n  simulation: [1, 2]\n", "rig.simulation"},
  };
  for (const auto& c : cases) {
    WriteFile(dir / "bad.yaml", c.yaml);
    std::string out;
    const int rc = RunProgram({ConetrackdPath(), "--config", dir / "bad.yaml", "--frames", "10"}, &out, 30);
    EXPECT_NE(rc, 0) << c.yaml;
    EXPECT_NE(out.find(c.expect), std::string::npos) << "the error must name the key '" << c.expect << "': " << out;
    EXPECT_NE(out.find("bad.yaml:"), std::string::npos) << "the error must name the file and line: " << out;
  }
  std::string out;
  EXPECT_NE(RunProgram({ConetrackdPath(), "--config", dir / "missing.yaml"}, &out, 30), 0);
  EXPECT_NE(out.find("missing.yaml"), std::string::npos) << out;
  EXPECT_NE(RunProgram({ConetrackdPath(), "--frobnicate"}, &out, 30), 0);
  EXPECT_NE(out.find("--frobnicate"), std::string::npos) << out;
}

TEST(DaemonControl, NotifyProtocolReadyStatusWatchdogStopping) {
  TempDir dir("notify");
  WriteFile(dir / "c.yaml", TestRigYaml(dir.path()));
  NotifyListener notify(dir / "notify.sock");
  DaemonProcess d;
  ASSERT_TRUE(d.Start(dir.path(), {"--config", dir / "c.yaml", "--no-record", "--quiet"},
                      {{"NOTIFY_SOCKET", notify.path()}, {"WATCHDOG_USEC", "1000000"}}));
  bool ready = false, status = false, stopping = false;
  int pings = 0;
  const double t0 = NowS();
  while (NowS() - t0 < 40 && !(ready && status && pings >= 3)) {
    const std::string m = notify.Receive(500);
    if (m.find("READY=1") != std::string::npos) ready = true;
    if (m.find("STATUS=") != std::string::npos) status = true;
    if (m.find("WATCHDOG=1") != std::string::npos) ++pings;
  }
  EXPECT_TRUE(ready);
  EXPECT_TRUE(status);
  EXPECT_GE(pings, 3) << "WATCHDOG_USEC=1 s: pings every 0.5 s expected";
  d.Signal(SIGTERM);
  const double t1 = NowS();
  while (NowS() - t1 < 10 && !stopping) {
    if (notify.Receive(500).find("STOPPING=1") != std::string::npos) stopping = true;
  }
  EXPECT_TRUE(stopping);
  EXPECT_EQ(d.Wait(30), 0) << d.Log();
}

}  // namespace
}  // namespace conetrack::tests
