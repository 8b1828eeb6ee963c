// bench_daemon: end-to-end throughput and latency of conetrackd's pipeline on
// the simulated rig (in process, no sockets: the TCP stream's encoding is
// included in the output stage, the send is not).
//
//   bench_daemon [--width W] [--height H] [--cameras N] [--fps F] [--seconds S]
//                [--max-fps F2] [--init ground_truth|silhouettes] [--mode paced|max|both]
//                [--open-px R] [--close-px R] [--coverage-lost F] [--no-coverage-recovery]
//
// paced: the rig triggers at F fps (default 30) for S seconds, live queues
//        (drop-oldest): published poses/s, frame sets dropped, latency from
//        the trigger to the pose leaving the output stage (median, p99), and
//        each stage's cost in ms per frame set.
// max:   the same at F2 fps (default 200, far above what the pipeline takes):
//        the published rate is the pipeline's maximum throughput ("as fast as
//        possible"), with live dropping so the latency stays meaningful. (An
//        unpaced synthetic rig is no use here: free-running cameras that each
//        render as fast as they can are not synchronous.)
// The tracker starts from the simulation's true pose (tracker.init
// ground_truth) unless --init silhouettes: this measures frame-to-frame
// tracking, not the automatic initialisation. --open-px / --close-px override
// silhouette.open_px / close_px (the masks' morphology) for measurements;
// --coverage-lost / --no-coverage-recovery override tracker.coverage_lost_fraction
// (0: no coverage test) and tracker.coverage_recovery.
// Printed per run: mean LM iterations per published pose.
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <thread>

#include "daemon/sources.h"

using namespace conetrack::daemon;

namespace {

struct Args {
  int width = 800, height = 600, cameras = 6;
  int open_px = -1, close_px = -1;  // -1: the configuration's default
  double coverage_lost = -1;        // -1: the configuration's default
  bool coverage_recovery = true;
  double fps = 30, max_fps = 200, seconds = 20;
  std::string init = "ground_truth", mode = "both";
};

double J(const nlohmann::json& j, const char* a, const char* b) { return j[a][b].get<double>(); }

void RunOnce(const Args& a, double fps, const char* label) {
  DaemonConfig c = LoadDefaultConfig();
  c.rig.simulation.width = a.width;
  c.rig.simulation.height = a.height;
  c.rig.simulation.num_cameras = a.cameras;
  c.trigger.fps = fps;
  c.trigger.realtime = true;
  c.tracker.init = a.init;
  if (a.open_px >= 0) c.silhouette.open_px = a.open_px;
  if (a.close_px >= 0) c.silhouette.close_px = a.close_px;
  if (a.coverage_lost >= 0) c.tracker.coverage_lost_fraction = a.coverage_lost;
  if (!a.coverage_recovery) c.tracker.coverage_recovery = false;
  c.outputs.tcp_enabled = false;
  c.outputs.control_socket = "/tmp/bench_daemon-" + std::to_string(getpid()) + ".sock";
  PipelineOptions o;
  o.deterministic = false;
  o.publish_tcp = false;
  LivePipeline lp = BuildLivePipeline(c, o);
  std::atomic<uint64_t> poses{0}, tracking{0}, iterations{0};
  lp.pipeline->SetPoseCallback([&](const PoseSample& s) {
    ++poses;
    iterations += static_cast<uint64_t>(std::max(s.iterations, 0));
    if (s.status == TrackStatus::kTracking) ++tracking;
  });
  std::string error;
  if (!lp.pipeline->Start(&error)) {
    std::fprintf(stderr, "bench_daemon: %s\n", error.c_str());
    std::exit(1);
  }
  // Warm-up: background learning and the first tracked frames.
  while (lp.pipeline->poses_published() < 5) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  const uint64_t p0 = lp.pipeline->poses_published(), a0 = lp.pipeline->frame_sets_acquired(),
                 d0 = lp.pipeline->frame_sets_dropped();
  const auto t0 = std::chrono::steady_clock::now();
  std::this_thread::sleep_for(std::chrono::duration<double>(a.seconds));
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const uint64_t p1 = lp.pipeline->poses_published(), a1 = lp.pipeline->frame_sets_acquired(),
                 d1 = lp.pipeline->frame_sets_dropped();
  const nlohmann::json st = lp.pipeline->Status();
  lp.pipeline->Stop("benchmark done");
  const nlohmann::json& sm = st["stage_ms"];
  std::printf("%-5s %4.0f fps %4dx%-4d %d cams  in %6.1f sets/s  out %6.1f poses/s  dropped %5.1f%%  latency med %7.1f p99 %7.1f ms"
              "  | ms/set med (p99): copy %.2f (%.2f) silhouette %.1f (%.1f) tracker %.1f (%.1f) output %.2f (%.2f)"
              "  | %.0f%% of poses tracking, rms median %.2f px, mean %.1f it, vs truth median %.0f mm\n",
              label, fps, a.width, a.height, a.cameras, (a1 - a0) / secs, (p1 - p0) / secs,
              a1 > a0 ? 100.0 * (d1 - d0) / (a1 - a0) : 0.0, J(st, "latency_ms", "median"), J(st, "latency_ms", "p99"),
              J(sm, "acquisition_tap", "median"), J(sm, "acquisition_tap", "p99"), J(sm, "silhouette", "median"),
              J(sm, "silhouette", "p99"), J(sm, "tracker", "median"), J(sm, "tracker", "p99"), J(sm, "output", "median"),
              J(sm, "output", "p99"), poses > 0 ? 100.0 * tracking / poses : 0.0,
              J(st["tracker"], "rms_px_recent", "median"), poses > 0 ? static_cast<double>(iterations) / poses : 0.0,
              st["accuracy"].contains("median") ? st["accuracy"]["median"].get<double>() : -1.0);
  std::fflush(stdout);
}

}  // namespace

