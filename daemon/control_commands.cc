#include "daemon/control_commands.h"

#include <map>
#include <set>
#include <vector>

namespace conetrack::daemon {
namespace {

struct CommandSpec {
  std::vector<std::string> required;  // string fields
  std::vector<std::string> optional;
  std::string help;
};

const std::map<std::string, CommandSpec>& Commands() {
  static const std::map<std::string, CommandSpec> c = {
      {"status", {{}, {}, "per-camera fps and drops, queues, latency, tracker, accuracy, recording, disk"}},
      {"record.start", {{"name"}, {"raw_frames"}, "start recording session <name> (raw frames + poses) in recording.directory"}},
      {"record.stop", {{}, {}, "stop the recording (files flushed and closed)"}},
      {"background.relearn", {{}, {}, "learn the background again from the next frame sets (empty the scene first), or from the background files"}},
      {"tracker.reinit", {{}, {}, "forget the track and re-initialise from the silhouettes"}},
      {"config.reload", {{}, {}, "re-read the configuration file; apply what can change live"}},
      {"help", {{}, {}, "this list"}},
  };
  return c;
}

nlohmann::json Fail(const std::string& m) { return ControlServer::Error(m); }

}  // namespace

ControlServer::Handler MakeControlHandler(Pipeline* pipeline, std::function<nlohmann::json()> reload) {
  return [pipeline, reload](const nlohmann::json& req) -> nlohmann::json {
    const std::string cmd = req["cmd"].get<std::string>();
    auto it = Commands().find(cmd);
    if (it == Commands().end()) {
      std::string names;
      for (const auto& [n, s] : Commands()) names += (names.empty() ? "" : ", ") + n;
      return Fail("unknown command '" + cmd + "' (commands: " + names + ")");
    }
    const CommandSpec& spec = it->second;
    std::set<std::string> allowed = {"cmd", "id"};
    allowed.insert(spec.required.begin(), spec.required.end());
    allowed.insert(spec.optional.begin(), spec.optional.end());
    for (const auto& [k, v] : req.items()) {
      if (!allowed.count(k)) {
        std::string fields;
        for (const auto& f : spec.required) fields += " " + f;
        for (const auto& f : spec.optional) fields += " " + f;
        return Fail("command '" + cmd + "': unknown field '" + k + "'" +
                    (fields.empty() ? " (it takes no fields)" : " (fields:" + fields + ")"));
      }
    }
    for (const auto& f : spec.required) {
      if (!req.contains(f)) return Fail("command '" + cmd + "': missing field '" + f + "' (a string)");
      if (!req[f].is_string()) return Fail("command '" + cmd + "': field '" + f + "' must be a string, got " + req[f].dump());
    }
    if (cmd == "status") {
      nlohmann::json s = pipeline->Status();
      s["ok"] = true;
      return s;
    }
    if (cmd == "record.start") {
      std::string error;
      bool raw = true;
      if (req.contains("raw_frames")) {
        if (!req["raw_frames"].is_boolean())
          return Fail("command 'record.start': field 'raw_frames' must be true or false, got " + req["raw_frames"].dump());
        raw = req["raw_frames"].get<bool>();
      }
      if (!pipeline->StartRecording(req["name"].get<std::string>(), &error, raw)) return Fail(error);
      const nlohmann::json st = pipeline->Status()["recording"];
      return {{"ok", true}, {"recording", st}};
    }
    if (cmd == "record.stop") {
      if (pipeline->Status()["recording"]["state"] != "recording") return Fail("no recording is running");
      const RecorderStatus r = pipeline->StopRecording();
      return {{"ok", true},
              {"recording", {{"state", r.state}, {"name", r.name}, {"directory", r.directory},
                             {"frame_sets_written", r.frame_sets_written}, {"poses_written", r.poses_written},
                             {"frame_sets_dropped", r.frame_sets_dropped}, {"seconds", r.seconds}}},
              {"files", pipeline->last_recording_files()}};
    }
    if (cmd == "background.relearn") {
      std::string error;
      if (!pipeline->RelearnBackground(&error)) return Fail(error);
      const std::string n = std::to_string(pipeline->config().silhouette.background_frames);
      return {{"ok", true},
              {"message", pipeline->background_from_files()
                              ? "learning the background again from the background files (" + n + " frames each)"
                              : "learning the background from the next " + n + " frame sets; keep the scene empty"}};
    }
    if (cmd == "tracker.reinit") {
      pipeline->ReinitialiseTracker();
      return {{"ok", true}, {"message", "the tracker re-initialises from the silhouettes at the next frame set"}};
    }
    if (cmd == "config.reload") {
      nlohmann::json r = reload();
      r["ok"] = true;
      return r;
    }
    nlohmann::json help = nlohmann::json::object();
    for (const auto& [n, s] : Commands()) help[n] = {{"fields", s.required}, {"help", s.help}};
    return {{"ok", true}, {"commands", help}};
  };
}

}  // namespace conetrack::daemon
