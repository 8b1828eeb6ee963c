// Integration: recording sessions of conetrackd and `conetrack replay`.
//  - record 300 frame sets (10 s at 30 fps) live, then replay the session:
//    every pose identical to the live one; the replay runs as fast as it can
//    (its speed against real time is printed, not asserted). Nothing here
//    depends on the machine's load: counts are compared with the session's own
//    summary, deadlines are 10-30x the slowest step measured at load 8-13
//    (daemon/README.md), and a failure message carries the exit code, the
//    duration, the session summary and any binary relinked during the test;
//  - kill -9 during a recording: the session is readable up to its last
//    complete chunk and replays identically that far;
//  - the disk-space guard stops the recording with a clear status while
//    tracking goes on.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/mount.h>
#include <unistd.h>

#include <filesystem>
#include <regex>

#include "daemon/recording_session.h"
#include "tests/daemon_harness.h"

namespace conetrack::tests {
namespace {

// Reads a whole session with the library reader; returns the frame sets read.
uint64_t ReadSession(const std::string& dir, std::string* stop_reason, std::size_t* poses) {
  daemon::SessionReader r;
  std::string error;
  if (!r.Open(dir, &error)) {
    *stop_reason = "cannot open: " + error;
    return 0;
  }
  daemon::FrameSetPtr s;
  uint64_t n = 0;
  while (r.Next(&s)) ++n;
  *stop_reason = r.stop_reason();
  *poses = r.poses().size();
  return n;
}

// The summary the recorder wrote into session.json at stop, as one line for
// failure messages and the test log.
nlohmann::json SessionSummary(const std::string& session) {
  nlohmann::json j = nlohmann::json::parse(ReadFile(session + "/session.json"), nullptr, false);
  if (j.is_discarded()) return {{"error", session + "/session.json: unreadable"}};
  nlohmann::json s;
  for (const char* k : {"complete", "stop_state", "stop_message", "frame_sets_written", "frame_sets_dropped",
                        "poses_written", "first_frame", "last_frame", "seconds"})
    if (j.contains(k)) s[k] = j[k];
  return s;
}

TEST(DaemonRecording, RecordTenSecondsThenReplayIsIdentical) {
  const BinaryStamp binaries;
  TempDir dir("record");
  WriteFile(dir / "c.yaml", TestRigYaml(dir.path()));
  std::string out;
  double t0 = NowS();
  const int rc = RunProgram({ConetrackdPath(), "--config", dir / "c.yaml", "--frames", "300", "--record", "take",
                             "--quiet"}, &out, 120);
  const double live_s = NowS() - t0;
  ASSERT_EQ(rc, 0) << "conetrackd --frames 300 --record take: exit code " << rc << " after " << live_s
                   << " s (-1: killed at the 120 s timeout)\n" << out << binaries.Changes();
  const std::string live_out = out;
  const std::string session = dir / "sessions/take";
  ASSERT_TRUE(std::filesystem::exists(session + "/frames.ctrk")) << out;
  const nlohmann::json summary = SessionSummary(session);
  std::string reason;
  std::size_t poses = 0;
  const uint64_t sets = ReadSession(session, &reason, &poses);
  std::printf("live: %.1f s; session summary %s; read back %llu frame sets, %zu poses\n", live_s,
              summary.dump().c_str(), static_cast<unsigned long long>(sets), poses);
  EXPECT_EQ(reason, "") << "a cleanly stopped session ends on a complete chunk; " << summary.dump();
  // What the recorder says it wrote is what the reader reads back. How many
  // sets that is depends on the machine's load (the recording starts once the
  // background is learnt, the pipeline drops sets under overload), so the
  // counts are compared with the session's own summary, not with constants.
  EXPECT_EQ(summary.value("stop_state", ""), "stopped") << summary.dump();
  EXPECT_EQ(sets, summary.value("frame_sets_written", uint64_t{0})) << summary.dump();
  EXPECT_EQ(poses, summary.value("poses_written", uint64_t{0})) << summary.dump();
  EXPECT_EQ(summary.value("frame_sets_dropped", uint64_t{1}), 0u)
      << "the recorder's writer fell behind and dropped frame sets (their poses cannot be replayed): "
      << summary.dump();
  // Set numbers are consecutive: every set acquired while recording was
  // written or counted as dropped.
  EXPECT_EQ(summary.value("frame_sets_written", uint64_t{0}) + summary.value("frame_sets_dropped", uint64_t{0}),
            summary.value("last_frame", uint64_t{0}) - summary.value("first_frame", uint64_t{0}) + 1)
      << summary.dump();
  // --frames 300 counts from the moment the recording has started: every
  // one of those 300 sets is in it, however loaded the machine.
  EXPECT_GE(sets, 300u) << "--frames 300 --record: " << summary.dump() << "\n" << live_out;
  EXPECT_GE(poses, 30u) << "at least 1 s of poses (the rest dropped by the overload policy): " << summary.dump()
                        << "\n" << live_out;

  t0 = NowS();
  const int replay_rc = RunProgram({ConetrackPath(), "replay", session, "--quiet"}, &out, 300);
  const double secs = NowS() - t0;
  EXPECT_EQ(replay_rc, 0) << "conetrack replay: exit code " << replay_rc << " after " << secs
                          << " s (3: poses differ, -1: killed at the 300 s timeout); session " << summary.dump()
                          << "\n" << out << binaries.Changes();
  std::smatch m;
  ASSERT_TRUE(std::regex_search(out, m, std::regex("(\\d+) poses compared with the live ones: (\\d+) identical")))
      << out << binaries.Changes();
  EXPECT_EQ(m[1], m[2]) << out << binaries.Changes();
  EXPECT_EQ(std::stoul(m[1]), poses) << "every live pose is compared\n" << out;
  std::printf("replay of %llu frame sets (%zu poses) took %.1f s for a 10 s recording\n",
              static_cast<unsigned long long>(sets), poses, secs);

  // A poses-only session cannot be replayed: a clear error.
  ASSERT_EQ(RunProgram({ConetrackdPath(), "--config", dir / "c.yaml", "--frames", "20", "--quiet"}, &out, 60), 0) << out;
  std::string poses_only;
  for (const auto& e : std::filesystem::directory_iterator(dir / "sessions"))
    if (e.path().filename().string().rfind("run-", 0) == 0) poses_only = e.path();
  ASSERT_FALSE(poses_only.empty());
  EXPECT_TRUE(std::filesystem::exists(poses_only + "/poses.tsv"));
  EXPECT_EQ(RunProgram({ConetrackPath(), "replay", poses_only}, &out, 30), 1);
  EXPECT_NE(out.find("poses only"), std::string::npos) << out;
}

TEST(DaemonRecording, KillNineLeavesEverythingUpToTheLastChunkReadable) {
  const BinaryStamp binaries;
  TempDir dir("kill9");
  TestRig rig;
  rig.chunk_frames = 10;
  WriteFile(dir / "c.yaml", TestRigYaml(dir.path(), rig));
  DaemonProcess d;
  ASSERT_TRUE(d.Start(dir.path(), {"--config", dir / "c.yaml", "--record", "crash", "--quiet"}));
  double t0 = NowS();
  ASSERT_TRUE(d.WaitControl(30)) << "no control socket after 30 s\n" << d.Log() << binaries.Changes();
  const double control_s = NowS() - t0;
  nlohmann::json s;
  t0 = NowS();
  ASSERT_TRUE(d.WaitStatus([](const nlohmann::json& j) {
    return j["recording"]["chunks"].get<int>() >= 8;
  }, 60, &s)) << "fewer than 8 chunks of frames.ctrk after 60 s; last status: " << s.dump() << d.Log();
  const int chunks_seen = s["recording"]["chunks"].get<int>();
  std::printf("control socket after %.1f s, %d chunks after %.1f s more\n", control_s, chunks_seen, NowS() - t0);
  d.Signal(SIGKILL);
  EXPECT_EQ(d.Wait(10), 128 + SIGKILL);

  std::string reason;
  std::size_t poses = 0;
  const uint64_t sets = ReadSession(dir / "sessions/crash", &reason, &poses);
  std::printf("after kill -9: %llu frame sets, %zu poses readable (stop reason: '%s')\n",
              static_cast<unsigned long long>(sets), poses, reason.c_str());
  // status.recording.chunks counts the chunks of frames.ctrk written, one
  // write() each: the first holds the background sets, every other one 10
  // acquired sets, and all of them survive kill -9.
  EXPECT_GE(sets, static_cast<uint64_t>((chunks_seen - 1) * 10)) << "chunks seen in status: " << chunks_seen;
  EXPECT_GT(poses, 0u);
  // The crashed session replays, identically as far as it goes.
  std::string out;
  t0 = NowS();
  const int replay_rc = RunProgram({ConetrackPath(), "replay", dir / "sessions/crash", "--quiet"}, &out, 200);
  EXPECT_EQ(replay_rc, 0) << "conetrack replay: exit code " << replay_rc << " after " << NowS() - t0
                          << " s (3: poses differ, -1: killed at the 200 s timeout)\n" << out << binaries.Changes();
  std::smatch m;
  ASSERT_TRUE(std::regex_search(out, m, std::regex("(\\d+) poses compared with the live ones: (\\d+) identical")))
      << out << binaries.Changes();
  EXPECT_EQ(m[1], m[2]) << out << binaries.Changes();
  EXPECT_GT(std::stoul(m[1]), 0u) << out;
}

// A small file system for the recordings: a tmpfs when we may mount one
// (root), else a threshold just below the current free space.
struct SmallDisk {
  std::string dir;
  double min_free_mb = 0;
  bool mounted = false;
  explicit SmallDisk(const std::string& base) {
    dir = base + "/small";
    std::filesystem::create_directories(dir);
    if (geteuid() == 0 && mount("tmpfs", dir.c_str(), "tmpfs", 0, "size=24m") == 0) {
      mounted = true;
      min_free_mb = 12;  // room for ~12 MiB of frames: stops after a few seconds
    } else {
      min_free_mb = std::max(0.0, daemon::FreeSpaceMb(dir) - 16);
    }
  }
  ~SmallDisk() {
    if (mounted) umount2(dir.c_str(), MNT_DETACH);
  }
};

TEST(DaemonRecording, DiskGuardStopsRecordingAndTrackingGoesOn) {
  TempDir dir("diskfull");
  SmallDisk disk(dir.path());
  std::printf("recording on %s (%s), min_free_mb %.0f\n", disk.dir.c_str(),
              disk.mounted ? "24 MiB tmpfs" : "threshold below the free space", disk.min_free_mb);
  TestRig rig;
  rig.recording_dir = disk.dir;
  rig.min_free_mb = disk.min_free_mb;
  WriteFile(dir / "c.yaml", TestRigYaml(dir.path(), rig));
  DaemonProcess d;
  ASSERT_TRUE(d.Start(dir.path(), {"--config", dir / "c.yaml", "--record", "big", "--quiet"}));
  double t0 = NowS();
  ASSERT_TRUE(d.WaitControl(30)) << "no control socket after 30 s\n" << d.Log();
  const double control_s = NowS() - t0;
  nlohmann::json s;
  t0 = NowS();
  ASSERT_TRUE(d.WaitStatus([](const nlohmann::json& j) {
    return j["recording"]["state"] == "stopped_disk_full";
  }, 90, &s)) << "the recording did not stop for the disk guard within 90 s; last status: " << s.dump() << d.Log();
  std::printf("control socket after %.1f s, disk guard stopped the recording %.1f s later\n", control_s, NowS() - t0);
  const std::string message = s["recording"]["message"];
  EXPECT_NE(message.find("disk"), std::string::npos) << message;
  EXPECT_NE(message.find("min_free_mb"), std::string::npos) << "the message names the option: " << message;
  const uint64_t published = s["frame_sets"]["published"].get<uint64_t>();
  t0 = NowS();
  EXPECT_TRUE(d.WaitStatus([&](const nlohmann::json& j) {
    return j["frame_sets"]["published"].get<uint64_t>() > published + 20;
  }, 30, &s)) << "tracking goes on after the recording stopped: " << s.dump();
  std::printf("20 more poses published %.1f s after the stop\n", NowS() - t0);
  EXPECT_EQ(s["recording"]["state"], "stopped_disk_full");
  d.Signal(SIGTERM);
  t0 = NowS();
  EXPECT_EQ(d.Wait(30), 0) << "exit code after SIGTERM (-1: still running after 30 s)\n" << d.Log();
  std::printf("clean stop after SIGTERM took %.1f s\n", NowS() - t0);
  std::string reason;
  std::size_t poses = 0;
  const uint64_t sets = ReadSession(disk.dir + "/big", &reason, &poses);
  EXPECT_GT(sets, 0u) << reason;
  EXPECT_EQ(reason, "") << "what was written before the guard stopped it is complete";
}

}  // namespace
}  // namespace conetrack::tests
