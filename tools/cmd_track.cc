// conetrack track: track a recorded multi-view video end to end and write a report.
//
//   conetrack track --videos V1 V2 ... --calib C1 [C2 ... | RIG] --background B1 B2 ...
//                   [--frames N] [--masks M1 M2 ...] --report DIR [options]
//
// The library code path is tracker::RunTrackSession (tracker/track_report.h);
// this file parses arguments, loads the calibration (calib::LoadRig), puts the
// rig in the tracker's z-up world, and writes the BVH with the daemon's pose
// file writer (daemon/pose_files.h).
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include "calib/rig_io.h"
#include "command.h"
#include "daemon/pose_files.h"
#include "tracker/pose_table.h"
#include "tracker/track_report.h"

namespace {

using namespace conetrack;

const char* kUsage =
    "usage: conetrack track --videos V1 V2 ... --calib C1 [C2 ... | RIG] --background B1 B2 ...\n"
    "                       [--frames N] [--masks M1 M2 ...] --report DIR [options]\n"
    "\n"
    "Tracks a recorded multi-view video with the calibrated rig and writes a report folder\n"
    "(summary.json, frames.csv, poses.csv, poses.bvh, contact_sheet.png, overlays.avi, body_views.png,\n"
    "subject.body: the fitted model, for --model of a later run of the same subject).\n"
    "\n"
    "  --videos V...        one input per camera, in calibration order: video files, image files or\n"
    "                       printf-style image sequences (frame_%04d.png), as OpenCV's VideoCapture reads them\n"
    "  --calib C...         per-camera calibration files (OpenCV config.xml, one per camera) or one rig file\n"
    "                       (.json, .xml with a Cameras sequence, Pose2Sim .toml); millimetres are converted\n"
    "  --background B...    empty-scene inputs, one per camera (the background model is learnt from them)\n"
    "  --masks M...         silhouette masks (same kinds of input) fed straight to the tracker, instead of\n"
    "                       --background\n"
    "  --frames N           track the first N frames only (default: all)\n"
    "  --report DIR         output folder (created)\n"
    "options:\n"
    "  --world-up AXIS      the calibration's up axis: auto (default), +z, -z, +y, -y, +x, -x; the rig is\n"
    "                       rotated so that up is +z (the body model is z-up)\n"
    "  --model FILE         body model file (default: the built-in adult)\n"
    "  --height M           standing height of the subject (m): scales the model before anything else\n"
    "  --scale-range A B    overall scale searched by the subject fit (default 0.8 1.2)\n"
    "  --bootstrap-frames N frames used for initialisation, static objects and subject fit (default 8)\n"
    "  --start-pose FILE[:FRAME]  start from this pose instead of the automatic initialisation: the row of\n"
    "                       FRAME (default: the first row) of a pose table of the same body model (an earlier\n"
    "                       report's poses.csv, a daemon session's poses.tsv); static objects, subject fit and\n"
    "                       hull shape follow as usual. With that report's subject.body as --model and\n"
    "                       --no-subject-fit --no-hull-shape, a take is re-tracked without any bootstrap search\n"
    "  --no-subject-fit     do not estimate the subject's scale from the first frames\n"
    "  --no-part-fit        estimate the overall scale only (no per-part lengths / radii)\n"
    "  --no-posture-init    use the tracker's initializer only (no posture templates)\n"
    "  --constant-velocity  predict each frame's start pose by constant velocity (default: start at the\n"
    "                       previous pose; on Utrecht 8 instead of 53 losses, see tracker/README.md)\n"
    "  --no-constant-velocity  (the default) start each frame at the previous pose\n"
    "  --robust LOSS        robust loss of the chamfer residuals, one bootstrap with it: huber, cauchy, truncated,\n"
    "                       none (default: --bootstrap-losses huber,cauchy)\n"
    "  --track-robust LOSS  the loss of the per-frame tracking only (the bootstraps keep theirs)\n"
    "  --bootstrap-losses LIST  one whole bootstrap per loss, each scored by the same measure on the raw\n"
    "                       bootstrap masks; the best is kept and its loss tracks the frames (default huber,cauchy)\n"
    "  --bootstrap-frame-variants LIST  also bootstrap each loss on these frame counts (e.g. 8,6), all scored on\n"
    "                       the largest count's frames (default: --bootstrap-frames only)\n"
    "  --bootstrap-threads N  run those bootstraps on N threads (default 0: one per core; same result for any N)\n"
    "  --lost-rms PX        a frame whose RMS after fitting exceeds this is lost (default 6; the tracker's\n"
    "                       synthetic default of 4 px is below what a cone model reaches on 644x486 footage)\n"
    "  --robust-cap PX      scale of the robust loss of the chamfer residuals, bootstrap and tracking\n"
    "                       (TrackerOptions::robust_cap_px; default 8)\n"
    "  --no-static-model    do not model static foreground objects (e.g. a chair)\n"
    "  --prior-weight W     temporal prior of the tracking (not the bootstrap): pull of each joint angle towards\n"
    "                       the previous frame's value (px^2/rad^2; the tracker's default is 100)\n"
    "  --rest-prior W       pull of each joint angle towards the zero pose (TrackerOptions::rest_prior_weight)\n"
    "  --rest-scales uniform|model  that pull the same for every DOF (default here) or scaled by the model's\n"
    "                       per-DOF `rest` factor (TrackerOptions::rest_prior_model_scales; eval's default)\n"
    "  --max-iterations N   LM iterations per frame\n"
    "  --samples-per-ruling N  contour points per ruling (TrackerOptions::samples_per_ruling; default 8)\n"
    "  --static-remove      cut static objects out of the tracker's masks (default: fill them with the\n"
    "                       model's own prediction)\n"
    "  --bootstrap-candidates N  starting poses carried through the whole bootstrap (default 1)\n"
    "  --bootstrap-screen N re-rank the N best posture candidates by their score over all bootstrap frames\n"
    "  --select-parts       the selection's short fit also fits the part groups (one step size)\n"
    "  --select-frames N    bootstrap frames used by the selection (evenly spaced; default all)\n"
    "  --select-scale-steps N  overall scale samples of the selection's short fit (default 5)\n"
    "  --girths LIST        radius multipliers of the posture templates (default 1.5,1.75,2)\n"
    "  --axes-groups LIST   --fit-axes for these groups only (e.g. head,neck; the torso is split only when\n"
    "                       pelvis, abdomen or thorax is listed)\n"
    "  --extend-moves       subject fit: repeat an accepted step while the score keeps falling\n"
    "  --subject-per-side   subject fit: left and right parts apart (l_thigh, r_thigh, ...; --axes-groups\n"
    "                       then names the sides' groups)\n"
    "  --axis-change F      subject fit: a, b scales within 1 +- F (default 0.35)\n"
    "  --fit-axes / --no-fit-axes  subject fit: pelvis, abdomen, thorax apart and the half-axes a, b of head,\n"
    "                       neck, trunk and thighs separately\n"
    "  --bootstrap-select N choose the start among the N best posture candidates by a short bootstrap each\n"
    "                       (static objects, overall scale) scored on the raw masks (0/1: off)\n"
    "  --hull-shape / --no-hull-shape  after the subject fit, the half-axes a, b of --hull-parts measured on\n"
    "                       the visual hull of the person masks (tracker/hull_shape.h), pose re-fitted (default on)\n"
    "  --hull-parts LIST    parts of --hull-shape (default head,neck,thorax)\n"
    "  --hull-before-fit    --hull-shape before the subject fit (overall scale, part descent) instead of after\n"
    "  --hull-frames N      bootstrap frames whose hulls are used (evenly spaced; default 1: frame 0)\n"
    "  --hull-iterations N  estimate / re-fit rounds (default 3)\n"
    "  --hull-method M      tangents (default: ellipse fitted to the hull section's tangents from each camera)\n"
    "                       or spread (quantile of the section's spread)\n"
    "  --hull-quantile Q    quantile of the section spread (method spread; default 0.9)\n"
    "  --hull-voxel M       voxel edge in rig units (default 0.01)\n"
    "  --hull-max-change F  a, b scales within 1 +- F per round (default 0.5)\n"
    "  --posture-hull-weight W  posture candidates: score += W * (fraction of hull voxels no cone explains +\n"
    "                       fraction of model volume outside the hull) / 2 (3-D plausibility; default 0: off)\n"
    "  --posture-hull-step M  voxel edge of that hull (rig units, default 0.02)\n"
    "  --posture-headings N headings tried per posture template (default 12)\n"
    "  --posture-keep N     posture-template candidates refined further and ranked (default 3)\n"
    "  --bootstrap-coverage the tracker's coverage test also in the bootstrap's candidate fits (slow)\n"
    "  --no-coarse-to-fine  no torso-first refit of frames with a large start residual\n"
    "  --reverse-weight W   weight of the reverse (observed-outline-to-model) term of the tracking solves\n"
    "                       (TrackerOptions::reverse_weight; default 0: off)\n"
    "  --track-reverse-weight W  the same for the per-frame tracking only (the bootstrap keeps --reverse-weight)\n"
    "  --c2f-relative F     coarse-to-fine fallback skipped when the fit ends below F x the running RMS (0: off,\n"
    "                       the default)\n"
    "  --rematch-px P       LM: also update the visibility / reverse matches after any step whose predicted RMS\n"
    "                       effect on the residuals exceeds P px (visibility_update_displacement_px; default 0)\n"
    "  --twist-soft-limit W soft limits on the twists of the tracking solves, with the twist reset (TrackerOptions::\n"
    "                       twist_soft_limit_weight, px^2/rad^2; default 0 here: off; the library's 1000)\n"
    "  --jump-reject MM     keep the previous pose when the fit moves a joint centre by more than MM (rig units\n"
    "                       x 1000) while lowering the RMS by less than --jump-gain PX (default 0.5); 0: off\n"
    "  --background-frames N  use at most N background frames (default: all)\n"
    "  --contact-every N    contact sheet: every Nth frame (default 25)\n"
    "  --video-frames N     overlays.avi: first N frames only (default: all; 0 disables the video)\n"
    "  --quiet              no progress line\n";

bool IsOption(const char* a) { return std::strncmp(a, "--", 2) == 0; }

// The numbers of a comma-separated list ("1.5,2"), each > 0 (and an integer up to 10^6 when `integers`). Empty when an
// item is not (*bad = that item) or the list is empty (*bad empty).
std::vector<double> PositiveList(const std::string& text, bool integers, std::string* bad) {
  std::vector<double> out;
  std::stringstream ss(text);
  for (std::string item; std::getline(ss, item, ',');) {
    char* end = nullptr;
    const double v = std::strtod(item.c_str(), &end);
    if (item.empty() || *end || !(v > 0) || (integers && (v != std::floor(v) || v > 1e6))) {
      *bad = item;
      return {};
    }
    out.push_back(v);
  }
  return out;
}

int Fail(const std::string& msg) {
  std::fprintf(stderr, "conetrack track: %s\n(run `conetrack track --help` for the usage)\n", msg.c_str());
  return 2;
}

int RunTrack(int argc, char** argv) {
  std::vector<std::string> videos, calibs, backgrounds, masks;
  std::string report, world_up = "auto", model_file, start_pose_spec;
  int frames = 0, bg_frames = 0, contact_every = 25, video_frames = -1;
  bool subject_fit = true, static_model = true, quiet = false, part_fit = true, posture_init = true;
  const tracker::TrackSessionOptions defaults = tracker::TrackSessionDefaults();
  double height = 0, scale_min = 0.8, scale_max = 1.2, lost_rms = defaults.tracker.lost_rms_px;
  double robust_cap = defaults.tracker.robust_cap_px;
  int bootstrap = 8, bootstrap_candidates = defaults.bootstrap_candidates, posture_keep = defaults.posture.keep_best,
      posture_headings = defaults.posture.headings, bootstrap_screen = defaults.bootstrap_screen,
      bootstrap_select = defaults.bootstrap_select;
  bool fit_axes = defaults.subject_fit.fit_axes, select_parts = defaults.select_parts,
       extend_moves = defaults.subject_fit.extend_moves, per_side = defaults.subject_fit.per_side;
  double axis_change = defaults.subject_fit.max_axis_change;
  std::vector<std::string> axes_groups = defaults.subject_fit.axes_groups;
  std::vector<double> girths = defaults.posture.girths;
  int select_frames = defaults.select_frames, select_scale_steps = defaults.select_scale_steps;
  bool constant_velocity = defaults.tracker.constant_velocity, coarse_to_fine = true,
       bootstrap_coverage = defaults.bootstrap_coverage, static_fill = defaults.static_fill;
  double prior_weight = defaults.temporal_prior_weight, rest_prior = -1, jump_reject = defaults.jump_reject_mm,
         jump_gain = defaults.jump_min_gain_px;
  int max_iterations = -1;
  int samples_per_ruling = -1;
  double posture_hull_weight = defaults.posture.hull_weight, posture_hull_step = defaults.posture.hull_step;
  bool hull_shape = defaults.hull_shape, hull_before = defaults.hull_shape_before_fit;
  tracker::HullShapeOptions hull_options = defaults.hull_shape_options;
  int hull_frames = defaults.hull_shape_frames, hull_iterations = defaults.hull_shape_iterations;
  double reverse_weight = defaults.tracker.reverse_weight;
  double track_reverse_weight = defaults.tracking_reverse_weight;
  double rematch_px = defaults.tracker.visibility_update_displacement_px;
  double c2f_relative = defaults.tracker.coarse_to_fine_relative;
  double twist_soft_limit = defaults.tracker.twist_soft_limit_weight;
  bool rest_model_scales = defaults.tracker.rest_prior_model_scales;
  tracker::RobustLoss robust = tracker::TrackerOptions{}.robust_loss;
  std::optional<tracker::RobustLoss> track_robust = defaults.tracking_robust_loss;
  std::vector<tracker::RobustLoss> bootstrap_losses = defaults.bootstrap_losses;
  bool robust_given = false, bootstrap_losses_given = false;
  int bootstrap_threads = defaults.bootstrap_threads;
  std::vector<int> frame_variants = defaults.bootstrap_frame_variants;
  auto real = [&](int& i, const char* name, double* out) -> bool {
    if (i + 1 >= argc) return false;
    char* end = nullptr;
    const double v = std::strtod(argv[++i], &end);
    if (*end || !(v > 0)) {
      std::fprintf(stderr, "conetrack track: %s expects a positive number, got '%s'\n", name, argv[i]);
      return false;
    }
    *out = v;
    return true;
  };
  auto real0 = [&](int& i, const char* name, double* out) -> bool {  // >= 0
    if (i + 1 >= argc) return false;
    char* end = nullptr;
    const double v = std::strtod(argv[++i], &end);
    if (*end || !(v >= 0)) {
      std::fprintf(stderr, "conetrack track: %s expects a number >= 0, got '%s'\n", name, argv[i]);
      return false;
    }
    *out = v;
    return true;
  };
  auto list = [&](int& i, std::vector<std::string>* out) {
    while (i + 1 < argc && !IsOption(argv[i + 1])) out->push_back(argv[++i]);
  };
  auto integer = [&](int& i, const char* name, int* out) -> bool {
    if (i + 1 >= argc) return false;
    char* end = nullptr;
    const long v = std::strtol(argv[++i], &end, 10);
    if (*end || v < 0) {
      std::fprintf(stderr, "conetrack track: %s expects a non-negative integer, got '%s'\n", name, argv[i]);
      return false;
    }
    *out = static_cast<int>(v);
    return true;
  };
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::fputs(kUsage, stdout);
      return 0;
    } else if (a == "--videos") list(i, &videos);
    else if (a == "--calib") list(i, &calibs);
    else if (a == "--background") list(i, &backgrounds);
    else if (a == "--masks") list(i, &masks);
    else if (a == "--report" && i + 1 < argc) report = argv[++i];
    else if (a == "--world-up" && i + 1 < argc) world_up = argv[++i];
    else if (a == "--model" && i + 1 < argc) model_file = argv[++i];
    else if (a == "--start-pose" && i + 1 < argc) start_pose_spec = argv[++i];
    else if (a == "--frames") { if (!integer(i, "--frames", &frames)) return 2; }
    else if (a == "--background-frames") { if (!integer(i, "--background-frames", &bg_frames)) return 2; }
    else if (a == "--contact-every") { if (!integer(i, "--contact-every", &contact_every)) return 2; }
    else if (a == "--video-frames") { if (!integer(i, "--video-frames", &video_frames)) return 2; }
    else if (a == "--no-subject-fit") subject_fit = false;
    else if (a == "--no-part-fit") part_fit = false;
    else if (a == "--no-posture-init") posture_init = false;
    else if (a == "--no-constant-velocity") constant_velocity = false;
    else if (a == "--constant-velocity") constant_velocity = true;
    else if (a == "--height") { if (!real(i, "--height", &height)) return 2; }
    else if (a == "--lost-rms") { if (!real(i, "--lost-rms", &lost_rms)) return 2; }
    else if (a == "--robust-cap") { if (!real(i, "--robust-cap", &robust_cap)) return 2; }
    else if ((a == "--robust" || a == "--track-robust" || a == "--bootstrap-losses") && i + 1 < argc) {
      const std::string list = argv[++i];
      std::vector<tracker::RobustLoss> losses;
      std::stringstream ss(list);
      std::string l;
      while (std::getline(ss, l, ',')) {
        using tracker::RobustLoss;
        const size_t before = losses.size();
        for (RobustLoss x : {RobustLoss::kHuber, RobustLoss::kCauchy, RobustLoss::kTruncated, RobustLoss::kNone})
          if (l == tracker::RobustLossName(x)) losses.push_back(x);
        if (losses.size() == before) return Fail(a + ": expected huber, cauchy, truncated or none, got '" + l + "'");
      }
      if (losses.empty() || (a != "--bootstrap-losses" && losses.size() != 1))
        return Fail(a + ": expected " + (a == "--bootstrap-losses" ? "a comma-separated list of losses" : "one loss") +
                    ", got '" + list + "'");
      if (a == "--robust") robust = losses[0], robust_given = true;
      else if (a == "--track-robust") track_robust = losses[0];
      else bootstrap_losses = losses, bootstrap_losses_given = true;
    }
    else if (a == "--scale-range") {
      if (!real(i, "--scale-range", &scale_min) || !real(i, "--scale-range", &scale_max)) return 2;
      if (scale_max < scale_min) return Fail("--scale-range A B needs A <= B");
    }
    else if (a == "--bootstrap-frames") { if (!integer(i, "--bootstrap-frames", &bootstrap)) return 2; }
    else if (a == "--no-static-model") static_model = false;
    else if (a == "--prior-weight") { if (!real(i, "--prior-weight", &prior_weight)) return 2; }
    else if (a == "--rest-prior") { if (!real(i, "--rest-prior", &rest_prior)) return 2; }
    else if (a == "--rest-scales") {
      if (i + 1 >= argc) return Fail("--rest-scales needs uniform or model");
      if (!tracker::ParseRestScales(argv[++i], &rest_model_scales))
        return Fail(std::string("--rest-scales takes uniform or model, got '") + argv[i] + "'");
    }
    else if (a == "--max-iterations") { if (!integer(i, "--max-iterations", &max_iterations)) return 2; }
    else if (a == "--samples-per-ruling") {
      if (!integer(i, "--samples-per-ruling", &samples_per_ruling)) return 2;
      if (samples_per_ruling < 1 || samples_per_ruling > 64)
        return Fail("--samples-per-ruling expects an integer in [1, 64], got " + std::to_string(samples_per_ruling));
    }
    else if (a == "--no-coarse-to-fine") coarse_to_fine = false;
    else if (a == "--bootstrap-coverage") bootstrap_coverage = true;
    else if (a == "--static-remove") static_fill = false;
    else if (a == "--fit-axes") fit_axes = true;
    else if (a == "--extend-moves") extend_moves = true;
    else if (a == "--subject-per-side") per_side = true;
    else if (a == "--girths" || a == "--bootstrap-frame-variants") {
      const bool counts = a == "--bootstrap-frame-variants";
      if (i + 1 >= argc)
        return Fail(a + " needs a comma-separated list of " + (counts ? "frame counts" : "radius multipliers"));
      std::string bad;
      const std::vector<double> values = PositiveList(argv[++i], counts, &bad);
      if (values.empty())
        return Fail(a + ": " + (bad.empty() ? std::string("empty list")
                                            : "'" + bad + "' is not " + (counts ? "an integer in [1, 1000000]" : "a positive number")));
      if (counts) {
        frame_variants.clear();
        for (double v : values) frame_variants.push_back(static_cast<int>(v));
      } else {
        girths = values;
      }
    }
    else if (a == "--axes-groups") {
      if (i + 1 >= argc) return Fail("--axes-groups needs a comma-separated list of part groups");
      axes_groups.clear();
      std::stringstream ss(argv[++i]);
      for (std::string g; std::getline(ss, g, ',');)
        if (!g.empty()) axes_groups.push_back(g);
      fit_axes = true;
    }
    else if (a == "--posture-hull-weight") { if (!real0(i, "--posture-hull-weight", &posture_hull_weight)) return 2; }
    else if (a == "--posture-hull-step") { if (!real(i, "--posture-hull-step", &posture_hull_step)) return 2; }
    else if (a == "--hull-shape") hull_shape = true;
    else if (a == "--no-hull-shape") hull_shape = false;
    else if (a == "--hull-before-fit") hull_before = hull_shape = true;
    else if (a == "--hull-parts") {
      if (i + 1 >= argc) return Fail("--hull-parts needs a comma-separated list of part names");
      hull_options.parts.clear();
      std::stringstream ss(argv[++i]);
      for (std::string g; std::getline(ss, g, ',');)
        if (!g.empty()) hull_options.parts.push_back(g);
      hull_shape = true;
    }
    else if (a == "--hull-frames") { if (!integer(i, "--hull-frames", &hull_frames)) return 2; }
    else if (a == "--hull-iterations") { if (!integer(i, "--hull-iterations", &hull_iterations)) return 2; }
    else if (a == "--hull-method" && i + 1 < argc) {
      const std::string m = argv[++i];
      if (m == "tangents") hull_options.method = tracker::HullShapeOptions::kSilhouetteTangents;
      else if (m == "spread") hull_options.method = tracker::HullShapeOptions::kSpread;
      else return Fail("--hull-method: expected tangents or spread, got '" + m + "'");
      hull_shape = true;
    }
    else if (a == "--hull-quantile") { if (!real(i, "--hull-quantile", &hull_options.quantile)) return 2; }
    else if (a == "--hull-voxel") { if (!real(i, "--hull-voxel", &hull_options.voxel_m)) return 2; }
    else if (a == "--hull-max-change") { if (!real(i, "--hull-max-change", &hull_options.max_change)) return 2; }
    else if (a == "--axis-change") { if (!real(i, "--axis-change", &axis_change)) return 2; }
    else if (a == "--no-fit-axes") fit_axes = false;
    else if (a == "--select-parts") select_parts = true;
    else if (a == "--select-frames") { if (!integer(i, "--select-frames", &select_frames)) return 2; }
    else if (a == "--select-scale-steps") { if (!integer(i, "--select-scale-steps", &select_scale_steps)) return 2; }
    else if (a == "--bootstrap-select") { if (!integer(i, "--bootstrap-select", &bootstrap_select)) return 2; }
    else if (a == "--bootstrap-screen") { if (!integer(i, "--bootstrap-screen", &bootstrap_screen)) return 2; }
    else if (a == "--posture-headings") { if (!integer(i, "--posture-headings", &posture_headings)) return 2; }
    else if (a == "--posture-keep") { if (!integer(i, "--posture-keep", &posture_keep)) return 2; }
    else if (a == "--bootstrap-threads") { if (!integer(i, "--bootstrap-threads", &bootstrap_threads)) return 2; }
    else if (a == "--bootstrap-candidates") { if (!integer(i, "--bootstrap-candidates", &bootstrap_candidates)) return 2; }
    else if (a == "--jump-reject") { if (!real0(i, "--jump-reject", &jump_reject)) return 2; }
    else if (a == "--reverse-weight") { if (!real0(i, "--reverse-weight", &reverse_weight)) return 2; }
    else if (a == "--rematch-px") { if (!real0(i, "--rematch-px", &rematch_px)) return 2; }
    else if (a == "--c2f-relative") { if (!real0(i, "--c2f-relative", &c2f_relative)) return 2; }
    else if (a == "--twist-soft-limit") { if (!real0(i, "--twist-soft-limit", &twist_soft_limit)) return 2; }
    else if (a == "--track-reverse-weight") {
      if (!real0(i, "--track-reverse-weight", &track_reverse_weight)) return 2;
    }
    else if (a == "--jump-gain") { if (!real0(i, "--jump-gain", &jump_gain)) return 2; }
    else if (a == "--quiet") quiet = true;
    else return Fail("unknown or incomplete argument '" + a + "'");
  }
  if (videos.empty()) return Fail("--videos: give one input per camera");
  if (calibs.empty()) return Fail("--calib: give the per-camera calibration files or one rig file");
  if (report.empty()) return Fail("--report DIR is required");
  if (masks.empty() && backgrounds.empty()) return Fail("give --background B1 ... (empty scene) or --masks M1 ...");
  if (!masks.empty() && !backgrounds.empty()) return Fail("give either --background or --masks, not both");
  if (!masks.empty() && masks.size() != videos.size())
    return Fail(std::to_string(masks.size()) + " --masks for " + std::to_string(videos.size()) + " --videos");
  if (!backgrounds.empty() && backgrounds.size() != videos.size())
    return Fail(std::to_string(backgrounds.size()) + " --background inputs for " + std::to_string(videos.size()) +
                " --videos: one per camera");

  tracker::TrackSessionOptions o = defaults;
  try {
    calib::Rig rig = calibs.size() == 1 ? calib::LoadRig(calibs[0]) : calib::LoadRig(calibs);
    if (rig.cameras.size() != videos.size())
      return Fail("the calibration has " + std::to_string(rig.cameras.size()) + " cameras but " +
                  std::to_string(videos.size()) + " --videos were given");
    const std::string up = world_up == "auto" ? tracker::DetectWorldUp(rig) : world_up;
    if (!quiet) std::fprintf(stderr, "world up axis of the calibration: %s%s\n", up.c_str(),
                             world_up == "auto" ? " (detected from the camera positions; --world-up to force)" : "");
    o.rig = tracker::RigInZUpWorld(rig, tracker::ZUpFromWorld(up));
    if (!model_file.empty()) o.model = tracker::BodyModel::Load(model_file);
    if (height > 0) o.model = o.model.Scaled(height);
    if (!start_pose_spec.empty()) {
      int frame = -1;
      const std::string path = tracker::SplitPoseSpec(start_pose_spec, &frame);
      o.start_pose = tracker::ReadPoseFromTable(path, frame, o.model);
      o.start_pose_source = start_pose_spec;
    }
  } catch (const std::exception& e) {
    return Fail(e.what());
  }
  o.videos = videos;
  o.backgrounds = backgrounds;
  o.masks = masks;
  o.max_frames = frames;
  o.max_background_frames = bg_frames;
  o.contact_sheet_every = std::max(1, contact_every);
  o.write_video = video_frames != 0;
  o.video_max_frames = video_frames < 0 ? 0 : video_frames;
  o.estimate_subject = subject_fit;
  o.estimate_parts = part_fit;
  o.tracker.lost_rms_px = lost_rms;
  o.tracker.robust_cap_px = robust_cap;
  o.tracker.robust_loss = robust;
  o.tracking_robust_loss = track_robust;
  // An explicit --robust is the loss of the whole session (one bootstrap) unless --bootstrap-losses is given too.
  o.bootstrap_losses = bootstrap_losses;
  if (robust_given && !bootstrap_losses_given) o.bootstrap_losses = {robust};
  o.bootstrap_threads = bootstrap_threads;
  o.bootstrap_frame_variants = frame_variants;
  o.tracker.constant_velocity = constant_velocity;
  o.tracker.reverse_weight = reverse_weight;
  o.tracker.visibility_update_displacement_px = rematch_px;
  o.tracker.coarse_to_fine_relative = c2f_relative;
  o.tracker.twist_soft_limit_weight = twist_soft_limit;
  o.tracker.rest_prior_model_scales = rest_model_scales;
  o.tracking_reverse_weight = track_reverse_weight;
  if (prior_weight > 0) o.temporal_prior_weight = prior_weight;
  if (rest_prior > 0) o.tracker.rest_prior_weight = rest_prior;
  if (max_iterations > 0) o.tracker.max_iterations = max_iterations;
  if (samples_per_ruling > 0) o.tracker.samples_per_ruling = samples_per_ruling;
  if (!coarse_to_fine) o.tracker.coarse_to_fine_rms_px = 0;
  o.jump_reject_mm = jump_reject;
  o.bootstrap_coverage = bootstrap_coverage;
  o.static_fill = static_fill;
  o.bootstrap_candidates = std::max(1, bootstrap_candidates);
  o.posture.keep_best = std::max(1, posture_keep);
  o.posture.headings = std::max(1, posture_headings);
  o.bootstrap_screen = bootstrap_screen;
  o.bootstrap_select = bootstrap_select;
  o.subject_fit.fit_axes = fit_axes;
  o.subject_fit.extend_moves = extend_moves;
  o.subject_fit.per_side = per_side;
  o.posture.girths = girths;
  o.subject_fit.axes_groups = axes_groups;
  o.subject_fit.split_torso = false;
  for (const std::string& g : axes_groups)
    if (g == "pelvis" || g == "abdomen" || g == "thorax") o.subject_fit.split_torso = true;
  o.subject_fit.max_axis_change = axis_change;
  o.select_parts = select_parts;
  o.posture.hull_weight = posture_hull_weight;
  o.posture.hull_step = posture_hull_step;
  o.hull_shape = hull_shape;
  o.hull_shape_before_fit = hull_before;
  o.hull_shape_options = hull_options;
  o.hull_shape_frames = std::max(1, hull_frames);
  o.hull_shape_iterations = std::max(1, hull_iterations);
  {
    std::string error;
    if (hull_shape && !hull_options.IsValid(&error)) return Fail(error);
    for (const std::string& p : hull_options.parts)
      if (hull_shape && o.model.PartIndex(p) < 0) return Fail("--hull-parts: the model has no part '" + p + "'");
  }
  o.select_frames = select_frames;
  o.select_scale_steps = std::max(1, select_scale_steps);
  o.jump_min_gain_px = jump_gain;
  o.posture_init = posture_init;
  o.bootstrap_frames = std::max(1, bootstrap);
  o.subject_fit.min_scale = scale_min;
  o.subject_fit.max_scale = scale_max;
  o.static_object_model = static_model;
  o.report_dir = report;
  if (!quiet)
    o.progress = [](const std::string& line, bool final) {
      if (final) std::fprintf(stderr, "\r%-100s\n", line.c_str());
      else std::fprintf(stderr, "\r%-100s", line.c_str());
      std::fflush(stderr);
    };

  tracker::TrackSessionResult r;
  try {
    r = tracker::RunTrackSession(o);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "\nconetrack track: %s\n", e.what());
    return 1;
  }

  // BVH through the daemon's pose-file writer (same file format as live sessions).
  if (!r.frames.empty() && r.frames.front().tracked) {
    daemon::SkeletonInfo s;
    for (const auto& p : r.model.parts()) {
      s.part_names.push_back(p.name);
      s.parents.push_back(p.parent);
      s.joint_in_parent_m.push_back(p.parent < 0 ? Eigen::Vector3d::Zero() : p.joint_in_parent);
      s.end_in_part_m.push_back(p.cone.part_from_cone * Eigen::Vector3d(0, 0, p.cone.z2));
    }
    s.param_names = r.model.ParamNames();
    std::vector<std::vector<double>> rows;
    tracker::KinematicsData fk(r.model);
    for (const auto& f : r.frames) {
      tracker::ForwardKinematics(r.model, f.pose, &fk);
      daemon::PoseSample sample;
      sample.frame = f.frame;
      for (const auto& x : fk.world_from_part) {
        daemon::PartPose pp;
        pp.rotation = Eigen::Quaterniond(x.linear());
        pp.translation_m = x.translation();
        sample.parts.push_back(pp);
      }
      rows.push_back(daemon::BvhRow(s, sample));
    }
    std::string error;
    if (daemon::WriteBvh(report + "/poses.bvh", s, r.fps, rows, &error)) r.files.push_back(report + "/poses.bvh");
    else std::fprintf(stderr, "conetrack track: %s\n", error.c_str());
  }

  const auto& m = r.summary;
  std::printf("frames %d  lost %d  median rms %.2f px  max rms %.2f px  median IoU %.3f  p99 joint step %.1f mm  "
              "%.1f ms/frame (silhouettes %.1f, tracker %.1f)\n",
              m.frames, m.lost_frames, m.median_rms_px, m.max_rms_px, m.median_iou, m.p99_joint_step_mm,
              m.ms_per_frame, m.ms_silhouette, m.ms_track);
  for (size_t c = 0; c < m.median_iou_per_camera.size(); ++c)
    std::printf("  %s: median IoU %.3f\n", r.camera_names[c].c_str(), m.median_iou_per_camera[c]);
  if (!m.notes.empty()) std::printf("notes: %s\n", m.notes.c_str());
  std::printf("report written to %s:\n", report.c_str());
  for (const auto& f : r.files) std::printf("  %s\n", f.c_str());
  return 0;
}

}  // namespace

CONETRACK_COMMAND("track", "track a recorded multi-view video (videos + calibration + background) and write a report",
                  RunTrack);
