// conetrack eval: synthesise a motion on the synthetic rig, track it from
// automatic initialisation, compare with the ground truth, write a report.
//
//   conetrack eval [--motion FILE.bvh|builtin] [--frames N] [--fps 30] [--cameras 6]
//                  [--no-sliding] [--shape-mismatch 0.1] [--noise SPEC] [--report DIR] ...
//
// The library code path is tracker::RunEvaluation (tracker/evaluation.h); this
// file parses and checks the arguments and prints the summary.
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <sstream>
#include <string>
#include <unistd.h>
#include <vector>

#include <opencv2/core/utility.hpp>

#include "command.h"
#include "tracker/evaluation.h"

namespace {

using namespace conetrack;

const char* kUsage =
    "usage: conetrack eval [--motion FILE.bvh|builtin] [--frames N] [--fps 30] [--cameras 6]\n"
    "                      [--no-sliding] [--compare-sliding] [--shape-mismatch M] [--noise SPEC]\n"
    "                      [--calib-error SPEC] [--report DIR] [options]\n"
    "\n"
    "Renders the motion with the synthetic ring rig (800x600 cameras, 5 m radius), tracks it with\n"
    "tracker::Tracker from automatic initialisation, compares every frame with the ground truth and\n"
    "writes DIR/summary.json, DIR/per_frame.csv, DIR/joint_angles.csv (every joint DOF, true and estimated),\n"
    "fig5_errors.png, fig6_elbows.png, fig7_shoulders.png, fig13_sliding.png and overlay_NNNN.png.\n"
    "\n"
    "  --motion M           a BVH file (CMU or Hips/Chest/LeftShoulder/... naming, or --map) or 'builtin'\n"
    "                       (default: builtin, the demo motion; needs nothing outside the repository)\n"
    "  --map FILE           BVH joint mapping file (conetrack-bvh-map 1; see tracker/retarget.h)\n"
    "  --keep-bvh-roll      keep the BVH's roll of the round clavicles in the truth (invisible in every view;\n"
    "                       the truth before 2026-12-23); default: left to the shoulders (retarget.h, step 5)\n"
    "  --keep-wrist-roll    keep the CMU wrist roll (pronation) in the hand twist of the truth (the truth of\n"
    "                       sessions 1-8); default: it is the forearm twist (retarget.h, step 6)\n"
    "  --keep-foot-roll     keep the CMU feet's roll (inherited from the legs' splayed rest pose) in the truth (the\n"
    "                       truth of sessions 1-8); default: the feet take the swing only (retarget.h, step 7)\n"
    "  --clamped-truth      clamp each truth angle into its limits on its own (the truth of sessions 1-15);\n"
    "                       default: a fit outside the limits is re-solved inside them (retarget.h, step 8)\n"
    "  --bvh-scale S        metres per BVH unit (default: detected from the subject's leg length)\n"
    "  --frames N           frames to track (default: builtin: one 21 s cycle; BVH: the whole clip)\n"
    "  --start N            skip the first N frames of the (resampled) motion (default 0)\n"
    "  --fps F              rig frame rate; BVH clips are resampled to it (default 30)\n"
    "  --cameras N          cameras in the ring (default 6)\n"
    "  --no-sliding         leave out the sliding term B of the Jacobian (ablation)\n"
    "  --compare-sliding    track twice, with and without B, and report both (Fig. 13)\n"
    "  --shape-mismatch M   render a body whose part lengths and radii differ from the tracking model's\n"
    "                       by factors in [1-M, 1+M] (e.g. 0.1; default 0), drawn per part\n"
    "  --subject-fit N      calibrate the tracking model on the first N frames first (overall scale, then the\n"
    "                       lengths and radii of the symmetric part groups; tracker/subject_fit.h), then track\n"
    "                       with it (default 0: the model as given)\n"
    "  --subject-per-side   with --subject-fit: left and right parts calibrated apart (for an asymmetric body)\n"
    "  --symmetric-mismatch the same factors for both sides of each left / right pair (another subject's\n"
    "                       proportions instead of an asymmetric body)\n"
    "  --noise SPEC         silhouette noise: 'none', 'default' (= jitter=1,holes=3,blobs=2) or a list\n"
    "                       jitter=PX,wavelength=PX,holes=N,hole-radius=PX,blobs=N,blob-radius=PX\n"
    "  --calib-error SPEC   calibration error of the tracker's rig: 'none', 'default' (= rot=0.1,trans=3,\n"
    "                       focal=0.2) or a list rot=DEG,trans=MM,focal=PERCENT (standard deviations)\n"
    "  --coverage F         tracker: lost-track threshold on the unexplained silhouette fraction\n"
    "                       (TrackerOptions::coverage_lost_fraction, default 0.05; 0: test off)\n"
    "  --no-coverage-recovery  only flag coverage failures, do not re-fit the chains\n"
    "  --coverage-dilate PX observed foreground within PX of the prediction counts as explained (default 2)\n"
    "  --coverage-hull-l L  also flag a fit whose unexplained foreground forms a solid of more than L litres seen\n"
    "                       by every camera (TrackerOptions::coverage_hull_lost_m3; default 1; 0: off), measured when the\n"
    "                       unexplained fraction exceeds --coverage-hull-min F (default 0.02)\n"
    "  --rest W / --prior W / --ftol T  tracker rest prior weight, prior to the start pose, LM function tolerance\n"
    "                       (initialisation, recovery; default 3e-3)\n"
    "  --rest-observed S    rest prior scaled by S / (S + J^T J diagonal) per DOF (0: uniform)\n"
    "  --rest-scales model|uniform  rest prior of each DOF scaled by the model's `rest` factor (default: model)\n"
    "                       or the same for every DOF (TrackerOptions::rest_prior_model_scales)\n"
    "  --twist-soft-limit W soft limits on the twists of the tracking solves: 1/2 W e^2 (px^2/rad^2) in the\n"
    "                       outer --twist-soft-margin F (default 0.2) of each twist's range (TrackerOptions::\n"
    "                       twist_soft_limit_weight; default 1000; 0: off)\n"
    "  --twist-soft-init none|final|all  ... not in the initialisation (none, default), also in its fits of\n"
    "                       all 54 parameters (final), or in every initialisation fit (all)\n"
    "  --twist-reset N      with the soft limits: a twist ending a frame in its soft zone is re-fitted from 0 (with\n"
    "                       the parts it carries), at most once per N frames per DOF (twist_reset_interval;\n"
    "                       default 15; 0: off); a swing DOF ending at a hard limit > 30 deg from 0 likewise,\n"
    "                       with its part (limit_reset; --no-limit-reset: off)\n"
    "  --roll-flip N        a nearly straight limb (elbow / knee bend whose mirror is inside the limits) is\n"
    "                       re-fitted from its half-turn flip about its bone, and one bent by up to 20 deg from\n"
    "                       itself turned by +-D deg about it (--roll-partial D; default 45; 0: off), each kept\n"
    "                       on a lower RMS, at most once per N frames per limb (TrackerOptions::\n"
    "                       roll_flip_interval; default 5; 0: all off), on a fit ending above F times max(running\n"
    "                       RMS, --jump-recovery-floor) (--roll-flip-rms F; default 1.1; 0: on every such fit)\n"
    "  --jump-recovery F    re-fit the limb chains, then the body, when the fit ends above F times max(running\n"
    "                       RMS, --jump-recovery-floor PX (default 0.2)); kept on a lower disagreement and RMS\n"
    "                       (TrackerOptions::rms_jump_recovery_factor; default 0: off; tried: 2.5)\n"
    "  --second-start F     with the constant-velocity prediction: a fit ending above F times max(running RMS,\n"
    "                       --jump-recovery-floor) is fitted again from the previous solution, the lower RMS\n"
    "                       kept (TrackerOptions::second_start_rms_factor; default 1.1; 0: off)\n"
    "  --reverse-weight W   weight of the reverse (observed-outline-to-model) term of the tracking solves\n"
    "                       (TrackerOptions::reverse_weight; default 1; 0: off); --reverse-cap PX its outlier cap;\n"
    "                       --reverse-step N: one observed outline sample per N px (reverse_sample_step_px; 3)\n"
    "  --extrapolate A      LM: after a step with gain ratio > 1, try the parabola's minimiser along it, up to\n"
    "                       A times the step (TrackerOptions::lm_extrapolation_max; default 2; <= 1: off)\n"
    "  --extrapolate-extra-deg D  ... adding at most D deg (or D/57.3 m) to any parameter (default 1)\n"
    "  --rematch-px P       LM: also update the visibility / reverse matches after any step whose predicted RMS\n"
    "                       effect on the residuals exceeds P px (visibility_update_displacement_px; default\n"
    "                       0.5; 0: off)\n"
    "  --visibility-updates N  LM: re-run the visibility test (and the reverse matches) after at most N accepted\n"
    "                       steps per solve, beyond --rematch-px (TrackerOptions::max_visibility_updates; default 2;\n"
    "                       -1: after every one)\n"
    "  --stop-px P          LM: stop when a step's predicted RMS effect on the residuals is below P px and no\n"
    "                       joint moved more than --stop-joint-deg (default 0.115) (replaces --ftol; 0: off)\n"
    "  --min-lambda L       LM damping floor (TrackerOptions::lm_min_lambda; initialisation and tracking)\n"
    "  --track-min-lambda L LM damping floor of the tracking frames only (lm_tracking_min_lambda)\n"
    "  --track-ftol T       LM function tolerance of the tracking frames only (lm_tracking_function_tolerance;\n"
    "                       default 5e-3; 0: --ftol's). The tracker before 2026-12-23: --reverse-weight 0\n"
    "                       --rematch-px 0 --extrapolate 0 --track-ftol 0 --coverage-hull-l 0; before session 8\n"
    "                       also --twist-soft-limit 0\n"
    "  --no-constant-velocity  start each frame from the previous solution without the velocity prediction\n"
    "  --acceleration W     add W x the change of velocity to the prediction (1: constant acceleration; 0)\n"
    "  --model FILE         body model file (conetrack-body 1, as tracker/models/default_adult.body) used to\n"
    "                       render and track (default: the built-in default adult model)\n"
    "  --init-candidates N  torso headings completed with limbs at initialisation (default 4)\n"
    "  --no-init-refine     no mirrored-pair swaps / least-supported chain re-fits at initialisation\n"
    "  --init-twist-alternatives  re-fit each forearm from its twist +-60/+-90 deg (hand flexion negated) at\n"
    "                       initialisation, kept when the silhouette disagreement drops by the margin\n"
    "  --init-twist-margin M  that margin (fraction of the silhouette union; default 0.01)\n"
    "  --init-small-twist / --no-init-small-twist  (default on) re-fit each forearm of the chosen start from its\n"
    "                       mirrored twist branch and from twist 0; keep the branch of the smallest twist among\n"
    "                       the equally good fits\n"
    "  --init-twist-rms-tol F / --init-twist-dis-tol D  \"equally good\": contour RMS (twist soft limits added)\n"
    "                       within F (relative, default 0.05) and silhouette disagreement within D (absolute,\n"
    "                       default 0.002) of the best\n"
    "  --c2f-relative F     coarse-to-fine fallback skipped when the fit ends below F x the running RMS (0: off)\n"
    "  --seed N             seed of the shape mismatch, noise and calibration error (default 1)\n"
    "  --max-iterations N   LM iterations per frame (default: the tracker's)\n"
    "  --samples-per-ruling N  contour points per ruling (TrackerOptions::samples_per_ruling; default 8)\n"
    "  --roi-margin PX      distance images and observed outline samples in the predicted body's box grown by PX\n"
    "                       (TrackerOptions::roi_margin_px; default 20)\n"
    "  --overlay-frames L   comma-separated frames that get overlay images (default: 4 evenly spaced)\n"
    "  --report DIR         output folder (default: eval_report)\n"
    "  --quiet              no progress line\n";

int Fail(const std::string& msg) {
  std::fprintf(stderr, "conetrack eval: %s\n(run `conetrack eval --help` for the usage)\n", msg.c_str());
  return 2;
}

bool ParseDouble(const std::string& s, double* out) {
  if (s.empty()) return false;
  char* end = nullptr;
  errno = 0;
  const double v = std::strtod(s.c_str(), &end);
  if (*end || errno || !std::isfinite(v)) return false;
  *out = v;
  return true;
}

bool ParseInt(const std::string& s, long* out) {
  if (s.empty()) return false;
  char* end = nullptr;
  errno = 0;
  const long v = std::strtol(s.c_str(), &end, 10);
  if (*end || errno) return false;
  *out = v;
  return true;
}

std::vector<std::string> Split(const std::string& s, char sep) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  for (std::string t; std::getline(ss, t, sep);) out.push_back(t);
  return out;
}

