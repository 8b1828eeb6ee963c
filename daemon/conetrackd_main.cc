// conetrackd: the conetrack capture service (daemon/README.md).
//   conetrackd [--config FILE] [--frames N | --duration S] [--motion FILE.bvh] [--record NAME] [--no-record]
#include <signal.h>
#include <time.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <mutex>
#include <string>

#include "daemon/console.h"
#include "daemon/control_commands.h"
#include "daemon/notify.h"
#include "daemon/sources.h"

using namespace conetrack::daemon;

static const char kUsage[] =
    "usage: conetrackd [--config FILE] [--frames N | --duration S] [--motion FILE.bvh]\n"
    "                  [--record NAME] [--no-record] [--quiet] [--print-config]\n"
    "  --config FILE   YAML configuration (default: the embedded simulated six-camera rig;\n"
    "                  every key is documented in daemon/conetrackd.example.yaml)\n"
    "  --frames N      stop cleanly after N frame sets past the background learning (scripted runs)\n"
    "  --duration S    stop cleanly after S seconds\n"
    "  --motion FILE   BVH motion for the simulated rig (rig.simulation.motion)\n"
    "  --record NAME   record a full session (raw frames + poses) named NAME once the background is learnt\n"
    "  --no-record     scripted runs otherwise write a poses-only session (poses.tsv, poses.bvh)\n"
    "  --quiet         no status lines\n"
    "  --print-config  print the effective configuration as YAML and exit\n"
    "Control: `conetrack ctl status` (Unix socket); poses: `conetrack ctl stream` (TCP, default 127.0.0.1:7400).\n";

static std::string UtcStamp() {
  std::time_t t = std::time(nullptr);
  char b[32];
  std::strftime(b, sizeof b, "%Y%m%d-%H%M%S", std::gmtime(&t));
  return b;
}

