// `conetrack replay SESSION_DIR`: runs the daemon's pipeline on a recorded
// session and checks that it reproduces the live poses.
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <chrono>
#include <cmath>
#include <string>
#include <thread>

#include "command.h"
#include "daemon/console.h"
#include "daemon/sources.h"

namespace {

const char kUsage[] =
    "usage: conetrack replay SESSION_DIR [--config FILE] [--speed X | --realtime] [--stream] [--quiet]\n"
    "Runs the conetrackd pipeline (silhouettes, tracker) on the raw frames of a recorded session and\n"
    "compares every pose with the one recorded live (bit-exact when the configuration is the same).\n"
    "  --config FILE  configuration to replay with (default: the session's own, from session.json)\n"
    "  --speed X      pace at X times the recorded rate (default: as fast as possible)\n"
    "  --realtime     same as --speed 1\n"
    "  --stream       also serve the pose stream (outputs.tcp of the configuration)\n"
    "Exit status: 0 identical, 3 poses differ, 1 error.\n";

int RunReplay(int argc, char** argv) {
  std::string dir, config_path;
  double speed = 0;
  bool stream = false, quiet = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") { std::fputs(kUsage, stdout); return 0; }
    else if (a == "--config" && i + 1 < argc) config_path = argv[++i];
    else if (a == "--speed" && i + 1 < argc) speed = std::strtod(argv[++i], nullptr);
    else if (a == "--realtime") speed = 1;
    else if (a == "--stream") stream = true;
    else if (a == "--quiet") quiet = true;
    else if (!a.empty() && a[0] != '-' && dir.empty()) dir = a;
    else { std::fprintf(stderr, "conetrack replay: unknown argument '%s'\n%s", a.c_str(), kUsage); return 2; }
  }
  if (dir.empty()) { std::fputs(kUsage, stderr); return 2; }
  using namespace conetrack::daemon;
  DaemonConfig config;
  std::string error;
  try {
    if (!config_path.empty()) config = LoadConfigFile(config_path);
    else if (!ConfigFromSession(dir, &config, &error)) {
      std::fprintf(stderr, "conetrack replay: %s\n", error.c_str());
      return 1;
    }
  } catch (const ConfigError& e) {
    std::fprintf(stderr, "conetrack replay: configuration error: %s\n", e.what());
    return 1;
  }
  ReplaySource* source = nullptr;
  std::unique_ptr<Pipeline> pipeline;
  try {
    pipeline = BuildReplayPipeline(dir, config, speed, stream, &source, &error);
  } catch (const ConfigError& e) {
    error = e.what();
  }
  if (!pipeline) { std::fprintf(stderr, "conetrack replay: %s\n", error.c_str()); return 1; }
  const auto& live = source->reader().poses();
  std::printf("replay: session %s: %zu live poses, background from %zu frame sets%s\n", dir.c_str(), live.size(),
              source->reader().background_sets().size(), speed > 0 ? "" : ", as fast as possible");
  uint64_t compared = 0, identical = 0, missing = 0;
  double worst = 0;
  uint64_t first_diff = 0;
  pipeline->SetPoseCallback([&](const PoseSample& s) {
    auto it = live.find(s.frame);
    if (it == live.end()) { ++missing; return; }
    ++compared;
    double d = it->second.params.size() == s.params.size() ? 0 : 1e9;
    for (std::size_t k = 0; k < s.params.size() && k < it->second.params.size(); ++k)
      d = std::max(d, std::abs(s.params[k] - it->second.params[k]));
    if (d == 0 && s.status == it->second.status && s.iterations == it->second.iterations) ++identical;
    else if (worst == 0 || d > worst) { if (first_diff == 0) first_diff = s.frame; worst = std::max(worst, d); }
  });
  if (!pipeline->Start(&error)) { std::fprintf(stderr, "conetrack replay: %s\n", error.c_str()); return 1; }
  const auto t0 = std::chrono::steady_clock::now();
  while (!pipeline->finished()) {
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    if (!quiet) std::printf("%s\n", FormatStatusLine(pipeline->Status()).c_str());
  }
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const nlohmann::json st = pipeline->Status();
  pipeline->Stop("replay finished");
  const double recorded_s = source->reader().info().value("seconds", 0.0);
  if (!source->reader().stop_reason().empty())
    std::printf("replay: frames.ctrk ends early: %s (everything before it was replayed)\n",
                source->reader().stop_reason().c_str());
  std::printf("%s", FormatSummary(st, {}).c_str());
  std::printf("replay: %llu frame sets read in %.2f s (%.1f sets/s; recorded over %.1f s: %.1fx real time)\n",
              static_cast<unsigned long long>(source->sets_read()), secs, source->sets_read() / std::max(secs, 1e-9),
              recorded_s, recorded_s > 0 ? recorded_s / secs : 0.0);
  std::printf("replay: %llu poses compared with the live ones: %llu identical", static_cast<unsigned long long>(compared),
              static_cast<unsigned long long>(identical));
  if (compared != identical) std::printf(", largest parameter difference %.3g (first at frame %llu)", worst,
                                         static_cast<unsigned long long>(first_diff));
  std::printf("\n");
  // Sets the live recorder could not keep (its writer was behind): the live
  // tracker saw them, the replay cannot, so poses after the first need not match.
  const ReplayScript script = MakeReplayScript(source->reader());
  const uint64_t rec_dropped = source->reader().info().value("frame_sets_dropped", uint64_t{0});
  if (!script.recording_drops.empty() || rec_dropped > 0)
    std::printf("replay: %llu frame sets were dropped from the recording live (recording writer behind)%s%s: the live "
                "tracker saw them and this replay cannot, so poses after the first one need not be identical\n",
                static_cast<unsigned long long>(std::max<uint64_t>(rec_dropped, script.recording_drops.size())),
                script.recording_drops.empty() ? "" : ", the first at frame ",
                script.recording_drops.empty() ? "" : std::to_string(*script.recording_drops.begin()).c_str());
  if (missing > 0)
    std::printf("replay: %llu replayed poses have no live pose to compare with\n",
                static_cast<unsigned long long>(missing));
  if (compared == 0) { std::fprintf(stderr, "conetrack replay: no pose to compare\n"); return 1; }
  return compared == identical ? 0 : 3;
}

}  // namespace

CONETRACK_COMMAND("replay", "run the daemon pipeline on a recorded session; check it reproduces the live poses", RunReplay);