// "k=v,k=v" with known keys; returns an error message or "".
std::string ParseNoise(const std::string& spec, tracker::SilhouetteNoiseOptions* n) {
  if (spec == "none") {
    *n = {};
    return "";
  }
  if (spec == "default") {
    *n = {};
    n->boundary_jitter_px = 1.0;
    n->holes_per_view = 3;
    n->blobs_per_view = 2;
    return "";
  }
  for (const auto& kv : Split(spec, ',')) {
    const size_t eq = kv.find('=');
    double v = 0;
    if (eq == std::string::npos || !ParseDouble(kv.substr(eq + 1), &v))
      return "--noise: expected key=value, got '" + kv + "' (keys: jitter, wavelength, holes, hole-radius, blobs, blob-radius)";
    const std::string k = kv.substr(0, eq);
    if (k == "jitter") n->boundary_jitter_px = v;
    else if (k == "wavelength") n->jitter_wavelength_px = v;
    else if (k == "holes") n->holes_per_view = static_cast<int>(v);
    else if (k == "hole-radius") n->hole_radius_px = v;
    else if (k == "blobs") n->blobs_per_view = static_cast<int>(v);
    else if (k == "blob-radius") n->blob_radius_px = v;
    else return "--noise: unknown key '" + k + "' (keys: jitter, wavelength, holes, hole-radius, blobs, blob-radius)";
    if ((k == "holes" || k == "blobs") && v != std::floor(v)) return "--noise: " + k + " must be an integer";
  }
  return "";
}

