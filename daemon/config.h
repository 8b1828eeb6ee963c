// DaemonConfig: the one configuration of conetrackd.
//
// Purpose: describes the rig (cameras: driver, id, settings; calibration
// file), the trigger, the silhouette stage, the body model, the tracker, the
// outputs (TCP pose stream, control socket, pose files) and the recording
// directory. It is read from YAML (see daemon/conetrackd.example.yaml, which
// documents every key) and validated before anything starts: an error names
// the file, the line and the key, and says what is expected.
//
// The embedded default (LoadDefaultConfig(), no file) is a simulated six-camera
// rig driven by the built-in motion, so that conetrackd runs on any machine.
//
// Units: as in the key names (exposure_us, _px, _m, _mb, _s); fps in Hz.
// Thread-safety: a plain value; copy it.
#pragma once

#include <cstdint>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

namespace conetrack::daemon {

// Thrown for an invalid configuration; what() reads
// "FILE:LINE: key 'a.b.c': expected ..., got ...".
class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct CameraConfig {
  std::string name;                              // e.g. "cam0"
  std::string driver = "synthetic";              // synthetic | aravis | dc1394 | video
  std::string id;                                // driver-specific device id / file
  std::map<std::string, std::string> settings;   // driver settings (exposure_us, gain_db, ...)
  // Video driver only: a recording of the empty scene (video file, image or image-sequence pattern, as `id`)
  // learnt as this camera's background instead of the first frame sets of `id`, for recordings whose subject is
  // in view from the first frame (e.g. ../shared/data/utrecht/camN/background.avi). Every camera or none.
  std::string background;
};

struct SimulationConfig {
  int num_cameras = 6;
  int width = 800;
  int height = 600;
  std::string motion = "builtin";  // "builtin" or a BVH file
  double noise_sigma = 2.0;        // grey-level noise of the synthetic images
  int empty_frames = 10;           // empty-scene frames shown first (background learning)
  uint32_t seed = 1;
};

struct RigConfig {
  std::string calibration;  // rig calibration file; empty: the simulated rig's own cameras
  bool simulated = true;    // true when every camera uses the synthetic driver
  SimulationConfig simulation;
  std::vector<CameraConfig> cameras;
};

struct TriggerConfig {
  std::string mode = "software";  // software | gpio | free_run
  double fps = 30.0;
  std::string gpio_chip = "/dev/gpiochip0";
  int gpio_line = 17;
  bool realtime = true;  // pace the simulated rig at fps (false: as fast as possible)
};

struct SilhouetteConfig {
  std::string method = "statistical";  // statistical | mog2
  int background_frames = 10;          // empty frames learnt at start-up / relearn
  double threshold_sigma = 3.0;        // foreground when |I - mean| > threshold_sigma * sigma
  double min_sigma = 3.0;              // grey levels; floor on the per-pixel sigma
  double shadow_ratio_low = 0.45;      // darkest shadow: I/mean >= this (with texture kept) is shadow
  double highlight_ratio_max = 1.3;    // brightest highlight: I/mean <= this can be background
  bool shadow_tolerance = true;
  int open_px = 1;                     // morphological opening radius
  int close_px = 0;                    // morphological closing radius (0: none; see the example YAML)
  int roi_margin_px = 40;              // distance transform only in the predicted body's box + margin
  bool operator==(const SilhouetteConfig&) const = default;
};

struct BodyModelConfig {
  std::string file;      // empty: the built-in default adult
  double height_m = 0;   // 0: the model's own height
};

struct TrackerConfig {
  int max_iterations = 20;
  bool sliding_term = true;
  double lost_rms_px = 4.0;     // above this the frame's status is "lost"
  // Silhouette-coverage test (tracker/coverage.h): a fit leaving more than this fraction of the observed
  // foreground unexplained is taken as lost although its RMS is low (a limb folded into the torso); 0 disables.
  double coverage_lost_fraction = 0.05;
  // Reverse (observed-outline-to-model) term of the fits (tracker/reverse_term.h, TrackerOptions::reverse_weight):
  // observed outline that no predicted contour explains (a raised arm the fit left folded) pulls the model. 0: off.
  // Quick-start demo, 3 runs each (daemon/README.md): 0: error vs truth mean 5.9-13.8 / median 2.3-3.3 / p99
  // 42-62 mm (the right arm folded for ~45 sets until a coverage recovery); 1: 2.8 / 1.2 / 24.0 mm, no recovery
  // needed, at 9.4-10.7 instead of 6.1-7.0 ms per set (tracker median).
  double reverse_weight = 1;
  // An LM step that moves the residuals by more than this RMS (px) re-matches the reverse term and re-runs the
  // visibility test even after the 2 updates per frame set (TrackerOptions::visibility_update_displacement_px):
  // matches made far from the solution (a fast limb, a restart) are refreshed while the fit still moves. 0: off.
  // Quick-start demo (daemon/README.md): 0.5 gives error vs truth mean / median / p99 2.1 / 1.1 / 13.9 mm instead
  // of 2.8 / 1.2 / 24.0 at the same tracker median (p99 ~51 instead of ~26 ms per set), 0 dropped.
  double rematch_px = 0.5;
  // Multi-view lost-limb test (tracker/unexplained_hull.h, TrackerOptions::coverage_hull_lost_m3): a fit whose
  // unexplained foreground forms a solid of more than this many litres that every camera sees is flagged like one
  // over coverage_lost_fraction (a single folded arm leaves only 0.02-0.05 of the silhouette unexplained). 0: off.
  double coverage_hull_l = 1.0;
  // Soft limits on the twists of the tracking fits (TrackerOptions::twist_soft_limit_weight, px^2/rad^2): a twist
  // in the outer fifth of its range pays 1/2 w (excess)^2, so a forearm + flat hand does not slide into the
  // half-turn mirrored solution the silhouettes cannot tell apart; with it the twist and limit resets of the tracker
  // (TrackerOptions::twist_reset_interval, limit_reset). 0: all off. Quick-start demo: daemon/README.md.
  double twist_soft_limit = 1000;
  // The initialisation's twist-branch choice (TrackerOptions::init_prefer_small_twist, tracker/initializer.h
  // PreferSmallTwist): each forearm of the chosen start re-fitted from its mirrored twist branch and from twist 0,
  // the branch of the smaller twist kept among equally good fits (+100-150 ms per initialisation).
  bool init_small_twist = true;
  // The model file's per-DOF rest factors (TrackerOptions::rest_prior_model_scales; the default model eases the
  // hands' flexion / deviation and the spine's bending to 0.1 of the rest prior; tracker/BENCHMARKS.md "Session
  // 15", AB1), or false: the same rest prior for every DOF. Sessions recorded before the key existed replay with
  // false.
  bool rest_model_scales = true;
  // On such a frame: re-fit the least supported limb chains / re-initialise (0.05-1.5 s; off the tracking
  // thread with async_recovery, else inline on that frame), or false: only flag it.
  bool coverage_recovery = true;
  // Recovery on a residual jump below the loss (TrackerOptions::rms_jump_recovery_factor): a fit whose RMS exceeds
  // this factor times the running RMS (at least 0.2 px) gets the limb re-fits of a coverage failure, kept when they
  // explain more (a fast arm stretch the prediction misses). 0 (default): off, as measured neutral on the clean CMU
  // runs (tracker/BENCHMARKS.md "Session 9", V2); otherwise at least 1. Inline only: requires async_recovery false
  // (the off-thread worker starts from the flagged pose without the main tracker's running RMS).
  double rms_jump_recovery = 0;
  // Second start on a poor fit (TrackerOptions::second_start_rms_factor): a fit from the constant-velocity prediction
  // that ends above this factor times the running RMS is fitted again from the previous pose, the lower RMS kept.
  // 0: off; otherwise at least 1. Quick-start demo (daemon/README.md): error vs truth mean 2.0 -> 1.9 mm, tracker
  // p99 per set 20.5 -> 34 ms. Sessions recorded before the key existed replay with 0.
  double second_start = 1.1;
  // Roll flip of a nearly straight limb (TrackerOptions::roll_flip_interval, frames): on a fit that ends above 1.1 x
  // the running RMS, an elbow whose bend is within its mirror's limits (|bend| <= 5 deg) has the arm re-fitted from
  // its half-turn flip about the upper arm's bone, and an elbow or knee bent by up to 20 deg from the limb turned by
  // +-45 deg about its bone, the lower RMS kept, at most once per this many sets per limb (tracker/BENCHMARKS.md
  // "Session 20", AG1, AG2). 0: off. Sessions recorded before the key existed replay with 0.
  int roll_flip = 5;
  // Run those recoveries off the tracking thread (daemon/async_recovery.h): the main tracker keeps tracking
  // every set from its own pose while a worker recovers the flagged frame, re-tracks the frames tracked
  // meanwhile and hands its pose over when it explains more. false: inline, stalling the tracker thread.
  bool async_recovery = true;
  // With async_recovery: a real loss (status lost: RMS jump) is re-initialised by the worker as well (true: the
  // sets until its hand-over are published lost at the last good pose, not fitted), or inline on the lost set
  // (false, the default: a 1-2 s stall that the pipeline's tracker backlog bridges, so every set is fitted).
  // Quick-start demo, 2 runs each (daemon/README.md): true 29-32 sets published lost, error mean 6.0-12.5 /
  // median 2.0-3.2 mm (4 runs); false 0 lost, 7.1-7.3 / 2.5-2.8 mm.
  bool async_reinitialise = false;
  // Frame sets kept for that catch-up (one mask per camera each: 6 x 800x600 = 2.9 MB; 90 = 3 s at 30 fps,
  // 260 MB: a re-initialisation in the worker took 1.2 s on an idle machine, 3.7 s on a loaded one); a
  // recovery still running when they are full is abandoned (counted in status.recovery).
  int recovery_buffer = 90;
  // How a track starts (first frame, after a loss or a reset): "silhouettes"
  // (the tracker's automatic initialisation) or "ground_truth" (simulated rig
  // only: start from the simulation's true pose; for measuring the pipeline
  // and the frame-to-frame tracker without the initialisation's cost).
  std::string init = "silhouettes";
};

struct PipelineConfig {
  int queue_depth = 1;          // frame sets per inter-stage queue (1: a stage always takes the newest set)
  int silhouette_threads = 2;   // threads of the silhouette stage (cameras in parallel)
  // Frame sets the tracker stage's input queue holds (at least queue_depth): the sets that arrive while the
  // tracker is busy with a slow frame (the start-up initialisation ~1.2 s, a re-initialisation after a loss)
  // wait and are tracked afterwards at tracking speed (~7 ms each) instead of being dropped. Beyond it (the
  // tracker really cannot keep up) the oldest is dropped and counted. Each set holds its masks only (the
  // grey images are released): 6 x 800x600 = 2.9 MB, 90 sets = 3 s at 30 fps = 260 MB (the initialisation
  // takes 1.2 s on an idle 2-core machine, 2.2 s on a loaded one). Latency of a set includes its wait here
  // (status.stage_ms.tracker_wait, status.backlog.wait_ms).
  int tracker_backlog = 90;
  // Frame sets the silhouette stage's input queue holds (at least queue_depth): absorbs the moments the
  // silhouette stage is slower than the frame period because the cores are busy (a recovery, an
  // initialisation, other processes); these hold the grey images (6 x 800x600 = 2.9 MB per set).
  int silhouette_backlog = 8;
};

struct OutputsConfig {
  bool tcp_enabled = true;
  std::string tcp_bind = "127.0.0.1";
  int tcp_port = 7400;           // 0: an ephemeral port (printed at start)
  int client_queue = 256;        // messages queued per client before dropping
  std::string control_socket;    // empty: $RUNTIME_DIRECTORY/control.sock, $XDG_RUNTIME_DIR/conetrackd.sock or /tmp/conetrackd-UID.sock
  int control_socket_mode = 0660;
  bool pose_tsv = true;
  bool pose_bvh = true;
  std::string pose_directory;    // empty: the recording directory
};

struct RecordingConfig {
  std::string directory;         // empty: $STATE_DIRECTORY/sessions or ./conetrack-sessions
  int chunk_frames = 15;         // frame sets per chunk
  bool fsync = false;            // fdatasync each chunk (slower, survives power loss)
  double min_free_mb = 512;      // stop recording when free space falls below this
  std::string auto_start;        // non-empty: start a recording with this name at start-up
  int queue_depth = 64;          // frame sets buffered for the writer
};

struct DaemonConfig {
  std::string source = "<embedded default>";  // file the configuration came from
  RigConfig rig;
  TriggerConfig trigger;
  SilhouetteConfig silhouette;
  BodyModelConfig body_model;
  TrackerConfig tracker;
  PipelineConfig pipeline;
  OutputsConfig outputs;
  RecordingConfig recording;
  double watchdog_s = 0;  // informational; systemd's WATCHDOG_USEC wins

  // Resolved paths (environment-dependent defaults applied).
  std::string ControlSocketPath() const;
  std::string RecordingDirectory() const;
};

// The embedded default: a simulated six-camera rig with the built-in motion.
DaemonConfig LoadDefaultConfig();
// The embedded default's YAML text (the same keys as the example file).
const char* DefaultConfigYaml();
// Parses and validates YAML text; `source` names it in errors. Throws ConfigError.
DaemonConfig ParseConfig(const std::string& yaml_text, const std::string& source);
// Reads a file and parses it. Throws ConfigError (also for unreadable files).
DaemonConfig LoadConfigFile(const std::string& path);
// The configuration as YAML (round-trips through ParseConfig).
std::string ConfigToYaml(const DaemonConfig& config);

}  // namespace conetrack::daemon
