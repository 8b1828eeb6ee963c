#include "daemon/console.h"

#include <cstdio>

namespace conetrack::daemon {
namespace {
std::string F(const char* fmt, double v) {
  char b[64];
  std::snprintf(b, sizeof b, fmt, v);
  return b;
}
double D(const nlohmann::json& j, const char* a, const char* b = nullptr, const char* c = nullptr) {
  const nlohmann::json* p = &j;
  for (const char* k : {a, b, c}) {
    if (!k) break;
    if (!p->is_object() || !p->contains(k)) return 0;
    p = &(*p)[k];
  }
  return p->is_number() ? p->get<double>() : 0;
}
}  // namespace

std::string FormatStatusLine(const nlohmann::json& s) {
  std::string l = "[" + F("%6.1f", D(s, "uptime_s")) + " s] " + s.value("state", "?");
  l += " | in " + F("%.1f", D(s, "fps", "acquired")) + " fps, out " + F("%.1f", D(s, "fps", "published")) + " fps";
  l += " | dropped " + F("%.0f", D(s, "drops", "frame_sets")) + " sets, " + F("%.0f", D(s, "drops", "camera_frames")) +
       " frames";
  if (s.value("degraded", false)) {
    l += " | DEGRADED, missing:";
    for (const auto& m : s["missing_cameras"]) l += " " + m.get<std::string>();
  }
  if (D(s, "latency_ms", "count") > 0)
    l += " | latency " + F("%.1f", D(s, "latency_ms", "median")) + "/" + F("%.1f", D(s, "latency_ms", "p99")) +
         " ms (med/p99)";
  if (D(s, "backlog", "depth") > 1) l += " | backlog " + F("%.0f", D(s, "backlog", "depth")) + " sets";
  if (s.contains("recovery") && s["recovery"].value("running", false))
    l += " | recovering (" + F("%.0f", D(s, "recovery", "buffered")) + " buffered)";
  if (s.contains("tracker"))
    l += " | " + s["tracker"].value("status", "?") + " rms " + F("%.2f", D(s, "tracker", "rms_px")) + " px, " +
         F("%.0f", D(s, "tracker", "iterations")) + " it";
  if (s.contains("accuracy") && s["accuracy"].contains("mean"))
    l += " | vs truth " + F("%.1f", D(s, "accuracy", "mean")) + " mm";
  if (s.contains("recording") && s["recording"].value("state", "") == "recording")
    l += " | REC " + s["recording"].value("name", "") + " " +
         (D(s, "recording", "frame_sets_written") > 0 ? F("%.0f", D(s, "recording", "frame_sets_written")) + " sets"
                                                      : F("%.0f", D(s, "recording", "poses_written")) + " poses");
  else if (s.contains("recording") && s["recording"].value("state", "").rfind("stopped_", 0) == 0)
    l += " | " + s["recording"].value("message", "");
  l += " | clients " + std::to_string(s.contains("stream") ? s["stream"]["clients"].size() : 0);
  return l;
}

std::string FormatPoseSample(const std::string& line, std::size_t max_chars) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(line);
  } catch (const std::exception&) {
    return line.substr(0, max_chars);
  }
  for (const char* k : {"params", "parts", "joints"}) {
    if (j.contains(k) && j[k].is_array() && j[k].size() > 3) {
      nlohmann::json a = nlohmann::json::array();
      for (std::size_t i = 0; i < 3; ++i) a.push_back(j[k][i]);
      a.push_back("... " + std::to_string(j[k].size()) + " in all");
      j[k] = a;
    }
  }
  std::string s = j.dump();
  if (s.size() > max_chars) s = s.substr(0, max_chars) + "...";
  return s + "   (" + std::to_string(line.size()) + " bytes in full)";
}

