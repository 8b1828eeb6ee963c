#include "daemon/config.h"

#include <unistd.h>
#include <yaml-cpp/yaml.h>

#include <cstdlib>
#include <fstream>
#include <set>
#include <sstream>

namespace conetrack::daemon {
namespace {

// Walks one YAML mapping, remembering which keys were read so that unknown
// (misspelt) keys are reported with their line.
class Section {
 public:
  Section(const YAML::Node& node, std::string path, const std::string& source)
      : node_(node), path_(std::move(path)), source_(source) {
    if (node_ && !node_.IsNull() && !node_.IsMap()) Fail(node_, path_, "a mapping of keys", Describe(node_));
  }
  ~Section() = default;

  [[noreturn]] void Fail(const YAML::Node& at, const std::string& key, const std::string& expected,
                         const std::string& got) const {
    std::ostringstream os;
    os << source_;
    const YAML::Mark mark = at ? at.Mark() : node_.Mark();
    if (mark.line >= 0) os << ":" << mark.line + 1;
    os << ": key '" << key << "': expected " << expected;
    if (!got.empty()) os << ", got " << got;
    throw ConfigError(os.str());
  }
  static std::string Describe(const YAML::Node& n) {
    if (!n) return "nothing";
    if (n.IsNull()) return "an empty value";
    if (n.IsMap()) return "a mapping";
    if (n.IsSequence()) return "a list";
    return "'" + n.Scalar() + "'";
  }
  std::string Key(const std::string& k) const { return path_.empty() ? k : path_ + "." + k; }
  YAML::Node Get(const std::string& k) {
    seen_.insert(k);
    if (!node_ || !node_.IsMap()) return YAML::Node(YAML::NodeType::Undefined);
    const YAML::Node& n = node_;
    return n[k];
  }

  void Read(const std::string& k, std::string* v) {
    YAML::Node n = Get(k);
    if (!n) return;
    if (n.IsNull()) { v->clear(); return; }
    if (!n.IsScalar()) Fail(n, Key(k), "a string", Describe(n));
    *v = n.Scalar();
  }
  void Read(const std::string& k, bool* v) {
    YAML::Node n = Get(k);
    if (!n) return;
    bool out;
    if (!n.IsScalar() || !YAML::convert<bool>::decode(n, out)) Fail(n, Key(k), "true or false", Describe(n));
    *v = out;
  }
  void Read(const std::string& k, double* v, double lo, double hi) {
    YAML::Node n = Get(k);
    if (!n) return;
    double out;
    if (!n.IsScalar() || !YAML::convert<double>::decode(n, out)) Fail(n, Key(k), "a number", Describe(n));
    if (!(out >= lo && out <= hi)) {
      std::ostringstream e;
      e << "a number in [" << lo << ", " << hi << "]";
      Fail(n, Key(k), e.str(), Describe(n));
    }
    *v = out;
  }
  void Read(const std::string& k, int* v, long lo, long hi) {
    YAML::Node n = Get(k);
    if (!n) return;
    long out;
    if (!n.IsScalar() || !YAML::convert<long>::decode(n, out)) Fail(n, Key(k), "an integer", Describe(n));
    if (out < lo || out > hi) {
      std::ostringstream e;
      e << "an integer in [" << lo << ", " << hi << "]";
      Fail(n, Key(k), e.str(), Describe(n));
    }
    *v = static_cast<int>(out);
  }
  void Read(const std::string& k, uint32_t* v) {
    int tmp = static_cast<int>(*v);
    Read(k, &tmp, 0, 2147483647L);
    *v = static_cast<uint32_t>(tmp);
  }
  void ReadChoice(const std::string& k, std::string* v, const std::vector<std::string>& choices) {
    YAML::Node n = Get(k);
    if (!n) return;
    std::string expected = "one of";
    for (const auto& c : choices) expected += " " + c;
    if (!n.IsScalar()) Fail(n, Key(k), expected, Describe(n));
    for (const auto& c : choices) {
      if (n.Scalar() == c) { *v = c; return; }
    }
    Fail(n, Key(k), expected, Describe(n));
  }
  // Reports any key that was never read.
  void CheckUnknown(const std::vector<std::string>& known_sections = {}) const {
    if (!node_ || !node_.IsMap()) return;
    for (const auto& kv : node_) {
      const std::string k = kv.first.Scalar();
      if (seen_.count(k)) continue;
      std::string expected = "one of";
      for (const auto& s : seen_) expected += " " + s;
      std::ostringstream os;
      os << source_ << ":" << kv.first.Mark().line + 1 << ": unknown key '" << Key(k)
         << "' (misspelt?); expected " << expected;
      throw ConfigError(os.str());
    }
  }
  const YAML::Node& node() const { return node_; }
  const std::string& path() const { return path_; }

