// Integration: conetrackd on the simulated rig streams poses to TCP clients.
//  - a client reads 300 pose messages: every one well-formed (decodes, 54
//    parameters, one pose and one joint centre per part), frame numbers
//    strictly increasing, poses near the simulation's ground truth;
//  - a slow client and a dead client (never reads) do not stall the pipeline:
//    the fast client keeps receiving every published pose, the pipeline's
//    output rate with them connected is comparable to the rate without them,
//    and the slow/dead clients' drops are counted in `status`.
#include <gtest/gtest.h>
#include <signal.h>
#include <unistd.h>

#include <cmath>

#include "daemon/pose_message.h"
#include "tests/daemon_harness.h"

namespace conetrack::tests {
namespace {

// One line received by the stream test's fast client: it must be JSON and
// never a drop notice. For a pose, *frame is its frame number, which must
// follow *prev (and becomes it); -1 for the other message types.
void TakeFastClientLine(const std::string& line, int64_t* prev, int64_t* frame) {
  *frame = -1;
  nlohmann::json j = nlohmann::json::parse(line, nullptr, false);
  ASSERT_FALSE(j.is_discarded());
  ASSERT_NE(j["type"], "dropped") << "the fast client must lose nothing: " << line;
  if (j["type"] != "pose") return;
  *frame = j["frame"].get<int64_t>();
  EXPECT_GT(*frame, *prev);
  *prev = *frame;
}

// Mean joint-centre error (mm) a tracked pose may have on the simulated rig
// before the test calls it wrong: loose on purpose (tracking quality is the
// tracker's tests' business); a pose from the wrong body or frame is metres off.
constexpr double kMaxMeanErrorMm = 200.0;

TEST(DaemonStream, ThreeHundredWellFormedPosesAndSlowClientsNeverStall) {
  TempDir dir("stream");
  WriteFile(dir / "c.yaml", TestRigYaml(dir.path()));
  DaemonProcess d;
  ASSERT_TRUE(d.Start(dir.path(), {"--config", dir / "c.yaml", "--no-record"}));
  ASSERT_TRUE(d.WaitControl(30)) << d.Log();
  const int port = d.stream_port();
  ASSERT_GT(port, 0);

  LineClient fast;
  ASSERT_TRUE(fast.Connect(port));
  std::string line;
  ASSERT_TRUE(fast.ReadLine(&line, 10000));
  const nlohmann::json hello = nlohmann::json::parse(line);
  EXPECT_EQ(hello["type"], "hello");
  EXPECT_EQ(hello["protocol"], daemon::kPoseProtocolVersion);
  const std::size_t num_parts = hello["parts"].size();
  EXPECT_EQ(hello["params"].size(), 54u);
  EXPECT_EQ(num_parts, 19u);

  // Phase 1: 300 poses with only the fast client connected.
  int have = 0, tracked = 0, accurate = 0;
  int64_t last_frame = -1;
  double t_first = 0, t_last = 0;
  while (have < 300) {
    ASSERT_TRUE(fast.ReadLine(&line, 20000)) << "no pose within 20 s after " << have << "\n" << d.Log();
    nlohmann::json j = nlohmann::json::parse(line, nullptr, false);
    ASSERT_FALSE(j.is_discarded()) << line;
    if (j["type"] == "dropped") continue;  // a notice, not a pose
    ASSERT_EQ(j["type"], "pose") << line;
    daemon::PoseSample s;
    std::string error;
    ASSERT_TRUE(daemon::DecodePose(line, &s, &error)) << error << "\n" << line;
    ASSERT_EQ(s.params.size(), 54u);
    ASSERT_EQ(s.parts.size(), num_parts);
    ASSERT_EQ(s.joints_m.size(), num_parts);
    for (const auto& p : s.parts) ASSERT_NEAR(p.rotation.norm(), 1.0, 1e-5);
    EXPECT_GT(static_cast<int64_t>(s.frame), last_frame) << "frame numbers must increase";
    last_frame = static_cast<int64_t>(s.frame);
    EXPECT_GT(s.output_time_ns, s.trigger_time_ns);
    EXPECT_EQ(s.cameras_total, 6);
    if (s.status == daemon::TrackStatus::kTracking) {
      ++tracked;
      ASSERT_GE(s.ground_truth_error_mm, 0) << "the simulated rig must report the ground-truth error";
      if (s.ground_truth_error_mm < kMaxMeanErrorMm) ++accurate;
    }
    if (have == 0) t_first = NowS();
    t_last = NowS();
    ++have;
  }
  const double rate_alone = (have - 1) / std::max(t_last - t_first, 1e-3);
  std::printf("phase 1: 300 poses, %d tracking, %d within %.0f mm of the truth; %.1f poses/s\n", tracked, accurate,
              kMaxMeanErrorMm, rate_alone);
  EXPECT_GT(tracked, 150) << "most frames should be tracked on the simulated rig";
  EXPECT_GE(accurate, tracked * 9 / 10);

  // Phase 2: a dead client (connects, never reads, tiny receive window) and a
  // slow one (one line per second).
  LineClient dead, slow;
  ASSERT_TRUE(dead.Connect(port, 2048));
  ASSERT_TRUE(slow.Connect(port, 2048));
  // The count is taken between two frame numbers the daemon reported
  // (status.frame_sets.last_frame, the last pose published) with the number of
  // poses published then, so the poses queued or in flight to the fast client
  // when a status is taken do not count as lost (on a loaded machine a status
  // round trip takes long enough for several poses to be published).
  const nlohmann::json st0 = d.Status();
  ASSERT_TRUE(st0.value("ok", false)) << st0.dump();
  const uint64_t published0 = st0["frame_sets"]["published"].get<uint64_t>();
  const int64_t from_frame = st0["frame_sets"]["last_frame"].get<int64_t>();
  int received = 0;
  int64_t prev = last_frame;
  bool gap = false;
  const double t0 = NowS();
  double next_slow = t0;
  while (NowS() - t0 < 12) {
    if (NowS() >= next_slow) {
      std::string l;
      slow.ReadLine(&l, 10);
      next_slow += 1.0;
    }
    if (!fast.ReadLine(&line, 200)) continue;
    int64_t f = -1;
    ASSERT_NO_FATAL_FAILURE(TakeFastClientLine(line, &prev, &f));
    if (f < 0) continue;  // not a pose
    if (f > from_frame) ++received;
  }
  const double elapsed = NowS() - t0;
  nlohmann::json st = d.Status();
  ASSERT_TRUE(st.value("ok", false));
  const uint64_t published1 = st["frame_sets"]["published"].get<uint64_t>();
  const int64_t to_frame = st["frame_sets"]["last_frame"].get<int64_t>();
  // Read what was published up to to_frame and is still on its way.
  int backlog = 0;
  while (prev < to_frame) {
    ASSERT_TRUE(fast.ReadLine(&line, 10000)) << "the fast client got nothing within 10 s; last frame " << prev
                                             << ", the daemon published up to " << to_frame;
    int64_t f = -1;
    ASSERT_NO_FATAL_FAILURE(TakeFastClientLine(line, &prev, &f));
    if (f < 0) continue;  // not a pose
    if (f > from_frame && f <= to_frame) ++received, ++backlog;
  }
  const double rate_with = (published1 - published0) / elapsed;
  uint64_t bad_drops = 0, fast_drops = 0;
  ASSERT_EQ(st["stream"]["clients"].size(), 3u) << st["stream"].dump();
  for (const auto& c : st["stream"]["clients"]) {
    if (c["sent"].get<uint64_t>() > 300) fast_drops += c["dropped"].get<uint64_t>();
    else bad_drops += c["dropped"].get<uint64_t>();
  }
  std::printf("phase 2 (slow + dead clients): %.1f poses/s published (%.1f alone), %llu published after frame %lld up "
              "to frame %lld, fast client got %d of them (%d read after the status), slow/dead clients' drops %llu\n",
              rate_with, rate_alone, static_cast<unsigned long long>(published1 - published0),
              static_cast<long long>(from_frame), static_cast<long long>(to_frame), received, backlog,
              static_cast<unsigned long long>(bad_drops));
  (void)gap;
  EXPECT_EQ(fast_drops, 0u);
  EXPECT_GT(bad_drops, 0u) << "the slow and dead clients' messages must be dropped and counted: " << st["stream"].dump();
  // +-2: a status reads last_frame and the published count a moment apart.
  EXPECT_GE(received + 2, static_cast<int>(published1 - published0))
      << "the fast client must receive every pose published between frames " << from_frame << " and " << to_frame;
  // Same-run ratio, loose: the machine is shared, but a pipeline stalled by a
  // client would publish nothing at all.
  EXPECT_GT(rate_with, 0.5 * rate_alone);

  d.Signal(SIGTERM);
  // The fast client is told goodbye.
  bool bye = false;
  for (int i = 0; i < 2000 && fast.ReadLine(&line, 10000); ++i) {
    if (line.find("\"type\":\"bye\"") != std::string::npos) { bye = true; break; }
  }
  EXPECT_TRUE(bye) << "a clean stop sends {\"type\":\"bye\"}";
  EXPECT_EQ(d.Wait(30), 0) << d.Log();
}

}  // namespace
}  // namespace conetrack::tests
