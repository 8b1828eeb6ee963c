// bench_acquisition: throughput, latency and CPU cost of the acquisition layer.
//
//   bench_acquisition [--cameras 6] [--width 800] [--height 600] [--seconds 5]
//                     [--rates 30,60,120,250,500,1000] [--gige] [--gige-rates 30,60,90,120] [--poll-hz F]
//
// Part 1 (always): N synthetic sources (DriverKind::kSynthetic with a renderer
// that only writes the frame number, so the figures are the pipeline's own
// cost) -> pooled buffers -> per-camera rings -> collector -> synchroniser ->
// output queue -> consumer, i.e. the real Acquisition object. For each rate:
// frame sets/s, complete / partial, frames dropped, receive-to-set latency
// (median, p99, max), ring arrival-to-pop latency, and process CPU time per
// frame. The highest rate with complete sets and 0 drops is the layer's limit.
//
// Part 2 (--gige, needs root): a child process runs N ArvGvFakeCamera on
// 127.0.0.N (drivers/fake_rig.h, test pattern) and this process receives them
// through the Aravis source with a software trigger, one run per rate. Frames
// received against frames sent, drops, latency, and the receiver's CPU per
// camera (the fake cameras' CPU is the child's and is reported separately).
//
// Prints numbers only; never fails on slowness.
#include <sys/resource.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "drivers/acquisition.h"
#include "drivers/fake_rig.h"

using namespace conetrack::drivers;

namespace {

double ProcessCpuSeconds() {
  timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return ts.tv_sec + ts.tv_nsec * 1e-9;
}

std::vector<double> ParseList(const std::string& s) {
  std::vector<double> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ',')) out.push_back(std::atof(item.c_str()));
  return out;
}

struct RunResult {
  double seconds = 0;
  uint64_t sets = 0, complete = 0, partial = 0;
  uint64_t frames = 0, dropped = 0, missing = 0, incomplete = 0;
  double cpu_s = 0;
  LatencySummary receive_to_set, arrival_to_pop;
  int64_t pulses = 0;
  uint64_t primed = 0;
  std::string error;
};

// Runs an Acquisition for `seconds`, consuming every set, and collects figures.
RunResult Run(AcquisitionOptions options, double seconds) {
  RunResult r;
  Acquisition acq(std::move(options));
  if (!acq.Open(&r.error) || !acq.Start(&r.error)) return r;
  FrameSet set;
  // Warm-up 0.5 s (not counted), then measure.
  const auto warm_end = std::chrono::steady_clock::now() + std::chrono::milliseconds(500);
  while (std::chrono::steady_clock::now() < warm_end) acq.WaitFrameSet(&set, 20'000'000);
  const AcquisitionStatistics s0 = acq.statistics();
  const double cpu0 = ProcessCpuSeconds();
  const auto t0 = std::chrono::steady_clock::now();
  const auto end = t0 + std::chrono::duration<double>(seconds);
  while (std::chrono::steady_clock::now() < end) acq.WaitFrameSet(&set, 20'000'000);
  r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  r.cpu_s = ProcessCpuSeconds() - cpu0;
  const AcquisitionStatistics s1 = acq.statistics();
  acq.Stop();
  r.complete = s1.synchronizer.sets_complete - s0.synchronizer.sets_complete;
  r.partial = s1.synchronizer.sets_partial - s0.synchronizer.sets_partial;
  r.sets = r.complete + r.partial;
  for (size_t c = 0; c < s1.cameras.size(); ++c) {
    const auto& a = s0.cameras[c];
    const auto& b = s1.cameras[c];
    r.frames += b.frames_received - a.frames_received;
    r.dropped += (b.frames_dropped_ring - a.frames_dropped_ring) + (b.frames_dropped_no_buffer - a.frames_dropped_no_buffer);
    r.missing += b.frames_missing - a.frames_missing;
    r.incomplete += b.frames_incomplete - a.frames_incomplete;
    r.arrival_to_pop.p99_us = std::max(r.arrival_to_pop.p99_us, b.arrival_to_pop.p99_us);
    r.arrival_to_pop.median_us = std::max(r.arrival_to_pop.median_us, b.arrival_to_pop.median_us);
  }
  r.dropped += s1.sets_dropped_output - s0.sets_dropped_output;
  r.receive_to_set = s1.synchronizer.receive_to_set;
  r.pulses = s1.trigger_pulses - s0.trigger_pulses;
  r.primed = s1.primed_frames;
  return r;
}