 private:
  YAML::Node node_;
  std::string path_;
  const std::string& source_;
  std::set<std::string> seen_;
};

void ParseCameras(const YAML::Node& list, const std::string& source, RigConfig* rig, Section* parent) {
  if (!list) return;
  if (!list.IsSequence()) parent->Fail(list, "rig.cameras", "a list of cameras", Section::Describe(list));
  rig->cameras.clear();
  std::set<std::string> names;
  for (std::size_t i = 0; i < list.size(); ++i) {
    const std::string path = "rig.cameras[" + std::to_string(i) + "]";
    Section c(list[i], path, source);
    CameraConfig cam;
    cam.name = "cam" + std::to_string(i);
    c.Read("name", &cam.name);
    c.ReadChoice("driver", &cam.driver, {"synthetic", "aravis", "dc1394", "video"});
    c.Read("id", &cam.id);
    c.Read("background", &cam.background);
    if (!cam.background.empty() && cam.driver != "video")
      c.Fail(list[i], path + ".background", "no background file for driver " + cam.driver +
                                                " (background files are for the video driver; live cameras learn "
                                                "the empty scene at start-up)",
             "'" + cam.background + "'");
    YAML::Node s = c.Get("settings");
    if (s) {
      if (!s.IsMap()) c.Fail(s, path + ".settings", "a mapping of driver settings", Section::Describe(s));
      for (const auto& kv : s) {
        if (!kv.second.IsScalar())
          c.Fail(kv.second, path + ".settings." + kv.first.Scalar(), "a scalar value", Section::Describe(kv.second));
        cam.settings[kv.first.Scalar()] = kv.second.Scalar();
      }
    }
    if (cam.driver != "synthetic" && cam.id.empty())
      c.Fail(list[i], path + ".id", "a device id for driver " + cam.driver, "none");
    if (!names.insert(cam.name).second) c.Fail(list[i], path + ".name", "a unique camera name", "'" + cam.name + "' twice");
    c.CheckUnknown();
    rig->cameras.push_back(cam);
  }
  // Background files for some cameras only would learn the others from frames that show the subject.
  for (std::size_t i = 0; i < rig->cameras.size(); ++i)
    if (rig->cameras[i].background.empty() != rig->cameras[0].background.empty()) {
      const std::size_t missing = rig->cameras[i].background.empty() ? i : 0;
      parent->Fail(list[missing], "rig.cameras[" + std::to_string(missing) + "].background",
                   "a background file for every camera or for none", "none for " + rig->cameras[missing].name);
    }
}

}  // namespace

const char* DefaultConfigYaml() {
  return R"(# conetrackd embedded default: a simulated six-camera rig, built-in motion.
rig:
  calibration: ""
  simulation:
    num_cameras: 6
    width: 800
    height: 600
    motion: builtin
    noise_sigma: 2.0
    empty_frames: 10
    seed: 1
trigger:
  mode: software
  fps: 30
  realtime: true
silhouette:
  method: statistical
outputs:
  tcp:
    enabled: true
    bind: 127.0.0.1
    port: 7400
recording:
  directory: ""
)";
}

DaemonConfig LoadDefaultConfig() {
  DaemonConfig c = ParseConfig(DefaultConfigYaml(), "<embedded default>");
  return c;
}

