// conetrack fake-rig: N fake GigE Vision cameras on loopback (ArvGvFakeCamera,
// real GVCP/GVSP), showing the synthetic studio (daemon::SimulatedScene over
// calib::MakeRingRig, the built-in motion or a retargeted BVH) with the frame
// number burnt into the top rows (drivers/fake_rig.h).
//
//   conetrack fake-rig --cameras 6 [--motion FILE.bvh] [--lost-packets PER_MILLE]
//                      [--lossy-camera I] [--first-host N] [--width W] [--height H]
//                      [--seconds S] [--test-pattern] [--empty-frames N] [--poll-hz F]
//
// Needs root (CAP_NET_ADMIN) to add 127.0.0.N/32 to lo unless the addresses
// exist already; the addresses it added are removed again on exit (Ctrl-C,
// SIGTERM or --seconds).
#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <memory>
#include <string>
#include <thread>

#include "calib/synthetic_rig.h"
#include "command.h"
#include "daemon/sim_scene.h"
#include "drivers/fake_rig.h"
#include "tracker/body_model.h"
#include "tracker/bvh.h"
#include "tracker/motion.h"
#include "tracker/retarget.h"

namespace {

using namespace conetrack;

const char* kUsage =
    "usage: conetrack fake-rig [--cameras N] [--motion FILE.bvh] [--lost-packets PER_MILLE]\n"
    "                          [--lossy-camera I] [--first-host N] [--width W] [--height H]\n"
    "                          [--seconds S] [--test-pattern] [--empty-frames N] [--fps F] [--poll-hz F]\n"
    "\n"
    "Starts N fake GigE Vision cameras (libaravis ArvGvFakeCamera, real GVCP/GVSP) on\n"
    "127.0.0.<first-host> ... 127.0.0.<first-host + N - 1> (added to lo; needs root), serials CT0, CT1, ...\n"
    "Each shows its view of the synthetic ring rig (calib::MakeRingRig) with the frame number drawn as\n"
    "binary blocks in the top rows. Open them with any Aravis client (arv-viewer, arv-tool-0.8) or a\n"
    "conetrack rig file with driver \"aravis\" and id \"127.0.0.N\" or \"CTi\".\n"
    "\n"
    "  --cameras N          number of cameras (default 6)\n"
    "  --motion FILE.bvh    retarget this BVH motion (CMU or common naming) instead of the built-in one\n"
    "  --lost-packets PM    drop PM per mille of the GVSP packets (default 0; gvsp-lost-ratio)\n"
    "  --lossy-camera I     apply --lost-packets to camera I only (default: every camera)\n"
    "  --first-host N       first address 127.0.0.N (default 2)\n"
    "  --width W --height H image size (default 800x600)\n"
    "  --fps F              motion sampling rate: fake frame k shows the motion at k / F s (default 30)\n"
    "  --empty-frames N     the studio is empty for the first N frames (default 30; background models)\n"
    "  --test-pattern       a moving bar instead of the synthetic studio (cheaper)\n"
    "  --seconds S          stop after S seconds (default: run until Ctrl-C)\n"
    "  --poll-hz F          how often a triggered camera looks for TriggerSoftware (default 100; must\n"
    "                       exceed the trigger rate; each camera busy-polls ~1 ms per interval)\n"
    "\n"
    "The fake cameras send frames free-running or on TriggerSoftware; with TriggerSource Line0 they send\n"
    "nothing (Aravis's fake camera has no I/O lines).\n";

std::atomic<bool> g_stop{false};
void OnSignal(int) { g_stop = true; }

int Fail(const std::string& m) {
  std::fprintf(stderr, "conetrack fake-rig: %s\n", m.c_str());
  return 2;
}

bool ParseInt(const char* s, int* v) {
  char* end = nullptr;
  const long x = std::strtol(s, &end, 10);
  if (!s[0] || *end) return false;
  *v = static_cast<int>(x);
  return true;
}

bool ParseDouble(const char* s, double* v) {
  char* end = nullptr;
  *v = std::strtod(s, &end);
  return s[0] && !*end;
}

int RunFakeRig(int argc, char** argv) {
  drivers::FakeRigOptions options;
  std::string motion_path;
  double lost_per_mille = 0, seconds = 0, fps = 30;
  int lossy_camera = -1, empty_frames = 30;
  bool test_pattern = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> const char* {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "conetrack fake-rig: %s needs a value\n%s", a.c_str(), kUsage);
        std::exit(2);
      }
      return argv[++i];
    };
    auto int_opt = [&](int* v) {
      const char* s = value();
      if (!ParseInt(s, v)) {
        std::fprintf(stderr, "conetrack fake-rig: %s: '%s' is not an integer\n", a.c_str(), s);
        std::exit(2);
      }
    };
    auto double_opt = [&](double* v) {
      const char* s = value();
      if (!ParseDouble(s, v)) {
        std::fprintf(stderr, "conetrack fake-rig: %s: '%s' is not a number\n", a.c_str(), s);
        std::exit(2);
      }
    };
    if (a == "--help" || a == "-h") {
      std::fputs(kUsage, stdout);
      return 0;
    } else if (a == "--cameras") {
      int_opt(&options.num_cameras);
    } else if (a == "--motion") {
      motion_path = value();
    } else if (a == "--lost-packets") {
      double_opt(&lost_per_mille);
    } else if (a == "--lossy-camera") {
      int_opt(&lossy_camera);
    } else if (a == "--first-host") {
      int_opt(&options.first_host);
    } else if (a == "--width") {
      int_opt(&options.width);
    } else if (a == "--height") {
      int_opt(&options.height);
    } else if (a == "--fps") {
      double_opt(&fps);
    } else if (a == "--empty-frames") {
      int_opt(&empty_frames);
    } else if (a == "--seconds") {
      double_opt(&seconds);
    } else if (a == "--test-pattern") {
      test_pattern = true;
    } else if (a == "--poll-hz") {
      double_opt(&options.trigger_poll_hz);
    } else {
      std::fprintf(stderr, "conetrack fake-rig: unknown option '%s'\n%s", a.c_str(), kUsage);
      return 2;
    }
  }
  if (options.num_cameras < 1 || options.num_cameras > 64) return Fail("--cameras must be 1..64");
  if (!(options.trigger_poll_hz >= 1 && options.trigger_poll_hz <= 1000)) return Fail("--poll-hz must be 1..1000");
  if (options.first_host < 2 || options.first_host + options.num_cameras > 255)
    return Fail("--first-host must be >= 2 and first-host + cameras <= 255");
  if (lost_per_mille < 0 || lost_per_mille > 1000) return Fail("--lost-packets must be 0..1000 (per mille)");
  if (lossy_camera >= options.num_cameras) return Fail("--lossy-camera must be < --cameras");
  if (options.width < 8 + 40 * 8 || options.height < 32 || options.width > 4096 || options.height > 4096)
    return Fail("--width must be 328..4096 and --height 32..4096 (the frame number needs 328 x 24 pixels)");
  if (!(fps > 0)) return Fail("--fps must be > 0");
  if (empty_frames < 0) return Fail("--empty-frames must be >= 0");

  std::shared_ptr<daemon::SimulatedScene> scene;
  if (!test_pattern) {
    try {
      tracker::BodyModel model = tracker::BodyModel::DefaultAdult();
      tracker::Motion motion;
      if (motion_path.empty()) {
        motion = tracker::BuiltinMotion(model, fps, static_cast<int>(tracker::BuiltinMotionCycleSeconds() * fps));
      } else {
        tracker::RetargetOptions ro;
        ro.target_fps = fps;
        tracker::RetargetResult rr = tracker::RetargetBvh(tracker::LoadBvh(motion_path), model, ro);
        model = rr.model;
        motion = rr.motion;
        std::printf("%s\n", rr.report.Summary().c_str());
      }
      calib::Rig rig = calib::MakeRingRig(options.num_cameras, 5.0, 2.5, options.width, options.height);
      scene = std::make_shared<daemon::SimulatedScene>(model, rig, std::move(motion), empty_frames, 2.0, 1);
    } catch (const std::exception& e) {
      return Fail(std::string(motion_path.empty() ? "synthetic studio" : motion_path) + ": " + e.what());
    }
    std::shared_ptr<const daemon::SimulatedScene> s = scene;
    options.render = [s](int camera, int64_t frame_index, cv::Mat& grey) { s->Render(camera, frame_index, grey); };
  }

  drivers::FakeGigeRig rig(options);
  std::string error;
  if (!rig.Start(&error)) return Fail(error);
  const double ratio = lost_per_mille / 1000.0;
  for (int i = 0; i < rig.num_cameras(); ++i)
    if (lossy_camera < 0 || lossy_camera == i) rig.SetLostPacketRatio(i, ratio);

  std::signal(SIGINT, OnSignal);
  std::signal(SIGTERM, OnSignal);
  std::printf("fake GigE rig: %d cameras %dx%d Mono8, %s%s\n", rig.num_cameras(), options.width, options.height,
              test_pattern ? "test pattern" : "synthetic studio",
              motion_path.empty() ? (test_pattern ? "" : " (built-in motion)") : (" (" + motion_path + ")").c_str());
  for (int i = 0; i < rig.num_cameras(); ++i)
    std::printf("  camera %d: %s serial %s%s\n", i, rig.address(i).c_str(), rig.serial(i).c_str(),
                (lost_per_mille > 0 && (lossy_camera < 0 || lossy_camera == i))
                    ? (" (" + std::to_string(lost_per_mille) + " per mille packets lost)").c_str()
                    : "");
  std::printf("Ctrl-C to stop%s.\n", seconds > 0 ? (" (or after " + std::to_string(seconds) + " s)").c_str() : "");
  std::fflush(stdout);

  const auto start = std::chrono::steady_clock::now();
  auto last_print = start;
  std::vector<uint64_t> last(rig.num_cameras(), 0);
  while (!g_stop) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    const auto now = std::chrono::steady_clock::now();
    if (seconds > 0 && std::chrono::duration<double>(now - start).count() >= seconds) break;
    if (now - last_print >= std::chrono::seconds(5)) {
      const double dt = std::chrono::duration<double>(now - last_print).count();
      std::string line = "frames sent (fps):";
      for (int i = 0; i < rig.num_cameras(); ++i) {
        const uint64_t n = rig.stats(i).frames_generated;
        char buf[64];
        std::snprintf(buf, sizeof buf, " %llu (%.1f)", static_cast<unsigned long long>(n), (n - last[i]) / dt);
        line += buf;
        last[i] = n;
      }
      std::printf("%s\n", line.c_str());
      std::fflush(stdout);
      last_print = now;
    }
  }
  rig.StopAll();
  std::printf("stopped; loopback addresses added by this run removed.\n");
  return 0;  // ~FakeGigeRig removes the addresses it added
}

}  // namespace

CONETRACK_COMMAND("fake-rig", "N fake GigE Vision cameras on 127.0.0.N showing the synthetic studio", RunFakeRig);