int main(int argc, char** argv) {
  std::string config_path, motion, record_name;
  long frames = -1;
  double duration = -1;
  bool quiet = false, no_record = false, print_config = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&](const char* what) -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "conetrackd: %s needs %s\n%s", a.c_str(), what, kUsage);
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--help" || a == "-h") { std::fputs(kUsage, stdout); return 0; }
    else if (a == "--config") config_path = value("a file");
    else if (a == "--frames") frames = std::strtol(value("a count").c_str(), nullptr, 10);
    else if (a == "--duration") duration = std::strtod(value("seconds").c_str(), nullptr);
    else if (a == "--motion") motion = value("a BVH file");
    else if (a == "--record") record_name = value("a session name");
    else if (a == "--no-record") no_record = true;
    else if (a == "--quiet") quiet = true;
    else if (a == "--print-config") print_config = true;
    else { std::fprintf(stderr, "conetrackd: unknown option '%s'\n%s", a.c_str(), kUsage); return 2; }
  }
  if ((frames >= 0 && duration >= 0) || frames == 0 || duration == 0) {
    std::fprintf(stderr, "conetrackd: give either --frames N (N > 0) or --duration S (S > 0), not both\n");
    return 2;
  }
  Notifier notifier;
  auto load = [&]() {
    DaemonConfig c = config_path.empty() ? LoadDefaultConfig() : LoadConfigFile(config_path);
    if (!motion.empty()) c.rig.simulation.motion = motion;
    return c;
  };
  DaemonConfig config;
  LivePipeline live;
  const bool scripted = frames > 0 || duration > 0;
  bool raw = true;
  PipelineOptions options;
  try {
    config = load();
    if (print_config) { std::fputs(ConfigToYaml(config).c_str(), stdout); return 0; }
    if (record_name.empty() && !config.recording.auto_start.empty()) record_name = config.recording.auto_start;
    if (record_name.empty() && scripted && !no_record) { record_name = "run-" + UtcStamp(); raw = false; }
    // With background files the pipeline is running from its start: the recording starts with it, before the
    // first set (unpaced files would otherwise run ahead of a recording started afterwards).
    if (HasBackgroundFiles(config)) {
      options.record_at_start = record_name;
      options.record_at_start_raw = raw;
    }
    live = BuildLivePipeline(config, options);
  } catch (const ConfigError& e) {
    std::fprintf(stderr, "conetrackd: configuration error: %s\n", e.what());
    notifier.Notify(std::string("STATUS=configuration error: ") + e.what());
    return 78;  // EX_CONFIG
  }
  Pipeline& pipeline = *live.pipeline;
  // Signals are taken synchronously by this thread only (blocked before any thread starts).
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGHUP);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  signal(SIGPIPE, SIG_IGN);

  std::string error;
  if (!pipeline.Start(&error)) {
    std::fprintf(stderr, "conetrackd: cannot start: %s\n", error.c_str());
    return 1;
  }
  ControlServer control;
  auto reload = [&]() {
    DaemonConfig c = load();  // throws ConfigError: reported to the client, old configuration kept
    return pipeline.Reload(c);
  };
  if (!control.Start(config.ControlSocketPath(), config.outputs.control_socket_mode,
                     MakeControlHandler(&pipeline, reload), &error)) {
    std::fprintf(stderr, "conetrackd: cannot start the control API: %s\n", error.c_str());
    pipeline.Stop("start-up failure");
    return 1;
  }
  std::printf("conetrackd: conetrack markerless motion capture service\n");
  std::printf("  source:        %s\n", pipeline.Status()["source"].get<std::string>().c_str());
  std::printf("  configuration: %s%s\n", config.source.c_str(),
              config_path.empty() ? " (conetrackd --print-config shows it; --config FILE to change it)" : "");
  if (pipeline.stream_port() > 0)
    std::printf("  pose stream:   tcp %s:%d, newline-delimited JSON (try: conetrack ctl stream --port %d)\n",
                config.outputs.tcp_bind.c_str(), pipeline.stream_port(), pipeline.stream_port());
  else
    std::printf("  pose stream:   off (outputs.tcp.enabled)\n");
  std::printf("  control:       %s (try: conetrack ctl --socket %s status)\n", control.path().c_str(),
              control.path().c_str());
  std::printf("  recordings:    %s%s\n", pipeline.recording_directory().c_str(),
              record_name.empty() ? " (nothing recorded: conetrack ctl record-start NAME)"
              : raw ? (" (session '" + record_name + "': raw frames + poses)").c_str()
                    : (" (session '" + record_name + "': poses.tsv + poses.bvh; --record NAME keeps raw frames)").c_str());
  std::printf("  stop:          %s\n", frames > 0 ? ("after " + std::to_string(frames) + " frame sets").c_str()
                                       : duration > 0 ? ("after " + std::to_string(duration) + " s").c_str()
                                                      : "Ctrl-C or SIGTERM");
  if (pipeline.background_from_files())
    std::printf("conetrackd: background learnt from the cameras' background files (%d frames each); tracking\n",
                config.silhouette.background_frames);
  else
    std::printf("conetrackd: learning the background from the first %d frame sets (the scene must be empty)\n",
                config.silhouette.background_frames);
  std::fflush(stdout);
  notifier.Ready(pipeline.background_from_files() ? "tracking" : "learning the background");
  // --frames counts from the moment the background is learnt (state
  // "running") and a --record session has started: on a loaded machine the
  // silhouette stage finishes learning many sets after the
  // background_frames-th was acquired and starting a recording takes a few
  // hundred ms, and counting from start-up recorded fewer sets than asked for
  // (272 of --frames 300 at load average 12).
  int64_t frames_from = -1;
  const uint64_t watchdog_us = Notifier::WatchdogIntervalUs();
  const auto t0 = std::chrono::steady_clock::now();
  auto last_line = t0, last_ping = t0;
  bool sample_shown = false, recording_started = record_name.empty() || !options.record_at_start.empty();
  if (!options.record_at_start.empty())
    std::printf("conetrackd: recording session '%s'%s in %s\n", record_name.c_str(), raw ? "" : " (poses only)",
                pipeline.recording_directory().c_str());
  std::string stop_reason = "finished";
  // One message of the pose stream, shown once: the first tracked pose (or
  // the 60th pose when nothing tracks). Printed by the main thread.
  std::mutex sample_mutex;
  std::string sample;
  uint64_t sample_count = 0;
  pipeline.SetPoseCallback([&](const PoseSample& s) {
    std::lock_guard<std::mutex> lock(sample_mutex);
    if (sample_shown || !sample.empty()) return;
    if (s.status == TrackStatus::kTracking || ++sample_count >= 60) sample = EncodePose(s);
  });
  std::string last_state = pipeline.state();
  for (;;) {
    timespec wait{0, 100 * 1000 * 1000};
    const int sig = sigtimedwait(&signals, nullptr, &wait);
    if (sig == SIGTERM || sig == SIGINT) { stop_reason = sig == SIGTERM ? "SIGTERM" : "SIGINT"; break; }
    if (sig == SIGHUP) {
      try { pipeline.Reload(load()); std::printf("conetrackd: configuration reloaded (SIGHUP)\n"); }
      catch (const ConfigError& e) { std::fprintf(stderr, "conetrackd: reload refused: %s\n", e.what()); }
    }
    const auto now = std::chrono::steady_clock::now();
    const bool running_now = pipeline.state() == "running";
    if (!recording_started && running_now) {
      recording_started = true;
      if (pipeline.StartRecording(record_name, &error, raw))
        std::printf("conetrackd: recording session '%s'%s in %s\n", record_name.c_str(), raw ? "" : " (poses only)",
                    pipeline.recording_directory().c_str());
      else
        std::fprintf(stderr, "conetrackd: cannot record: %s\n", error.c_str());
    }
    // Read after the recording started: every set counted from here on is
    // recorded, so `--frames N --record NAME` records at least N sets.
    if (frames_from < 0 && running_now) frames_from = static_cast<int64_t>(pipeline.frame_sets_acquired());
    if (watchdog_us > 0 && now - last_ping >= std::chrono::microseconds(watchdog_us)) {
      notifier.Watchdog();
      last_ping = now;
    }
    const std::string state = pipeline.state();
    if (state != last_state && state == "running" && !quiet)
      std::printf("conetrackd: background learnt; tracking (status line every second)\n");
    last_state = state;
    {
      std::lock_guard<std::mutex> lock(sample_mutex);
      if (!sample_shown && !sample.empty()) {
        sample_shown = true;
        if (!quiet) std::printf("pose stream sample (one line of JSON per frame set):\n  %s\n", FormatPoseSample(sample).c_str());
      }
    }
    if (now - last_line >= std::chrono::seconds(1)) {
      last_line = now;
      const nlohmann::json st = pipeline.Status();
      const std::string line = FormatStatusLine(st);
      if (!quiet) { std::printf("%s\n", line.c_str()); std::fflush(stdout); }
      notifier.Status(line.substr(0, 200));
    }
    if (frames > 0 && frames_from >= 0 && pipeline.frame_sets_acquired() >= static_cast<uint64_t>(frames_from + frames))
      break;
    if (duration > 0 && std::chrono::duration<double>(now - t0).count() >= duration) break;
    if (pipeline.finished()) break;
  }
  notifier.Stopping("stopping (" + stop_reason + ")");
  std::printf("conetrackd: stopping (%s)\n", stop_reason.c_str());
  control.Stop();
  pipeline.Stop(stop_reason);
  // After Stop(): the stages have drained (the tracker's backlog included), so
  // acquired = learnt + tracked + dropped holds in the summary.
  const nlohmann::json final_status = pipeline.Status();
  std::printf("%s", FormatSummary(final_status, pipeline.last_recording_files()).c_str());
  std::fflush(stdout);
  return 0;
}