DaemonConfig ParseConfig(const std::string& yaml_text, const std::string& source) {
  YAML::Node root;
  try {
    root = YAML::Load(yaml_text);
  } catch (const YAML::Exception& e) {
    std::ostringstream os;
    os << source;
    if (e.mark.line >= 0) os << ":" << e.mark.line + 1;
    os << ": YAML syntax error: " << e.msg;
    throw ConfigError(os.str());
  }
  DaemonConfig cfg;
  cfg.source = source;
  Section top(root, "", source);

  {
    Section rig(top.Get("rig"), "rig", source);
    rig.Read("calibration", &cfg.rig.calibration);
    {
      Section sim(rig.Get("simulation"), "rig.simulation", source);
      auto& s = cfg.rig.simulation;
      sim.Read("num_cameras", &s.num_cameras, 1, 32);
      sim.Read("width", &s.width, 64, 8192);
      sim.Read("height", &s.height, 48, 8192);
      sim.Read("motion", &s.motion);
      sim.Read("noise_sigma", &s.noise_sigma, 0, 50);
      sim.Read("empty_frames", &s.empty_frames, 1, 1000);
      sim.Read("seed", &s.seed);
      sim.CheckUnknown();
      if (s.motion.empty()) s.motion = "builtin";
    }
    ParseCameras(rig.Get("cameras"), source, &cfg.rig, &rig);
    rig.CheckUnknown();
    cfg.rig.simulated = true;
    for (const auto& c : cfg.rig.cameras) {
      if (c.driver != "synthetic") cfg.rig.simulated = false;
    }
    if (!cfg.rig.simulated && cfg.rig.calibration.empty())
      rig.Fail(rig.node(), "rig.calibration", "a calibration file for a rig of real cameras", "none");
  }
  {
    Section t(top.Get("trigger"), "trigger", source);
    t.ReadChoice("mode", &cfg.trigger.mode, {"software", "gpio", "free_run"});
    t.Read("fps", &cfg.trigger.fps, 0.1, 1000);
    t.Read("gpio_chip", &cfg.trigger.gpio_chip);
    t.Read("gpio_line", &cfg.trigger.gpio_line, 0, 4096);
    t.Read("realtime", &cfg.trigger.realtime);
    t.CheckUnknown();
  }
  {
    Section s(top.Get("silhouette"), "silhouette", source);
    auto& c = cfg.silhouette;
    s.ReadChoice("method", &c.method, {"statistical", "mog2"});
    s.Read("background_frames", &c.background_frames, 1, 1000);
    s.Read("threshold_sigma", &c.threshold_sigma, 0.5, 50);
    s.Read("min_sigma", &c.min_sigma, 0.1, 100);
    s.Read("shadow_tolerance", &c.shadow_tolerance);
    s.Read("shadow_ratio_low", &c.shadow_ratio_low, 0, 1);
    s.Read("highlight_ratio_max", &c.highlight_ratio_max, 1, 10);
    s.Read("open_px", &c.open_px, 0, 20);
    s.Read("close_px", &c.close_px, 0, 20);
    s.Read("roi_margin_px", &c.roi_margin_px, 0, 10000);
    s.CheckUnknown();
  }
  {
    Section b(top.Get("body_model"), "body_model", source);
    b.Read("file", &cfg.body_model.file);
    b.Read("height_m", &cfg.body_model.height_m, 0, 3);
    b.CheckUnknown();
  }
  {
    Section t(top.Get("tracker"), "tracker", source);
    t.Read("max_iterations", &cfg.tracker.max_iterations, 1, 1000);
    t.Read("sliding_term", &cfg.tracker.sliding_term);
    t.Read("lost_rms_px", &cfg.tracker.lost_rms_px, 0.1, 1000);
    t.Read("coverage_lost_fraction", &cfg.tracker.coverage_lost_fraction, 0, 1);
    t.Read("reverse_weight", &cfg.tracker.reverse_weight, 0, 100);
    t.Read("rematch_px", &cfg.tracker.rematch_px, 0, 1000);
    t.Read("coverage_hull_l", &cfg.tracker.coverage_hull_l, 0, 1000);
    t.Read("twist_soft_limit", &cfg.tracker.twist_soft_limit, 0, 1e7);
    t.Read("init_small_twist", &cfg.tracker.init_small_twist);
    t.Read("rest_model_scales", &cfg.tracker.rest_model_scales);
    t.Read("coverage_recovery", &cfg.tracker.coverage_recovery);
    // Factors of the running RMS: 0 (off) or at least 1.
    for (auto [key, value] : {std::pair<const char*, double*>{"rms_jump_recovery", &cfg.tracker.rms_jump_recovery},
                              {"second_start", &cfg.tracker.second_start}}) {
      t.Read(key, value, 0, 100);
      if (*value > 0 && *value < 1)
        t.Fail(t.node()[key], std::string("tracker.") + key, "0 (off) or a factor of at least 1 (of the running RMS)",
               Section::Describe(t.node()[key]));
    }
    t.Read("async_recovery", &cfg.tracker.async_recovery);
    t.Read("async_reinitialise", &cfg.tracker.async_reinitialise);
    t.Read("recovery_buffer", &cfg.tracker.recovery_buffer, 1, 100000);
    t.Read("roll_flip", &cfg.tracker.roll_flip, 0, 100000);
    t.ReadChoice("init", &cfg.tracker.init, {"silhouettes", "ground_truth"});
    // The off-thread recovery (daemon/async_recovery.h) handles coverage failures only: its worker starts from the
    // flagged pose without the main tracker's running RMS, so a residual jump is recovered inline or not at all.
    if (cfg.tracker.rms_jump_recovery > 0 && cfg.tracker.async_recovery)
      t.Fail(t.node()["rms_jump_recovery"] ? t.node()["rms_jump_recovery"] : t.node()["async_recovery"],
             "tracker.rms_jump_recovery", "0 while tracker.async_recovery is true (the residual-jump recovery "
             "runs inline: set async_recovery: false)", Section::Describe(t.node()["rms_jump_recovery"]));
    if (cfg.tracker.init == "ground_truth" && !cfg.rig.simulated)
      t.Fail(t.node()["init"], "tracker.init",
             "\"silhouettes\" for a rig of real cameras (ground truth exists only in simulation)", "'ground_truth'");
    t.CheckUnknown();
  }
  {
    Section p(top.Get("pipeline"), "pipeline", source);
    p.Read("queue_depth", &cfg.pipeline.queue_depth, 1, 1000);
    p.Read("silhouette_threads", &cfg.pipeline.silhouette_threads, 1, 64);
    p.Read("tracker_backlog", &cfg.pipeline.tracker_backlog, 1, 100000);
    p.Read("silhouette_backlog", &cfg.pipeline.silhouette_backlog, 1, 100000);
    p.CheckUnknown();
  }
  {
    Section o(top.Get("outputs"), "outputs", source);
    {
      Section tcp(o.Get("tcp"), "outputs.tcp", source);
      tcp.Read("enabled", &cfg.outputs.tcp_enabled);
      tcp.Read("bind", &cfg.outputs.tcp_bind);
      tcp.Read("port", &cfg.outputs.tcp_port, 0, 65535);
      tcp.Read("client_queue", &cfg.outputs.client_queue, 1, 1000000);
      tcp.CheckUnknown();
    }
    {
      Section ctl(o.Get("control"), "outputs.control", source);
      ctl.Read("socket", &cfg.outputs.control_socket);
      std::string mode;
      ctl.Read("mode", &mode);
      if (!mode.empty()) {
        char* end = nullptr;
        long m = std::strtol(mode.c_str(), &end, 8);
        if (*end != '\0' || m < 0 || m > 0777)
          ctl.Fail(ctl.node()["mode"], "outputs.control.mode", "an octal file mode such as 0660", "'" + mode + "'");
        cfg.outputs.control_socket_mode = static_cast<int>(m);
      }
      ctl.CheckUnknown();
    }
    {
      Section pf(o.Get("pose_files"), "outputs.pose_files", source);
      pf.Read("tsv", &cfg.outputs.pose_tsv);
      pf.Read("bvh", &cfg.outputs.pose_bvh);
      pf.Read("directory", &cfg.outputs.pose_directory);
      pf.CheckUnknown();
    }
    o.CheckUnknown();
  }
  {
    Section r(top.Get("recording"), "recording", source);
    r.Read("directory", &cfg.recording.directory);
    r.Read("chunk_frames", &cfg.recording.chunk_frames, 1, 100000);
    r.Read("fsync", &cfg.recording.fsync);
    r.Read("min_free_mb", &cfg.recording.min_free_mb, 0, 1e9);
    r.Read("auto_start", &cfg.recording.auto_start);
    r.Read("queue_depth", &cfg.recording.queue_depth, 1, 100000);
    r.CheckUnknown();
  }
  top.Read("watchdog_s", &cfg.watchdog_s, 0, 3600);
  top.CheckUnknown();
  return cfg;
}

