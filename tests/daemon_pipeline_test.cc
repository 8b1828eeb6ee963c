// Integration (in process): the daemon's pipeline on the simulated rig under
// overload and with a camera that disappears.
//  - overload: frames arrive faster than the tracker fits them; whole frame
//    sets are dropped and counted (acquired = learnt + published + dropped),
//    published frame numbers increase, the latency stays bounded by the
//    stages' own costs (queues of depth 1 never let work pile up), also with
//    the default tracker backlog (it bridges stalls, not overload);
//  - start-up: the sets behind the slow first fit wait in the tracker's
//    backlog and are all tracked;
//  - degraded rig: a camera withheld from the pipeline (LiveSource's test
//    hook, as if unplugged) leaves the others running; the status says which
//    camera is missing, poses keep coming from the cameras left, and the
//    camera is used again when it comes back. With fewer than two cameras the
//    status is no_data and the pipeline still runs.
#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <mutex>
#include <thread>

#include "daemon/sources.h"
#include "tests/daemon_harness.h"

namespace conetrack::tests {
namespace {

daemon::DaemonConfig SmallRig(const std::string& dir, double fps) {
  daemon::DaemonConfig c = daemon::LoadDefaultConfig();
  c.rig.simulation.width = 320;
  c.rig.simulation.height = 240;
  c.trigger.fps = fps;
  c.tracker.init = "ground_truth";
  c.outputs.tcp_enabled = false;
  c.outputs.control_socket = dir + "/control.sock";
  c.recording.directory = dir + "/sessions";
  return c;
}

// A trigger rate that overloads this machine: `factor` x what the slower of the silhouette and tracker stages
// sustain, measured on a short run at 30 fps (at least 90 fps). A fixed rate (90 fps until session 10) overloads a
// slow or busy machine but not a fast one: 320x240 sets cost 6-7 ms in the tracker on an idle one.
double OverloadFps(const std::string& dir, double factor) {
  daemon::DaemonConfig c = SmallRig(dir, 30);
  daemon::LivePipeline lp = daemon::BuildLivePipeline(c, {});
  CollectedPoses got;
  lp.pipeline->SetPoseCallback([&](const daemon::PoseSample& s) { got.Add(s); });
  std::string error;
  if (!lp.pipeline->Start(&error)) return 90;
  WaitFor([&] { return got.size() >= 20; }, 30);
  lp.pipeline->Stop("test");
  const nlohmann::json st = lp.pipeline->Status();
  const double ms = std::max(st["stage_ms"]["tracker"]["median"].get<double>(),
                             st["stage_ms"]["silhouette"]["median"].get<double>());
  const double fps = std::max(90.0, factor * 1000.0 / std::max(ms, 1.0));
  std::printf("overload rate: stages cost %.2f ms per set at 30 fps -> %.0f fps\n", ms, fps);
  return fps;
}

TEST(DaemonPipeline, OverloadDropsWholeFrameSetsAndCountsThem) {
  TempDir dir("overload");
  // 3 x what the stages sustain (OverloadFps) of 6 cameras.
  // Backlogs of 1: every queue of depth 1, each stage takes the newest set.
  daemon::DaemonConfig c = SmallRig(dir.path(), OverloadFps(dir.path(), 3));
  c.pipeline.tracker_backlog = 1;
  c.pipeline.silhouette_backlog = 1;
  daemon::LivePipeline lp = daemon::BuildLivePipeline(c, {});
  CollectedPoses got;
  lp.pipeline->SetPoseCallback([&](const daemon::PoseSample& s) { got.Add(s); });
  std::string error;
  ASSERT_TRUE(lp.pipeline->Start(&error)) << error;
  ASSERT_TRUE(WaitFor([&] { return got.size() >= 40; }, 60)) << lp.pipeline->Status().dump();
  const nlohmann::json running = lp.pipeline->Status();
  lp.pipeline->Stop("test");
  const nlohmann::json st = lp.pipeline->Status();
  const auto& fs = st["frame_sets"];
  const uint64_t acquired = fs["acquired"], learnt = fs["learnt_background"], published = fs["published"],
                 dropped = fs["dropped_overload"];
  std::printf("overload: %llu acquired, %llu learnt, %llu published, %llu dropped; latency %s; stages %s\n",
              static_cast<unsigned long long>(acquired), static_cast<unsigned long long>(learnt),
              static_cast<unsigned long long>(published), static_cast<unsigned long long>(dropped),
              st["latency_ms"].dump().c_str(), st["stage_ms"].dump().c_str());
  EXPECT_GT(dropped, 0u) << "a rate above the stages' must overload the pipeline";
  EXPECT_EQ(acquired, learnt + published + dropped) << "every frame set is learnt, published or counted as dropped";
  EXPECT_EQ(published, got.size());
  for (std::size_t i = 1; i < got.poses.size(); ++i) EXPECT_GT(got.poses[i].frame, got.poses[i - 1].frame);
  // Drops reach the stream too: the last message carries the running count.
  EXPECT_GT(got.poses.back().drops.frame_sets, 0u);
  // Bounded latency: with queues of depth 1 a set waits at most for the set
  // in progress in each stage, so trigger-to-output stays within a few
  // stage costs, however long the run (a queue that piled up would grow).
  const double stages = st["stage_ms"]["silhouette"]["p99"].get<double>() + st["stage_ms"]["tracker"]["p99"].get<double>() +
                        st["stage_ms"]["output"]["p99"].get<double>();
  EXPECT_LT(st["latency_ms"]["median"].get<double>(), 3 * stages + 100) << st.dump();
  // Acquisition never blocks: the cameras lost (almost) nothing.
  EXPECT_LE(st["drops"]["camera_frames"].get<double>(), 0.05 * 6 * acquired) << st["cameras"].dump();
  EXPECT_EQ(running["state"], "running");
}

// With the default tracker backlog: a sustained overload (every fit a little
// slower than the frame period, no stall) is not queued in the backlog: the
// tracker takes the newest set and the rest are dropped and counted, so the
// latency stays bounded by the stages' costs as with queues of depth 1.
TEST(DaemonPipeline, SustainedOverloadIsNotQueuedInTheBacklog) {
  TempDir dir("overload_backlog");
  // 1.5 x what the stages sustain: every fit a little slower than the frame period.
  daemon::DaemonConfig c = SmallRig(dir.path(), OverloadFps(dir.path(), 1.5));
  ASSERT_GT(c.pipeline.tracker_backlog, 20) << "the default backlog";
  daemon::LivePipeline lp = daemon::BuildLivePipeline(c, {});
  CollectedPoses got;
  lp.pipeline->SetPoseCallback([&](const daemon::PoseSample& s) { got.Add(s); });
  std::string error;
  ASSERT_TRUE(lp.pipeline->Start(&error)) << error;
  ASSERT_TRUE(WaitFor([&] { return got.size() >= 80; }, 120)) << lp.pipeline->Status().dump();
  lp.pipeline->Stop("test");
  const nlohmann::json st = lp.pipeline->Status();
  const auto& fs = st["frame_sets"];
  const uint64_t acquired = fs["acquired"], learnt = fs["learnt_background"], published = fs["published"],
                 dropped = fs["dropped_overload"];
  std::printf("overload, default backlog: %llu acquired, %llu learnt, %llu published, %llu dropped; backlog %s; latency %s\n",
              static_cast<unsigned long long>(acquired), static_cast<unsigned long long>(learnt),
              static_cast<unsigned long long>(published), static_cast<unsigned long long>(dropped),
              st["backlog"].dump().c_str(), st["latency_ms"].dump().c_str());
  EXPECT_GT(dropped, 0u) << "a rate above the stages' must overload the pipeline";
  EXPECT_EQ(acquired, learnt + published + dropped) << "after Stop() every set is learnt, published or dropped";
  EXPECT_EQ(published, got.size());
  for (std::size_t i = 1; i < got.poses.size(); ++i) EXPECT_GT(got.poses[i].frame, got.poses[i - 1].frame);
  // Not queued: the tracker's input never held (nearly) the backlog's capacity.
  EXPECT_LT(st["backlog"]["max_depth"].get<int>(), st["backlog"]["capacity"].get<int>()) << st["backlog"].dump();
  // Bounded latency: a few stage costs (plus the silhouette stage's short
  // queue), not the backlog's length.
  const double tracker_p99 = st["stage_ms"]["tracker"]["p99"].get<double>();
  const double sil_p99 = st["stage_ms"]["silhouette"]["p99"].get<double>();
  const int sil_cap = st["backlog"]["silhouette"]["capacity"].get<int>();
  EXPECT_LT(st["latency_ms"]["median"].get<double>(), 3 * tracker_p99 + (sil_cap + 3) * sil_p99 + 100) << st.dump();
}

// The start-up initialisation (automatic, from the silhouettes) is slower
// than a frame period; the sets that arrive meanwhile wait in the tracker's
// backlog and are tracked afterwards, in order: none is dropped.
TEST(DaemonPipeline, TheSetsArrivingDuringTheFirstFitAreTrackedNotDropped) {
  TempDir dir("startup");
  daemon::DaemonConfig c = SmallRig(dir.path(), 15);
  c.tracker.init = "silhouettes";
  daemon::LivePipeline lp = daemon::BuildLivePipeline(c, {});
  CollectedPoses got;
  lp.pipeline->SetPoseCallback([&](const daemon::PoseSample& s) { got.Add(s); });
  std::string error;
  ASSERT_TRUE(lp.pipeline->Start(&error)) << error;
  ASSERT_TRUE(WaitFor([&] { return got.size() >= 45; }, 120)) << lp.pipeline->Status().dump();
  const nlohmann::json st = lp.pipeline->Status();
  lp.pipeline->Stop("test");
  std::printf("start-up: backlog %s; tracker %s\n", st["backlog"].dump().c_str(), st["stage_ms"]["tracker"].dump().c_str());
  EXPECT_EQ(st["backlog"]["dropped"].get<uint64_t>(), 0u) << st.dump();
  EXPECT_GT(st["stage_ms"]["tracker"]["max"].get<double>(), 1000.0 / 15)
      << "the first fit should take longer than a frame period (else this test shows nothing)";
  EXPECT_GT(st["backlog"]["max_depth"].get<int>(), 1) << "sets waited behind the first fit";
  std::lock_guard<std::mutex> lock(got.mutex);
  for (std::size_t i = 1; i < got.poses.size(); ++i)
    EXPECT_EQ(got.poses[i].frame, got.poses[i - 1].frame + 1) << "no gap: every set after the background is tracked";
}

TEST(DaemonPipeline, ACameraThatDisappearsLeavesTheOthersRunning) {
  TempDir dir("degraded");
  daemon::LivePipeline lp = daemon::BuildLivePipeline(SmallRig(dir.path(), 15), {});
  CollectedPoses got;
  lp.pipeline->SetPoseCallback([&](const daemon::PoseSample& s) { got.Add(s); });
  std::string error;
  ASSERT_TRUE(lp.pipeline->Start(&error)) << error;
  ASSERT_TRUE(WaitFor([&] { return got.size() >= 10; }, 60)) << lp.pipeline->Status().dump();
  EXPECT_FALSE(lp.pipeline->Status()["degraded"].get<bool>());

  lp.source->SetCameraDisabled(2, true);
  const std::size_t n0 = got.size();
  ASSERT_TRUE(WaitFor([&] { return got.size() >= n0 + 15; }, 60)) << "poses keep coming without cam2";
  nlohmann::json st = lp.pipeline->Status();
  EXPECT_TRUE(st["degraded"].get<bool>()) << st.dump();
  ASSERT_EQ(st["missing_cameras"].size(), 1u) << st.dump();
  EXPECT_EQ(st["missing_cameras"][0], "cam2");
  EXPECT_EQ(st["cameras"][2]["state"], "disabled");
  EXPECT_EQ(st["cameras"][2]["in_last_set"], false);
  int five = 0, tracking = 0;
  {
    std::lock_guard<std::mutex> lock(got.mutex);
    for (std::size_t i = n0 + 3; i < got.poses.size(); ++i) {
      five += got.poses[i].cameras_used == 5;
      tracking += got.poses[i].status == daemon::TrackStatus::kTracking;
      EXPECT_EQ(got.poses[i].cameras_total, 6);
    }
  }
  EXPECT_GT(five, 8) << "tracked on the five cameras left";
  EXPECT_GT(tracking, 5) << "tracking continues on the cameras left";

  // It comes back.
  lp.source->SetCameraDisabled(2, false);
  const std::size_t n1 = got.size();
  ASSERT_TRUE(WaitFor([&] { return got.size() >= n1 + 10; }, 60));
  st = lp.pipeline->Status();
  EXPECT_FALSE(st["degraded"].get<bool>()) << st.dump();
  EXPECT_EQ(got.poses.back().cameras_used, 6);

  // Down to one camera: no_data, the pipeline still runs.
  for (int c = 1; c < 6; ++c) lp.source->SetCameraDisabled(c, true);
  const std::size_t n2 = got.size();
  ASSERT_TRUE(WaitFor([&] { return got.size() >= n2 + 10; }, 60));
  EXPECT_EQ(got.poses.back().status, daemon::TrackStatus::kNoData);
  EXPECT_EQ(got.poses.back().cameras_used, 1);
  st = lp.pipeline->Status();
  EXPECT_EQ(st["missing_cameras"].size(), 5u);
  lp.pipeline->Stop("test");
}

}  // namespace
}  // namespace conetrack::tests