void Print(const char* label, const RunResult& r, int cameras) {
  if (!r.error.empty()) {
    std::printf("%-8s error: %s\n", label, r.error.c_str());
    return;
  }
  std::printf("%-8s %8.1f sets/s %9.1f frames/s  complete %llu partial %llu  dropped %llu missing %llu incomplete %llu"
              "  receive->set median %.0f us p99 %.0f us max %.0f us  ring pop p99 %.0f us"
              "  CPU %.1f us/frame (%.1f %% of a core, %.2f %% per camera)\n",
              label, r.sets / r.seconds, r.frames / r.seconds, (unsigned long long)r.complete,
              (unsigned long long)r.partial, (unsigned long long)r.dropped, (unsigned long long)r.missing,
              (unsigned long long)r.incomplete, r.receive_to_set.median_us, r.receive_to_set.p99_us,
              r.receive_to_set.max_us, r.arrival_to_pop.p99_us, r.frames ? 1e6 * r.cpu_s / r.frames : 0.0,
              100 * r.cpu_s / r.seconds, 100 * r.cpu_s / r.seconds / cameras);
  std::fflush(stdout);
}

// ------------------------------------------------------------ fake GigE child

struct Child {
  pid_t pid = -1;
  int to_child = -1;  // closing it tells the child to stop
};

Child StartFakeRig(const FakeRigOptions& options) {
  int ready[2], stop[2];
  if (pipe(ready) != 0 || pipe(stop) != 0) return {};
  const pid_t pid = fork();
  if (pid < 0) return {};
  if (pid == 0) {
    close(ready[0]);
    close(stop[1]);
    FakeRigOptions o = options;
    FakeGigeRig rig(o);
    std::string error;
    if (!rig.Start(&error)) {
      std::fprintf(stderr, "fake rig: %s\n", error.c_str());
      char c = 'E';
      (void)!write(ready[1], &c, 1);
      _exit(3);
    }
    char c = 'R';
    (void)!write(ready[1], &c, 1);
    char buf;
    while (read(stop[0], &buf, 1) > 0) {
    }
    uint64_t generated = 0;
    for (int i = 0; i < rig.num_cameras(); ++i) generated += rig.stats(i).frames_generated;
    rig.StopAll();
    std::fprintf(stderr, "fake rig: %llu frames generated in total\n", (unsigned long long)generated);
    // ~FakeGigeRig removes the addresses it added; exit without running
    // static destructors of the parent's state.
    return Child{0, -1};
  }
  close(ready[1]);
  close(stop[0]);
  char c = 0;
  if (read(ready[0], &c, 1) != 1 || c != 'R') {
    close(stop[1]);
    waitpid(pid, nullptr, 0);
    return {};
  }
  close(ready[0]);
  return Child{pid, stop[1]};
}

}  // namespace