DaemonConfig LoadConfigFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw ConfigError(path + ": cannot read the configuration file (does it exist? is it readable?)");
  std::stringstream ss;
  ss << in.rdbuf();
  return ParseConfig(ss.str(), path);
}

std::string DaemonConfig::ControlSocketPath() const {
  if (!outputs.control_socket.empty()) return outputs.control_socket;
  if (const char* d = std::getenv("RUNTIME_DIRECTORY"); d && *d) return std::string(d) + "/control.sock";
  if (const char* d = std::getenv("XDG_RUNTIME_DIR"); d && *d) return std::string(d) + "/conetrackd.sock";
  return "/tmp/conetrackd-" + std::to_string(getuid()) + ".sock";
}

std::string DaemonConfig::RecordingDirectory() const {
  if (!recording.directory.empty()) return recording.directory;
  if (const char* d = std::getenv("STATE_DIRECTORY"); d && *d) return std::string(d) + "/sessions";
  return "conetrack-sessions";
}

std::string ConfigToYaml(const DaemonConfig& c) {
  YAML::Emitter e;
  e.SetDoublePrecision(12);  // 12 significant digits: 0.05, not 0.050000000000000003
  e << YAML::BeginMap;
  e << YAML::Key << "rig" << YAML::Value << YAML::BeginMap;
  e << YAML::Key << "calibration" << YAML::Value << c.rig.calibration;
  const auto& s = c.rig.simulation;
  e << YAML::Key << "simulation" << YAML::Value << YAML::BeginMap << YAML::Key << "num_cameras" << YAML::Value
    << s.num_cameras << YAML::Key << "width" << YAML::Value << s.width << YAML::Key << "height" << YAML::Value
    << s.height << YAML::Key << "motion" << YAML::Value << s.motion << YAML::Key << "noise_sigma" << YAML::Value
    << s.noise_sigma << YAML::Key << "empty_frames" << YAML::Value << s.empty_frames << YAML::Key << "seed"
    << YAML::Value << s.seed << YAML::EndMap;
  if (!c.rig.cameras.empty()) {
    e << YAML::Key << "cameras" << YAML::Value << YAML::BeginSeq;
    for (const auto& cam : c.rig.cameras) {
      e << YAML::BeginMap << YAML::Key << "name" << YAML::Value << cam.name << YAML::Key << "driver" << YAML::Value
        << cam.driver << YAML::Key << "id" << YAML::Value << cam.id;
      if (!cam.background.empty()) e << YAML::Key << "background" << YAML::Value << cam.background;
      if (!cam.settings.empty()) {
        e << YAML::Key << "settings" << YAML::Value << YAML::BeginMap;
        for (const auto& [k, v] : cam.settings) e << YAML::Key << k << YAML::Value << v;
        e << YAML::EndMap;
      }
      e << YAML::EndMap;
    }
    e << YAML::EndSeq;
  }
  e << YAML::EndMap;
  const auto& t = c.trigger;
  e << YAML::Key << "trigger" << YAML::Value << YAML::BeginMap << YAML::Key << "mode" << YAML::Value << t.mode
    << YAML::Key << "fps" << YAML::Value << t.fps << YAML::Key << "gpio_chip" << YAML::Value << t.gpio_chip
    << YAML::Key << "gpio_line" << YAML::Value << t.gpio_line << YAML::Key << "realtime" << YAML::Value
    << t.realtime << YAML::EndMap;
  const auto& si = c.silhouette;
  e << YAML::Key << "silhouette" << YAML::Value << YAML::BeginMap << YAML::Key << "method" << YAML::Value
    << si.method << YAML::Key << "background_frames" << YAML::Value << si.background_frames << YAML::Key
    << "threshold_sigma" << YAML::Value << si.threshold_sigma << YAML::Key << "min_sigma" << YAML::Value
    << si.min_sigma << YAML::Key << "shadow_tolerance" << YAML::Value << si.shadow_tolerance << YAML::Key
    << "shadow_ratio_low" << YAML::Value << si.shadow_ratio_low << YAML::Key << "highlight_ratio_max" << YAML::Value
    << si.highlight_ratio_max << YAML::Key << "open_px" << YAML::Value << si.open_px << YAML::Key << "close_px"
    << YAML::Value << si.close_px << YAML::Key << "roi_margin_px" << YAML::Value << si.roi_margin_px << YAML::EndMap;
  e << YAML::Key << "body_model" << YAML::Value << YAML::BeginMap << YAML::Key << "file" << YAML::Value
    << c.body_model.file << YAML::Key << "height_m" << YAML::Value << c.body_model.height_m << YAML::EndMap;
  e << YAML::Key << "tracker" << YAML::Value << YAML::BeginMap << YAML::Key << "max_iterations" << YAML::Value
    << c.tracker.max_iterations << YAML::Key << "sliding_term" << YAML::Value << c.tracker.sliding_term << YAML::Key
    << "lost_rms_px" << YAML::Value << c.tracker.lost_rms_px << YAML::Key << "coverage_lost_fraction" << YAML::Value
    << c.tracker.coverage_lost_fraction << YAML::Key << "reverse_weight" << YAML::Value << c.tracker.reverse_weight
    << YAML::Key << "rematch_px" << YAML::Value << c.tracker.rematch_px
    << YAML::Key << "coverage_hull_l" << YAML::Value << c.tracker.coverage_hull_l
    << YAML::Key << "twist_soft_limit" << YAML::Value << c.tracker.twist_soft_limit
    << YAML::Key << "init_small_twist" << YAML::Value << c.tracker.init_small_twist
    << YAML::Key << "rest_model_scales" << YAML::Value << c.tracker.rest_model_scales
    << YAML::Key << "coverage_recovery" << YAML::Value
    << c.tracker.coverage_recovery << YAML::Key << "rms_jump_recovery" << YAML::Value << c.tracker.rms_jump_recovery
    << YAML::Key << "second_start" << YAML::Value << c.tracker.second_start
    << YAML::Key << "roll_flip" << YAML::Value << c.tracker.roll_flip
    << YAML::Key << "async_recovery" << YAML::Value << c.tracker.async_recovery
    << YAML::Key << "async_reinitialise" << YAML::Value << c.tracker.async_reinitialise
    << YAML::Key << "recovery_buffer" << YAML::Value << c.tracker.recovery_buffer << YAML::Key << "init" << YAML::Value
    << c.tracker.init << YAML::EndMap;
  e << YAML::Key << "pipeline" << YAML::Value << YAML::BeginMap << YAML::Key << "queue_depth" << YAML::Value
    << c.pipeline.queue_depth << YAML::Key << "silhouette_threads" << YAML::Value << c.pipeline.silhouette_threads
    << YAML::Key << "tracker_backlog" << YAML::Value << c.pipeline.tracker_backlog << YAML::Key
    << "silhouette_backlog" << YAML::Value << c.pipeline.silhouette_backlog << YAML::EndMap;
  const auto& o = c.outputs;
  char mode[16];
  std::snprintf(mode, sizeof mode, "0%o", o.control_socket_mode);
  e << YAML::Key << "outputs" << YAML::Value << YAML::BeginMap;
  e << YAML::Key << "tcp" << YAML::Value << YAML::BeginMap << YAML::Key << "enabled" << YAML::Value
    << o.tcp_enabled << YAML::Key << "bind" << YAML::Value << o.tcp_bind << YAML::Key << "port" << YAML::Value
    << o.tcp_port << YAML::Key << "client_queue" << YAML::Value << o.client_queue << YAML::EndMap;
  e << YAML::Key << "control" << YAML::Value << YAML::BeginMap << YAML::Key << "socket" << YAML::Value
    << o.control_socket << YAML::Key << "mode" << YAML::Value << std::string(mode) << YAML::EndMap;
  e << YAML::Key << "pose_files" << YAML::Value << YAML::BeginMap << YAML::Key << "tsv" << YAML::Value
    << o.pose_tsv << YAML::Key << "bvh" << YAML::Value << o.pose_bvh << YAML::Key << "directory" << YAML::Value
    << o.pose_directory << YAML::EndMap;
  e << YAML::EndMap;
  const auto& r = c.recording;
  e << YAML::Key << "recording" << YAML::Value << YAML::BeginMap << YAML::Key << "directory" << YAML::Value
    << r.directory << YAML::Key << "chunk_frames" << YAML::Value << r.chunk_frames << YAML::Key << "fsync"
    << YAML::Value << r.fsync << YAML::Key << "min_free_mb" << YAML::Value << r.min_free_mb << YAML::Key
    << "auto_start" << YAML::Value << r.auto_start << YAML::Key << "queue_depth" << YAML::Value << r.queue_depth
    << YAML::EndMap;
  e << YAML::Key << "watchdog_s" << YAML::Value << c.watchdog_s;
  e << YAML::EndMap;
  return std::string(e.c_str()) + "\n";
}

}  // namespace conetrack::daemon