std::string FormatSummary(const nlohmann::json& s, const std::vector<std::string>& files) {
  std::string o = "\n==== conetrackd summary ====\n";
  o += "source:      " + s.value("source", "") + "\n";
  // With background files the learnt sets are not acquired ones (acquired = tracked + dropped then).
  const bool from_files = s.contains("silhouette") && s["silhouette"].value("background_source", "") == "files";
  const std::string learnt = F("%.0f", D(s, "frame_sets", "learnt_background"));
  o += "frame sets:  " + F("%.0f", D(s, "frame_sets", "acquired")) + " acquired, " +
       (from_files ? std::string() : learnt + " learnt as background, ") + F("%.0f", D(s, "frame_sets", "tracked")) +
       " tracked, " + F("%.0f", D(s, "frame_sets", "dropped_overload")) + " dropped (overload), " +
       F("%.0f", D(s, "drops", "camera_frames")) + " camera frames lost\n";
  if (from_files) o += "background:  " + learnt + " sets learnt from the cameras' background files\n";
  o += "throughput:  " + F("%.1f", D(s, "fps", "published")) + " poses/s over " + F("%.1f", D(s, "uptime_s")) + " s\n";
  if (D(s, "latency_ms", "count") > 0)
    o += "latency:     trigger -> pose on the socket: median " + F("%.1f", D(s, "latency_ms", "median")) +
         " ms, p99 " + F("%.1f", D(s, "latency_ms", "p99")) + " ms, max " + F("%.1f", D(s, "latency_ms", "max")) +
         " ms\n";
  o += "stage cost:  ms per frame set (median/p99):";
  for (const char* st : {"silhouette", "tracker_wait", "tracker", "output"})
    o += std::string(" ") + st + " " + F("%.2f", D(s, "stage_ms", st, "median")) + "/" +
         F("%.2f", D(s, "stage_ms", st, "p99"));
  o += "\n";
  o += "tracker:     last status " + s["tracker"].value("status", "?") + ", RMS median " +
       F("%.2f", D(s, "tracker", "rms_px_recent", "median")) + " px, " + F("%.0f", D(s, "tracker", "lost_frames")) +
       " lost frames, " + F("%.0f", D(s, "tracker", "resets")) + " resets, " +
       F("%.0f", D(s, "tracker", "second_starts")) + " second starts (" +
       F("%.0f", D(s, "tracker", "second_starts_kept")) + " kept), " + F("%.0f", D(s, "tracker", "roll_flips")) +
       " roll flips (" + F("%.0f", D(s, "tracker", "roll_flips_kept")) + " kept), " +
       F("%.0f", D(s, "tracker", "rms_jumps")) + " residual jumps\n";
  if (s.contains("backlog"))
    o += "backlog:     tracker input queue: at most " + F("%.0f", D(s, "backlog", "max_depth")) + " of " +
         F("%.0f", D(s, "backlog", "capacity")) + " sets waiting, " + F("%.0f", D(s, "backlog", "dropped")) +
         " dropped; " + F("%.0f", D(s, "backlog", "stalls_bridged")) + " slow fits bridged, " +
         F("%.0f", D(s, "backlog", "flushes")) + " cut back; wait median " + F("%.1f", D(s, "backlog", "wait_ms", "median")) + " ms, p99 " +
         F("%.1f", D(s, "backlog", "wait_ms", "p99")) + " ms, max " + F("%.1f", D(s, "backlog", "wait_ms", "max")) +
         " ms; silhouette input queue: at most " + F("%.0f", D(s, "backlog", "silhouette", "max_depth")) + " of " +
         F("%.0f", D(s, "backlog", "silhouette", "capacity")) + ", " +
         F("%.0f", D(s, "backlog", "silhouette", "dropped")) + " dropped\n";
  if (s.contains("recovery")) {
    const nlohmann::json& r = s["recovery"];
    o += "recovery:    coverage recoveries " + r.value("mode", std::string("?")) + "; " +
         F("%.0f", D(s, "tracker", "coverage_flagged")) + " sets flagged";
    if (r.contains("started"))
      o += ", " + F("%.0f", D(r, "started")) + " started, " + F("%.0f", D(r, "handed_over")) + " handed over, " +
           F("%.0f", D(r, "rejected")) + " rejected, " + F("%.0f", D(r, "not_better")) + " not better, " +
           F("%.0f", D(r, "lost_in_catch_up")) + " lost in catch-up, " + F("%.0f", D(r, "abandoned")) +
           " abandoned (re-initialisations after a loss: " + F("%.0f", D(r, "reinit_started")) + " started, " +
           F("%.0f", D(r, "reinit_handed_over")) + " handed over); " + F("%.0f", D(r, "catch_up_frames")) + " catch-up frames, at most " +
           F("%.0f", D(r, "max_buffered")) + " buffered (of " + F("%.0f", D(r, "buffer_capacity")) +
           "), longest recovery " + F("%.0f", D(r, "max_recover_ms")) + " ms";
    o += "\n";
  }
  if (s.contains("accuracy") && s["accuracy"].contains("mean"))
    o += "accuracy:    joint-centre error vs simulation ground truth: mean " + F("%.1f", D(s, "accuracy", "mean")) +
         " mm, median " + F("%.1f", D(s, "accuracy", "median")) + " mm, p99 " + F("%.1f", D(s, "accuracy", "p99")) +
         " mm, max " + F("%.1f", D(s, "accuracy", "max")) + " mm over " + F("%.0f", D(s, "accuracy", "count")) +
         " tracked frames\n";
  else
    o += "accuracy:    no ground truth (real cameras or no tracked frame)\n";
  if (!files.empty()) {
    o += "session:     files written:\n";
    for (const auto& f : files) o += "               " + f + "\n";
  }
  return o;
}

}  // namespace conetrack::daemon
