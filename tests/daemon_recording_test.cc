// Integration: recording sessions of conetrackd and `conetrack replay`.
//  - record 10 s (300 frame sets at 30 fps) live, then replay the session:
//    every pose identical to the live one; the replay runs as fast as it can
//    (its speed against real time is printed, not asserted);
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

TEST(DaemonRecording, RecordTenSecondsThenReplayIsIdentical) {
  TempDir dir("record");
  WriteFile(dir / "c.yaml", TestRigYaml(dir.path()));
  std::string out;
  const int rc = RunProgram({ConetrackdPath(), "--config", dir / "c.yaml", "--frames", "300", "--record", "take",
                             "--quiet"}, &out, 120);
  ASSERT_EQ(rc, 0) << out;
  const std::string session = dir / "sessions/take";
  ASSERT_TRUE(std::filesystem::exists(session + "/frames.ctrk")) << out;
  std::string reason;
  std::size_t poses = 0;
  const uint64_t sets = ReadSession(session, &reason, &poses);
  EXPECT_EQ(reason, "") << "a cleanly stopped session ends on a complete chunk";
  EXPECT_GE(sets, 280u) << "about 10 s at 30 fps (the recording starts once the background is learnt)";
  EXPECT_GE(poses, 250u) << "live poses recorded (some sets may be dropped on a loaded machine)";

  const double t0 = NowS();
  const int replay_rc = RunProgram({ConetrackPath(), "replay", session, "--quiet"}, &out, 300);
  const double secs = NowS() - t0;
  EXPECT_EQ(replay_rc, 0) << out;
  std::smatch m;
  ASSERT_TRUE(std::regex_search(out, m, std::regex("(\\d+) poses compared with the live ones: (\\d+) identical"))) << out;
  EXPECT_EQ(m[1], m[2]) << out;
  EXPECT_EQ(std::stoul(m[1]), poses) << "every live pose is compared";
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
  TempDir dir("kill9");
  TestRig rig;
  rig.chunk_frames = 10;
  WriteFile(dir / "c.yaml", TestRigYaml(dir.path(), rig));
  DaemonProcess d;
  ASSERT_TRUE(d.Start(dir.path(), {"--config", dir / "c.yaml", "--record", "crash", "--quiet"}));
  ASSERT_TRUE(d.WaitControl(30)) << d.Log();
  nlohmann::json s;
  ASSERT_TRUE(d.WaitStatus([](const nlohmann::json& j) {
    return j["recording"]["chunks"].get<int>() >= 8;
  }, 60, &s)) << s.dump() << d.Log();
  const int chunks_seen = s["recording"]["chunks"].get<int>();
  d.Signal(SIGKILL);
  EXPECT_EQ(d.Wait(10), 128 + SIGKILL);

  std::string reason;
  std::size_t poses = 0;
  const uint64_t sets = ReadSession(dir / "sessions/crash", &reason, &poses);
  std::printf("after kill -9: %llu frame sets, %zu poses readable (stop reason: '%s')\n",
              static_cast<unsigned long long>(sets), poses, reason.c_str());
  // Status counted chunks of both files; frames.ctrk holds at least
  // (chunks_seen / 2 - 1) complete chunks of 10 sets.
  EXPECT_GE(sets, static_cast<uint64_t>((chunks_seen / 2 - 1) * 10));
  EXPECT_GT(poses, 0u);
  // The crashed session replays, identically as far as it goes.
  std::string out;
  EXPECT_EQ(RunProgram({ConetrackPath(), "replay", dir / "sessions/crash", "--quiet"}, &out, 200), 0) << out;
  std::smatch m;
  ASSERT_TRUE(std::regex_search(out, m, std::regex("(\\d+) poses compared with the live ones: (\\d+) identical"))) << out;
  EXPECT_EQ(m[1], m[2]) << out;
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
  ASSERT_TRUE(d.WaitControl(30)) << d.Log();
  nlohmann::json s;
  ASSERT_TRUE(d.WaitStatus([](const nlohmann::json& j) {
    return j["recording"]["state"] == "stopped_disk_full";
  }, 90, &s)) << s.dump() << d.Log();
  const std::string message = s["recording"]["message"];
  EXPECT_NE(message.find("disk"), std::string::npos) << message;
  EXPECT_NE(message.find("min_free_mb"), std::string::npos) << "the message names the option: " << message;
  const uint64_t published = s["frame_sets"]["published"].get<uint64_t>();
  EXPECT_TRUE(d.WaitStatus([&](const nlohmann::json& j) {
    return j["frame_sets"]["published"].get<uint64_t>() > published + 20;
  }, 30, &s)) << "tracking goes on after the recording stopped: " << s.dump();
  EXPECT_EQ(s["recording"]["state"], "stopped_disk_full");
  d.Signal(SIGTERM);
  EXPECT_EQ(d.Wait(30), 0) << d.Log();
  std::string reason;
  std::size_t poses = 0;
  const uint64_t sets = ReadSession(disk.dir + "/big", &reason, &poses);
  EXPECT_GT(sets, 0u) << reason;
  EXPECT_EQ(reason, "") << "what was written before the guard stopped it is complete";
}

}  // namespace
}  // namespace conetrack::tests
