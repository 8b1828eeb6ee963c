#include "daemon/pose_message.h"

#include <cmath>
#include <cstdio>

namespace conetrack::daemon {
namespace {

void AppendNumber(std::string* out, double v, const char* fmt = "%.9g") {
  if (!std::isfinite(v)) {  // JSON has no NaN/Inf
    out->append("null");
    return;
  }
  char buf[32];
  int n = std::snprintf(buf, sizeof buf, fmt, v);
  out->append(buf, static_cast<std::size_t>(n));
}
void AppendInt(std::string* out, long long v) { out->append(std::to_string(v)); }
void AppendString(std::string* out, const std::string& s) {
  out->push_back('"');
  for (char c : s) {
    if (c == '"' || c == '\\') {
      out->push_back('\\');
      out->push_back(c);
    } else if (static_cast<unsigned char>(c) < 0x20) {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\u%04x", c);
      out->append(buf);
    } else {
      out->push_back(c);
    }
  }
  out->push_back('"');
}

}  // namespace

const char* TrackStatusName(TrackStatus s) {
  switch (s) {
    case TrackStatus::kTracking: return "tracking";
    case TrackStatus::kLost: return "lost";
    case TrackStatus::kReinitialising: return "reinitialising";
    case TrackStatus::kNoData: return "no_data";
    case TrackStatus::kInitialising: return "initialising";
  }
  return "?";
}

bool ParseTrackStatus(const std::string& name, TrackStatus* s) {
  for (TrackStatus t : {TrackStatus::kTracking, TrackStatus::kLost, TrackStatus::kReinitialising,
                        TrackStatus::kNoData, TrackStatus::kInitialising}) {
    if (name == TrackStatusName(t)) {
      *s = t;
      return true;
    }
  }
  return false;
}

std::string EncodeHello(const std::vector<std::string>& part_names, const std::vector<int>& part_parents,
                        const std::vector<std::string>& param_names, int num_cameras, double fps) {
  nlohmann::json j;
  j["type"] = "hello";
  j["protocol"] = kPoseProtocolVersion;
  j["server"] = "conetrackd";
  j["units"] = {{"length", "m"}, {"angle", "rad"}, {"time", "ns, CLOCK_MONOTONIC of the daemon host"}};
  j["frame"] = "world (rig calibration frame; Z up for the simulated rig)";
  j["parts"] = part_names;
  j["part_parents"] = part_parents;
  j["joints"] = part_names;  // joint i is the origin of part i
  j["params"] = param_names;
  j["cameras"] = num_cameras;
  j["fps"] = fps;
  return j.dump() + "\n";
}

std::string EncodeBye(const std::string& reason) {
  nlohmann::json j{{"type", "bye"}, {"protocol", kPoseProtocolVersion}, {"reason", reason}};
  return j.dump() + "\n";
}

std::string EncodePose(const PoseSample& s) {
  std::string o;
  o.reserve(256 + 20 * s.params.size() + 90 * s.parts.size() + 40 * s.joints_m.size());
  o += "{\"type\":\"pose\",\"protocol\":";
  AppendInt(&o, kPoseProtocolVersion);
  o += ",\"frame\":";
  AppendInt(&o, static_cast<long long>(s.frame));
  o += ",\"trigger\":";
  AppendInt(&o, s.trigger);
  o += ",\"trigger_time_ns\":";
  AppendInt(&o, s.trigger_time_ns);
  o += ",\"output_time_ns\":";
  AppendInt(&o, s.output_time_ns);
  o += ",\"status\":";
  AppendString(&o, TrackStatusName(s.status));
  o += ",\"cameras_used\":";
  AppendInt(&o, s.cameras_used);
  o += ",\"cameras_total\":";
  AppendInt(&o, s.cameras_total);
  o += ",\"rms_px\":";
  AppendNumber(&o, s.rms_px, "%.4f");
  o += ",\"iterations\":";
  AppendInt(&o, s.iterations);
  o += ",\"params\":[";
  for (std::size_t i = 0; i < s.params.size(); ++i) {
    if (i) o.push_back(',');
    AppendNumber(&o, s.params[i]);
  }
  o += "],\"parts\":[";
  for (std::size_t i = 0; i < s.parts.size(); ++i) {
    if (i) o.push_back(',');
    const auto& q = s.parts[i].rotation;
    const auto& t = s.parts[i].translation_m;
    o.push_back('[');
    const double v[7] = {q.w(), q.x(), q.y(), q.z(), t.x(), t.y(), t.z()};
    for (int k = 0; k < 7; ++k) {
      if (k) o.push_back(',');
      AppendNumber(&o, v[k], "%.7g");
    }
    o.push_back(']');
  }
  o += "],\"joints\":[";
  for (std::size_t i = 0; i < s.joints_m.size(); ++i) {
    if (i) o.push_back(',');
    o.push_back('[');
    for (int k = 0; k < 3; ++k) {
      if (k) o.push_back(',');
      AppendNumber(&o, s.joints_m[i][k], "%.7g");
    }
    o.push_back(']');
  }
  o += "],\"drops\":{\"camera_frames\":";
  AppendInt(&o, static_cast<long long>(s.drops.camera_frames));
  o += ",\"frame_sets\":";
  AppendInt(&o, static_cast<long long>(s.drops.frame_sets));
  o += ",\"recording\":";
  AppendInt(&o, static_cast<long long>(s.drops.recording));
  o += "}";
  if (s.ground_truth_error_mm >= 0) {
    o += ",\"ground_truth_error_mm\":";
    AppendNumber(&o, s.ground_truth_error_mm, "%.3f");
  }
  o += "}\n";
  return o;
}

bool DecodePose(const std::string& line, PoseSample* s, std::string* error) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(line);
  } catch (const nlohmann::json::exception& e) {
    *error = std::string("not JSON: ") + e.what();
    return false;
  }
  auto need = [&](const char* key) {
    if (!j.contains(key)) {
      *error = std::string("missing field '") + key + "'";
      return false;
    }
    return true;
  };
  try {
    for (const char* k : {"type", "protocol", "frame", "trigger", "trigger_time_ns", "status", "rms_px",
                          "iterations", "params", "parts", "joints", "drops", "cameras_used", "cameras_total"}) {
      if (!need(k)) return false;
    }
    if (j["type"] != "pose") {
      *error = "field 'type' is not \"pose\"";
      return false;
    }
    if (j["protocol"].get<int>() != kPoseProtocolVersion) {
      *error = "unsupported protocol version " + j["protocol"].dump();
      return false;
    }
    s->frame = j["frame"].get<uint64_t>();
    s->trigger = j["trigger"].get<int64_t>();
    s->trigger_time_ns = j["trigger_time_ns"].get<int64_t>();
    s->output_time_ns = j.value("output_time_ns", int64_t{0});
    if (!ParseTrackStatus(j["status"].get<std::string>(), &s->status)) {
      *error = "field 'status': unknown value " + j["status"].dump();
      return false;
    }
    s->cameras_used = j["cameras_used"].get<int>();
    s->cameras_total = j["cameras_total"].get<int>();
    s->rms_px = j["rms_px"].is_null() ? NAN : j["rms_px"].get<double>();
    s->iterations = j["iterations"].get<int>();
    s->params.clear();
    for (const auto& v : j["params"]) s->params.push_back(v.is_null() ? NAN : v.get<double>());
    s->parts.clear();
    for (const auto& p : j["parts"]) {
      if (p.size() != 7) {
        *error = "field 'parts': each entry needs 7 numbers (qw qx qy qz x y z)";
        return false;
      }
      PartPose pp;
      pp.rotation = Eigen::Quaterniond(p[0].get<double>(), p[1].get<double>(), p[2].get<double>(), p[3].get<double>());
      pp.translation_m = {p[4].get<double>(), p[5].get<double>(), p[6].get<double>()};
      s->parts.push_back(pp);
    }
    s->joints_m.clear();
    for (const auto& p : j["joints"]) {
      if (p.size() != 3) {
        *error = "field 'joints': each entry needs 3 numbers";
        return false;
      }
      s->joints_m.emplace_back(p[0].get<double>(), p[1].get<double>(), p[2].get<double>());
    }
    const auto& d = j["drops"];
    s->drops.camera_frames = d.at("camera_frames").get<uint64_t>();
    s->drops.frame_sets = d.at("frame_sets").get<uint64_t>();
    s->drops.recording = d.at("recording").get<uint64_t>();
    s->ground_truth_error_mm = j.value("ground_truth_error_mm", -1.0);
  } catch (const nlohmann::json::exception& e) {
    *error = std::string("wrong field type: ") + e.what();
    return false;
  }
  return true;
}

}  // namespace conetrack::daemon