int main(int argc, char** argv) {
  int cameras = 6, width = 800, height = 600;
  double seconds = 5;
  std::string rates = "30,60,120,250,500,1000", gige_rates = "30,60,90,120";
  bool gige = false;
  double poll_hz = 0;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> const char* {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "%s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--cameras") cameras = std::atoi(next());
    else if (a == "--width") width = std::atoi(next());
    else if (a == "--height") height = std::atoi(next());
    else if (a == "--seconds") seconds = std::atof(next());
    else if (a == "--rates") rates = next();
    else if (a == "--gige") gige = true;
    else if (a == "--gige-rates") gige_rates = next();
    else if (a == "--poll-hz") poll_hz = std::atof(next());
    else {
      std::fprintf(stderr,
                   "usage: bench_acquisition [--cameras N] [--width W] [--height H] [--seconds S] [--rates R1,R2]\n"
                   "                         [--gige] [--gige-rates R1,R2] [--poll-hz F]\n");
      return 2;
    }
  }

  // The fake rig child must be forked before this process starts any thread.
  FakeRigOptions fro;
  fro.num_cameras = cameras;
  fro.first_host = 100;
  fro.width = width;
  fro.height = height;
  // The fake cameras look for a software trigger every 1/trigger_poll_hz and
  // busy-poll the last millisecond of each interval (fake_rig.h): fast enough
  // for the highest rate, no faster.
  double max_rate = 0;
  for (double r : ParseList(gige_rates)) max_rate = std::max(max_rate, r);
  fro.trigger_poll_hz = poll_hz > 0 ? poll_hz : std::max(100.0, 2 * max_rate);
  Child child;
  if (gige) {
    if (geteuid() != 0) {
      std::printf("--gige skipped: needs root to add 127.0.0.N to lo\n");
      gige = false;
    } else {
      child = StartFakeRig(fro);
      if (child.pid == 0) return 0;  // the child, after it was told to stop
      if (child.pid < 0) {
        std::printf("--gige skipped: the fake rig did not start (see above)\n");
        gige = false;
      }
    }
  }

  std::printf("bench_acquisition: %d cameras %dx%d Mono8, %.1f s per run, %u hardware threads\n", cameras, width,
              height, seconds, std::thread::hardware_concurrency());
  std::printf("-- synthetic sources -> pool -> ring -> synchroniser -> consumer (no pixel processing)\n");
  auto synthetic = [&](double rate, bool paced) {
    AcquisitionOptions o;
    for (int c = 0; c < cameras; ++c) {
      CameraConfig cc;
      cc.name = "cam" + std::to_string(c);
      cc.driver = DriverKind::kSynthetic;
      cc.frame_rate_hz = rate;
      cc.paced = paced;
      cc.realtime_priority = false;
      o.cameras.push_back(cc);
    }
    o.source_options.synthetic_width = width;
    o.source_options.synthetic_height = height;
    o.source_options.render = [](int camera, int64_t k, cv::Mat& out) {
      out.at<uint8_t>(0, 0) = static_cast<uint8_t>(k);  // touch one byte: zero-copy, no rendering cost
    };
    o.synchronizer.grouping = GroupingMode::kByTriggerSequence;
    o.output_queue_capacity = 8;
    return o;
  };
  for (double rate : ParseList(rates)) {
    char label[32];
    std::snprintf(label, sizeof label, "%.0f Hz", rate);
    Print(label, Run(synthetic(rate, true), seconds), cameras);
  }

  if (gige) {
    std::printf("-- %d fake GigE cameras (child process, trigger poll %.0f Hz) -> Aravis source -> synchroniser, "
                "software trigger\n",
                cameras, fro.trigger_poll_hz);
    FakeGigeRig configs(fro);  // not started: only for CameraConfigs
    for (double rate : ParseList(gige_rates)) {
      AcquisitionOptions o;
      o.cameras = configs.CameraConfigs(rate, TriggerMode::kSoftware);
      o.trigger = TriggerKind::kSoftware;
      o.trigger_options.rate_hz = rate;
      o.trigger_options.pulse_width_us = std::min(1000.0, 0.5e6 / rate);
      o.synchronizer.grouping = GroupingMode::kByTriggerSequence;
      o.synchronizer.set_timeout_ns = 300'000'000;
      o.output_queue_capacity = 8;
      RunResult r = Run(o, seconds);
      char label[32];
      std::snprintf(label, sizeof label, "%.0f Hz", rate);
      Print(label, r, cameras);
      if (r.error.empty())
        std::printf("         pulses %lld: frames received %llu of %lld expected (pulses x cameras), sets %llu of %lld\n",
                    (long long)r.pulses, (unsigned long long)r.frames, (long long)(r.pulses * cameras),
                    (unsigned long long)r.sets, (long long)r.pulses);
    }
    close(child.to_child);
    int status = 0;
    rusage ru{};
    wait4(child.pid, &status, 0, &ru);
    std::printf("fake rig child CPU: %.2f s user + %.2f s system\n", ru.ru_utime.tv_sec + ru.ru_utime.tv_usec * 1e-6,
                ru.ru_stime.tv_sec + ru.ru_stime.tv_usec * 1e-6);
  }
  return 0;
}