int main(int argc, char** argv) {
  Args a;
  for (int i = 1; i < argc; ++i) {
    const std::string k = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) { std::fprintf(stderr, "bench_daemon: %s needs a value\n", k.c_str()); std::exit(2); }
      return argv[++i];
    };
    if (k == "--width") a.width = std::atoi(next().c_str());
    else if (k == "--height") a.height = std::atoi(next().c_str());
    else if (k == "--cameras") a.cameras = std::atoi(next().c_str());
    else if (k == "--fps") a.fps = std::atof(next().c_str());
    else if (k == "--max-fps") a.max_fps = std::atof(next().c_str());
    else if (k == "--seconds") a.seconds = std::atof(next().c_str());
    else if (k == "--init") a.init = next();
    else if (k == "--mode") a.mode = next();
    else if (k == "--open-px") a.open_px = std::atoi(next().c_str());
    else if (k == "--close-px") a.close_px = std::atoi(next().c_str());
    else if (k == "--coverage-lost") a.coverage_lost = std::atof(next().c_str());
    else if (k == "--no-coverage-recovery") a.coverage_recovery = false;
    else { std::fprintf(stderr, "usage: bench_daemon [--width W] [--height H] [--cameras N] [--fps F] [--seconds S] "
                                "[--max-fps F2] [--init ground_truth|silhouettes] [--mode paced|max|both] [--open-px R] [--close-px R] "
                                "[--coverage-lost F] [--no-coverage-recovery]\n"); return 2; }
  }
  std::printf("bench_daemon: simulated rig, %d cameras %dx%d, triggers %.0f and %.0f fps, %.0f s per run, tracker.init %s, "
              "%u hardware threads\n", a.cameras, a.width, a.height, a.fps, a.max_fps, a.seconds, a.init.c_str(),
              std::thread::hardware_concurrency());
  try {
    if (a.mode == "paced" || a.mode == "both") RunOnce(a, a.fps, "paced");
    if (a.mode == "max" || a.mode == "both") RunOnce(a, a.max_fps, "max");
  } catch (const ConfigError& e) {
    std::fprintf(stderr, "bench_daemon: %s\n", e.what());
    return 1;
  }
  return 0;
}