std::string ParseCalibError(const std::string& spec, tracker::CalibrationErrorOptions* c) {
  if (spec == "none") {
    *c = {};
    return "";
  }
  if (spec == "default") {
    c->rotation_deg = 0.1;
    c->translation_mm = 3;
    c->focal_percent = 0.2;
    return "";
  }
  for (const auto& kv : Split(spec, ',')) {
    const size_t eq = kv.find('=');
    double v = 0;
    if (eq == std::string::npos || !ParseDouble(kv.substr(eq + 1), &v))
      return "--calib-error: expected key=value, got '" + kv + "' (keys: rot, trans, focal)";
    const std::string k = kv.substr(0, eq);
    if (k == "rot") c->rotation_deg = v;
    else if (k == "trans") c->translation_mm = v;
    else if (k == "focal") c->focal_percent = v;
    else return "--calib-error: unknown key '" + k + "' (keys: rot, trans, focal)";
  }
  return "";
}

int RunEval(int argc, char** argv) {
  // tracker_ms_per_frame is the one-core figure of the issue: OpenCV's own threads (distance transforms) off.
  // Measured both ways on 16_07: 7.55 / 7.85 ms with the default pool, 7.73 / 7.85 ms on one thread.
  cv::setNumThreads(1);
  tracker::EvalOptions o;
  o.report_dir = "eval_report";
  bool quiet = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&](std::string* out) {
      if (i + 1 >= argc) return false;
      *out = argv[++i];
      return true;
    };
    std::string v;
    long n = 0;
    double d = 0;
    if (a == "--help" || a == "-h") {
      std::fputs(kUsage, stdout);
      return 0;
    } else if (a == "--no-init-refine") {
      o.tracker.init_refine_chains = false;
    } else if (a == "--init-twist-alternatives") {
      o.tracker.init_twist_alternatives = true;
    } else if (a == "--init-small-twist") {
      o.tracker.init_prefer_small_twist = true;
    } else if (a == "--no-init-small-twist") {
      o.tracker.init_prefer_small_twist = false;
    } else if (a == "--rest-scales") {
      if (i + 1 >= argc) return Fail("--rest-scales needs model or uniform");
      if (!tracker::ParseRestScales(argv[++i], &o.tracker.rest_prior_model_scales))
        return Fail(std::string("--rest-scales takes model or uniform, got '") + argv[i] + "'");
    } else if (a == "--no-limit-reset") {
      o.tracker.limit_reset = false;
    } else if (a == "--no-coverage-recovery") {
      o.tracker.coverage_recovery = false;
    } else if (a == "--no-constant-velocity") {
      o.tracker.constant_velocity = false;
    } else if (a == "--no-sliding") {
      o.tracker.use_sliding = false;
    } else if (a == "--compare-sliding") {
      o.compare_sliding = true;
    } else if (a == "--subject-per-side") {
      o.subject_fit.per_side = true;
    } else if (a == "--symmetric-mismatch") {
      o.scene.shape_mismatch_symmetric = true;
    } else if (a == "--keep-bvh-roll") {
      o.keep_bvh_roll = true;
    } else if (a == "--keep-wrist-roll") {
      o.keep_wrist_roll = true;
    } else if (a == "--keep-foot-roll") {
      o.keep_foot_roll = true;
    } else if (a == "--clamped-truth") {
      o.clamped_truth = true;
    } else if (a == "--quiet") {
      quiet = true;
    } else if (a.rfind("--", 0) != 0) {
      return Fail("unexpected argument '" + a + "'");
    } else if (!value(&v)) {
      return Fail(a + " needs a value (or is unknown)");
    } else if (a == "--motion") {
      o.motion = v;
    } else if (a == "--map") {
      o.mapping_file = v;
    } else if (a == "--report") {
      o.report_dir = v;
    } else if (a == "--bvh-scale") {
      if (!ParseDouble(v, &d) || !(d > 0)) return Fail("--bvh-scale expects metres per unit > 0, got '" + v + "'");
      o.bvh_scale_m_per_unit = d;
    } else if (a == "--init-twist-rms-tol" || a == "--init-twist-dis-tol") {
      if (!ParseDouble(v, &d) || !(d >= 0)) return Fail(a + " expects a tolerance >= 0, got '" + v + "'");
      if (a == "--init-twist-rms-tol") o.tracker.init_twist_rms_tolerance = d;
      else o.tracker.init_twist_disagreement_tolerance = d;
    } else if (a == "--init-twist-margin") {
      if (!ParseDouble(v, &d) || !(d >= 0) || d > 1) return Fail("--init-twist-margin expects a fraction in [0, 1], got '" + v + "'");
      o.tracker.init_twist_margin = d;
    } else if (a == "--init-candidates") {
      if (!ParseInt(v, &n) || n < 1 || n > 64) return Fail("--init-candidates expects an integer in [1, 64], got '" + v + "'");
      o.tracker.init_heading_candidates = static_cast<int>(n);
    } else if (a == "--samples-per-ruling") {
      if (!ParseInt(v, &n) || n < 1 || n > 64) return Fail("--samples-per-ruling expects an integer in [1, 64], got '" + v + "'");
      o.tracker.samples_per_ruling = static_cast<int>(n);
    } else if (a == "--roi-margin") {
      if (!ParseInt(v, &n) || n < 0 || n > 10000) return Fail("--roi-margin expects an integer in [0, 10000], got '" + v + "'");
      o.tracker.roi_margin_px = static_cast<int>(n);
    } else if (a == "--reverse-step") {
      if (!ParseInt(v, &n) || n < 1 || n > 1000) return Fail("--reverse-step expects an integer >= 1, got '" + v + "'");
      o.tracker.reverse_sample_step_px = static_cast<int>(n);
    } else if (a == "--visibility-updates") {
      if (!ParseInt(v, &n) || n < -1 || n > 1000)
        return Fail("--visibility-updates expects an integer >= -1 (-1: after every accepted step), got '" + v + "'");
      o.tracker.max_visibility_updates = static_cast<int>(n);
    } else if (a == "--frames" || a == "--start" || a == "--cameras" || a == "--seed" || a == "--max-iterations" ||
               a == "--twist-reset" || a == "--roll-flip" || a == "--subject-fit") {
      if (!ParseInt(v, &n) || n < 0 || n > 100000000) return Fail(a + " expects a non-negative integer, got '" + v + "'");
      if (a == "--frames") o.frames = static_cast<int>(n);
      if (a == "--start") o.start_frame = static_cast<int>(n);
      if (a == "--cameras") o.cameras = static_cast<int>(n);
      if (a == "--seed") o.scene.seed = static_cast<std::uint64_t>(n);
      if (a == "--max-iterations") o.tracker.max_iterations = static_cast<int>(n);
      if (a == "--twist-reset") o.tracker.twist_reset_interval = static_cast<int>(n);
      if (a == "--roll-flip") o.tracker.roll_flip_interval = static_cast<int>(n);
      if (a == "--subject-fit") o.subject_fit_frames = static_cast<int>(n);
    } else if (a == "--model") {
      o.model_file = v;
    } else if (a == "--coverage" || a == "--rest" || a == "--prior" || a == "--ftol" || a == "--c2f-relative" ||
               a == "--rest-observed" || a == "--extrapolate" || a == "--stop-px" || a == "--stop-joint-deg" ||
               a == "--min-lambda" || a == "--track-min-lambda" || a == "--acceleration" ||
               a == "--extrapolate-extra-deg" || a == "--track-ftol" || a == "--reverse-weight" ||
               a == "--reverse-cap" || a == "--rematch-px" || a == "--coverage-hull-l" ||
               a == "--coverage-hull-min" || a == "--coverage-dilate" || a == "--twist-soft-limit" ||
               a == "--twist-soft-margin" ||
               a == "--jump-recovery" || a == "--jump-recovery-floor" || a == "--second-start" ||
               a == "--roll-flip-rms" || a == "--roll-partial") {
      if (!ParseDouble(v, &d) || !(d >= 0)) return Fail(a + " expects a number >= 0, got '" + v + "'");
      if (a == "--extrapolate") o.tracker.lm_extrapolation_max = d;
      if (a == "--jump-recovery") o.tracker.rms_jump_recovery_factor = d;
      if (a == "--second-start") o.tracker.second_start_rms_factor = d;
      if (a == "--roll-flip-rms") o.tracker.roll_flip_rms_factor = d;
      if (a == "--roll-partial") o.tracker.roll_flip_partial_deg = d;
      if (a == "--jump-recovery-floor") o.tracker.rms_jump_recovery_floor_px = d;
      if (a == "--stop-px") o.tracker.lm_stop_displacement_px = d;
      if (a == "--stop-joint-deg") o.tracker.lm_stop_joint_step_rad = d * M_PI / 180;
      if (a == "--min-lambda") o.tracker.lm_min_lambda = d;
      if (a == "--track-min-lambda") o.tracker.lm_tracking_min_lambda = d;
      if (a == "--acceleration") o.tracker.acceleration_prediction = d;
      if (a == "--track-ftol") o.tracker.lm_tracking_function_tolerance = d;
      if (a == "--extrapolate-extra-deg") o.tracker.lm_extrapolation_max_extra_rad = d * M_PI / 180;
      if (a == "--coverage") o.tracker.coverage_lost_fraction = d;
      if (a == "--rest") o.tracker.rest_prior_weight = d;
      if (a == "--prior") o.tracker.prior_weight = d;
      if (a == "--ftol") o.tracker.function_tolerance = d;
      if (a == "--c2f-relative") o.tracker.coarse_to_fine_relative = d;
      if (a == "--rest-observed") o.tracker.rest_prior_observed_px2 = d;
      if (a == "--reverse-weight") o.tracker.reverse_weight = d;
      if (a == "--reverse-cap") o.tracker.reverse_max_distance_px = d;
      if (a == "--rematch-px") o.tracker.visibility_update_displacement_px = d;
      if (a == "--coverage-hull-l") o.tracker.coverage_hull_lost_m3 = d / 1000;
      if (a == "--coverage-hull-min") o.tracker.coverage_hull_min_fraction = d;
      if (a == "--coverage-dilate") o.tracker.coverage_dilate_px = d;
      if (a == "--twist-soft-limit") o.tracker.twist_soft_limit_weight = d;
      if (a == "--twist-soft-margin") o.tracker.twist_soft_limit_margin = d;
    } else if (a == "--twist-soft-init") {
      if (v == "none") o.tracker.twist_soft_limit_init = tracker::TwistSoftLimitInit::kNone;
      else if (v == "final") o.tracker.twist_soft_limit_init = tracker::TwistSoftLimitInit::kFinalFits;
      else if (v == "all") o.tracker.twist_soft_limit_init = tracker::TwistSoftLimitInit::kAllFits;
      else return Fail("--twist-soft-init expects none, final or all, got '" + v + "'");
    } else if (a == "--fps") {
      if (!ParseDouble(v, &d)) return Fail("--fps expects a number, got '" + v + "'");
      o.fps = d;
    } else if (a == "--shape-mismatch") {
      if (!ParseDouble(v, &d)) return Fail("--shape-mismatch expects a fraction such as 0.1, got '" + v + "'");
      o.scene.shape_mismatch = d;
    } else if (a == "--noise") {
      const std::string e = ParseNoise(v, &o.scene.noise);
      if (!e.empty()) return Fail(e);
    } else if (a == "--calib-error") {
      const std::string e = ParseCalibError(v, &o.scene.calibration_error);
      if (!e.empty()) return Fail(e);
    } else if (a == "--overlay-frames") {
      for (const auto& t : Split(v, ',')) {
        if (!ParseInt(t, &n) || n < 0) return Fail("--overlay-frames expects frame numbers like 0,50,100, got '" + v + "'");
        o.overlay_frames.push_back(static_cast<int>(n));
      }
    } else {
      return Fail("unknown option '" + a + "'");
    }
  }
  std::string error;
  if (!o.IsValid(&error)) return Fail(error);
  const bool tty = isatty(fileno(stderr));
  if (!quiet)
    o.progress = [tty](const std::string& line, bool final) {
      if (tty) std::fprintf(stderr, "\r%-110s%s", line.c_str(), final ? "\n" : "");
      else std::fprintf(stderr, "%s\n", line.c_str());
      std::fflush(stderr);
    };

  tracker::EvalResult r;
  try {
    r = tracker::RunEvaluation(o);
  } catch (const std::invalid_argument& e) {
    return Fail(e.what());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "\nconetrack eval: %s\n", e.what());
    return 1;
  }
  for (const auto& line : r.notes) std::fprintf(stderr, "%s\n", line.c_str());
  for (const auto& w : r.warnings) std::fprintf(stderr, "warning: %s\n", w.c_str());
  auto print = [&](const char* what, const tracker::EvalRun& run) {
    const auto& s = run.summary;
    std::printf("%s: frames %d  mean angle error %.2f deg  MPJPE %.1f mm  RMS %.2f px  iterations median %.0f mean %.2f  "
                "lost %d (tracker flagged %d, initialisations %d)  %.2f ms/frame (DT %.2f, fit %.2f; init %.0f ms)\n",
                what, s.frames, s.mean_angle_error_deg, s.mpjpe_mm, s.rms_px, s.median_iterations, s.mean_iterations,
                s.lost_frames, s.tracker_lost_frames, s.initialisations, s.tracker_ms_per_frame, s.ms_distance_transform,
                s.ms_fit, s.init_ms);
  };
  print(r.run.tracker.use_sliding ? "with sliding" : "without sliding", r.run);
  if (r.ablation) print(r.ablation->tracker.use_sliding ? "with sliding" : "without sliding", *r.ablation);
  std::printf("report written to %s (%zu files)\n", o.report_dir.c_str(), r.files.size());
  return 0;
}

}  // namespace

CONETRACK_COMMAND("eval", "synthesise a motion on the synthetic rig, track it, report accuracy", RunEval);
