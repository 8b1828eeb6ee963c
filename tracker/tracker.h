// Tracker: the per-frame extremal-contour tracker of conetrack (paper,
// sections 2 to 5), with automatic initialisation and recovery.
//
// Purpose: given one silhouette mask per calibrated camera, estimate the 54
// pose parameters Phi of the body model by fitting the predicted extremal
// contours of its 19 cones (eq. 11-13) to the observed silhouette outlines,
// minimising the sum of squared (robustified) chamfer distances (eq. 60) by
// Levenberg-Marquardt with the analytic Jacobian J_D = dD/dx J_I (A + B) J_H
// (eq. 55, 61). Each frame starts from the previous solution (optionally a
// constant-velocity prediction). The first frame, and any frame after a loss
// or Reset(), initialises automatically from the silhouettes alone
// (initializer.h, paper Fig. 9). A lost track is a residual jump: the RMS
// after fitting exceeds options.lost_rms_px, or lost_jump_factor times the
// running RMS of the previous frames; the tracker then re-initialises.
// Silhouette ambiguities the data cannot settle are handled by priors:
// towards the previous frame and the zero pose, and soft limits on the
// twists (a flat hand rolled by half a turn looks the same) with a re-fit
// from 0 of a twist in its soft zone or a swing DOF at a hard limit.
//
// Units: metres, radians, pixels, milliseconds (FrameResult timings).
// Frames: world of the rig (calib::Rig), z up.
// Thread-safety: a Tracker is NOT thread-safe (it owns per-frame workspaces);
// use one per thread. It never allocates inside the LM iterations.
#pragma once

#include <opencv2/core.hpp>
#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "calib/camera.h"
#include "tracker/body_model.h"
#include "tracker/kinematics.h"

namespace conetrack::tracker {

// Robust loss applied to each chamfer residual r (pixels), scale c = robust_cap_px.
enum class RobustLoss {
  kNone,       // r^2
  kHuber,      // r^2 for |r| <= c, 2c|r| - c^2 beyond
  kCauchy,     // c^2 log(1 + (r/c)^2)
  kTruncated,  // min(r^2, c^2): points farther than c are ignored
};

const char* RobustLossName(RobustLoss loss);  // "none", "huber", "cauchy", "truncated"

// The command-line names of TrackerOptions::rest_prior_model_scales (`--rest-scales`): "model" (true) or
// "uniform" (false). Returns false, leaving *model_scales alone, for any other name.
bool ParseRestScales(const std::string& name, bool* model_scales);

enum class TwistSoftLimitInit { kNone, kFinalFits, kAllFits };

struct TrackerOptions {
  bool use_sliding = true;           // the B term of eq. 31 (switchable for the ablation)
  bool visibility = true;            // drop predicted points inside other parts' predicted silhouettes
  // A point is hidden when inside, or within this distance (px) outside, another part's predicted silhouette:
  // near a contact the observed outline of the union does not show the part's own edge.
  double visibility_margin_px = 2.0;
  int max_iterations = 20;           // LM iterations per frame
  double robust_cap_px = 8.0;        // far-away points are capped (scale of robust_loss)
  RobustLoss robust_loss = RobustLoss::kHuber;
  bool constant_velocity = true;     // predict the next frame's start pose
  // With constant_velocity: weight of the change of velocity added to the prediction, start = x + v + w (v - v')
  // (v, v': the last two frame-to-frame changes of the estimate; 1: constant acceleration). 0: constant velocity.
  double acceleration_prediction = 0;
  int samples_per_ruling = 8;        // contour points per ruling (eq. 12, z uniform in [z1, z2])
  // Residual: signed distance to the silhouette boundary (sub-pixel, smooth
  // across the edge) when true; the paper's unsigned chamfer distance to the
  // outline pixels (eq. 59) when false.
  bool signed_distance = true;
  int roi_margin_px = 20;            // distance transform only in the predicted body's box + this margin
  // LM: stop when the relative cost decrease or the step norm (rad / m) is below these.
  double function_tolerance = 3e-3;
  double step_tolerance = 1e-4;
  double initial_lambda = 1e-2;      // relative to the diagonal of J^T J (Marquardt)
  double prior_weight = 100.0;       // px^2/rad^2 pull of each joint angle to the frame's start (unobserved DOFs)
  double max_step_rad = 0.25;        // largest change of one parameter per LM step (rad, m)
  // LM damping lambda * max(diag(J^T J)_j, lm_diagonal_floor) (px^2/rad^2), lambda >= lm_min_lambda: a trust
  // region for the weakly observed DOFs (twists of round limbs, neck/head) whose own diagonal is tiny.
  double lm_diagonal_floor = 1e4;
  double lm_min_lambda = 1e-2;
  // The damping floor of the per-frame tracking solves (and their coarse-to-fine fallback) when >= 0; < 0: the
  // same as lm_min_lambda (which the initialisation and recovery always use).
  double lm_tracking_min_lambda = -1;
  // The relative-cost tolerance of the per-frame tracking solves when > 0; <= 0: function_tolerance (which the
  // initialisation and recovery always use). 5e-3 since session 7, with the extrapolating line search and the
  // reverse term below (tracker/BENCHMARKS.md T7; `conetrack track` keeps -1: TrackSessionDefaults()). The
  // initialisation must keep 3e-3: at 5e-3 the daemon demo's first fit lands ~0.2 m off and the track never
  // recovers (2 of 2 runs, 181-190 mm mean error; with 3e-3 there and 5e-3 here: 2.2 mm).
  double lm_tracking_function_tolerance = 5e-3;
  // Extrapolating line search after an accepted LM step with gain ratio > 1 (LmOptions::extrapolation_max):
  // the parabola's minimiser along the step, up to this many times the step; <= 1 disables it.
  double lm_extrapolation_max = 2;
  double lm_extrapolation_min_rho = 1.0;
  double lm_extrapolation_max_extra_rad = M_PI / 180;  // the extrapolation adds at most this to any parameter (rad, m)
  // > 0: an accepted step ends the solve when its predicted RMS effect on the residuals is below this (px) and
  // no joint angle moved more than lm_stop_joint_step_rad (LmOptions::stop_displacement_px); replaces the
  // relative-cost test function_tolerance. 0: function_tolerance.
  double lm_stop_displacement_px = 0;
  double lm_stop_joint_step_rad = 0.002;
  // The visibility test is re-run after each accepted LM step, at most this many times per frame (-1: always).
  int max_visibility_updates = 2;
  // ... and, beyond that count, after every accepted step that moves the residuals by more than this RMS (px;
  // LmOptions::visibility_update_displacement_px): a start far from the solution keeps re-matching the reverse
  // term while the fit moves a lot. 0: the count alone. With the reverse term on it is needed: from 5 deg per DOF
  // the frozen matches recover 1 of 5 starts, re-matched above 0.5 px 5 of 5 (tracker_test).
  double visibility_update_displacement_px = 0.5;
  // Weak pull of every joint angle towards the model's zero pose, rest_prior_weight / h^2 (px^2/rad^2) with h the
  // DOF's half range in rad: bounds the drift of DOFs the silhouettes cannot see (a twist of a round limb is
  // invisible) that the frame-to-frame prior_weight alone lets random-walk. 0 disables it.
  double rest_prior_weight = 30.0;
  // Scale each DOF's rest prior by the model's `rest` factor (Dof::rest_prior_scale; the default model: 0.1 for the
  // hands' flexion and deviation and the spine's flexion and side bending). false: uniform. Clean CMU
  // (tracker/BENCHMARKS.md, session 15, AB1): angle 2.56 / 2.21 / 1.72 / 3.46 / 2.37 -> 1.78 / 1.31 / 1.23 / 3.67 /
  // 1.90 deg (07_01, 09_01, 16_07, 05_04, 115_06), the 15 initialisation runs 42.58 -> 35.16 deg, noisy 35.33 ->
  // 32.94. `conetrack track` keeps it off (Utrecht 1.850 -> 2.609 px with it: TrackSessionDefaults()).
  bool rest_prior_model_scales = true;
  // > 0: the rest prior of each DOF is scaled by s / (s + H_jj) at the frame's start pose, s this value
  // (px^2/rad^2), H_jj the DOF's chamfer J^T J diagonal (LmOptions::rest_prior_observed_px2). 0: uniform.
  double rest_prior_observed_px2 = 0;
  // Soft limits on the twists in the per-frame tracking solves (LmOptions::soft_limit; the initialisation: below):
  // a DOF whose axis is its part's cone axis (BodyModel::IsTwist) pays 1/2 w (lambda - e)^2 in the outer
  // twist_soft_limit_margin of its range. A flat hand rolled by half a turn with its flexion and deviation
  // negated has nearly the same silhouettes, so a forearm + hand twist slides to that mirrored solution and
  // stops at the hard limit (clean CMU 16_07: the right forearm at -90 deg for 60 frames, truth +30; 72 deg
  // mean error on that DOF). Measured with twist_reset_interval (tracker/BENCHMARKS.md "Session 8"): sum of the
  // mean angle errors over the five CMU clips 21.50 -> 18.83 deg clean, 41.93 -> 40.00 noisy. 0 disables it
  // (and both resets below). `conetrack track` keeps it off (Utrecht is worse with it: TrackSessionDefaults()).
  double twist_soft_limit_weight = 1000.0;
  double twist_soft_limit_margin = 0.2;
  // Which fits of the initialisation and recovery (Initializer) carry them too: none, the fits of all 54
  // parameters, or every fit (the chain searches included). None: in every init fit they cost the initializer
  // test's synthetic poses 13-15 mm on two of four; in the fits of all 54 only, noisy CMU 09_01 and 115_06 start
  // lost (BENCHMARKS.md "Session 8", U1).
  TwistSoftLimitInit twist_soft_limit_init = TwistSoftLimitInit::kNone;
  // Twist reset (with the soft limits on): a twist that ends a frame in its soft zone is also re-fitted from 0,
  // with every DOF of the parts it carries at 0 too (the forearm twist with the hand's flexion, twist and
  // deviation), and the re-fit is kept when its RMS is lower. A forearm held by the soft limit in the mirrored
  // basin returns to the true one (tracker_test: forearm twist held at -59 deg goes to +37, forearm + hand 45
  // deg, truth 30 / 47). Each DOF is tried at most once per this many frames (clean CMU 05_04: tried on 32 of
  // 298 frames, kept on 9); 0 disables it.
  int twist_reset_interval = 15;
  // Limit reset (with the soft limits on; the same interval, in the same re-fit): a swing DOF that ends a frame
  // within 1 deg of a hard limit more than 30 deg from 0 (an upper arm at flexion 180 / abduction -170, the other
  // Euler branch of a nearly straight arm whose roll no camera sees) has its part and the parts it carries
  // re-fitted from 0. Limits near 0 (a straight knee or elbow) do not count. Clean CMU angle sum 18.83 -> 17.75
  // deg, noisy 40.00 -> 39.93 (BENCHMARKS.md "Session 8", U3).
  bool limit_reset = true;
  // Roll flip of a nearly straight limb (HalfTurnLimb, kinematics.h): when a hinge (a part with one swing DOF: the
  // elbow's flexion, the knee) ends a frame at an angle f whose mirror -f is also inside its limits (|f| <= 5 deg
  // for the default model's elbows and knees), the limb above it is re-fitted from its half-turn flip: the upper
  // arm turned by half a turn about its bone, the forearm and hand about their own axes, the elbow bent by -f.
  // The flip has the same silhouettes, but it starts the fit in the other basin of the upper arm's roll: the roll
  // of a straight arm is seen only through the elbow's bend, and a fit on the wrong roll holds the elbow at its
  // hyperextension limit (-5 deg) instead of bending it (clean CMU 05_04 frames 201-216: the truth's upper arm
  // rolled by 160 deg against the fit's). Kept when its RMS is lower. Tried only on a fit that ends above
  // roll_flip_rms_factor times max(running RMS, rms_jump_recovery_floor_px) (the two winning flips of clean 05_04
  // started from 0.47 and 0.37 px, against ~0.25; clean 07_01's straight left elbow, on the right roll at ~0.24 px,
  // was tried 5 times without it, 20 iterations each, all lost), only where the joints represent the
  // flip within roll_flip_max_residual_deg (HalfTurnLimb's residual: 2.7 and 8.3 deg for the two flips of clean
  // 05_04, whose forearm axis is 7 deg off its flexion's plane; 140-153 deg where the upper arm's limits cannot
  // take the turn; the thighs' +-60 deg twist never can, so the legs are never flipped), at most once per
  // roll_flip_interval frames per limb; 0 disables it (and the partial rolls below; `conetrack track` does:
  // TrackSessionDefaults(), BENCHMARKS.md AG3). Measured (tracker/BENCHMARKS.md, session 20, AG1): clean 05_04
  // 3.38 -> 2.95 deg, 3.56 -> 2.71 mm (2 flips, both kept); the other four clean clips unchanged (never tried).
  int roll_flip_interval = 5;
  double roll_flip_rms_factor = 1.1;
  double roll_flip_max_residual_deg = 15.0;
  // Partial rolls (with the roll flip, on the same trigger and interval): a limb whose hinge ends within
  // roll_flip_partial_max_bend_deg of straight is also re-fitted from itself turned rigidly by +roll_flip_partial_deg
  // and by -roll_flip_partial_deg about its bone (RollAboutBone, kinematics.h; the bend turns with it), each kept
  // when its RMS is lower. A fit whose upper arm's roll is off by 45-70 deg with the elbow bent by 7-20 deg does not
  // turn it back by itself: clean CMU 05_04 frames 218-228 and 248-262, both arms (R_true^T R_est about the bone;
  // the Euler path between the two crosses the twist's +-85 deg limits). Legs too: a thigh's +-60 deg twist takes a
  // 45 deg turn where it is not near its limit (clean 115_06: the right thigh at frames 66 and 74, 0.31 -> 0.24 px,
  // both kept). A turn whose RollAboutBone residual exceeds roll_flip_max_residual_deg is not tried. Measured
  // (BENCHMARKS.md, session 20, AG2): clean 05_04 2.95 -> 2.47 deg (on 7 frames, kept on 5), sum over the five
  // clips 9.18 -> 8.66, noisy sums 32.61 / 30.76 / 25.07 -> 32.62 / 30.26 / 24.51; 05_04 with 30 deg: 3.29, 60:
  // 2.53, 90: 2.78. 0: off.
  double roll_flip_partial_deg = 45.0;
  double roll_flip_partial_max_bend_deg = 20.0;
  // Coarse-to-fine fallback: when the RMS at the start pose exceeds coarse_to_fine_rms_px and the fit ends above
  // coarse_to_fine_accept_rms_px, refit from the start pose with the root and torso first; the better fit wins.
  // 0 disables it.
  double coarse_to_fine_rms_px = 2.0;
  double coarse_to_fine_accept_rms_px = 0.5;
  // ... or below this factor times the running RMS of the previous frames (with noisy silhouettes no fit ends
  // below 0.5 px, so the fallback runs on every frame with a large start residual: 25 of 36 frames of noisy
  // 09_01, median 25 iterations). 0 (default): absolute test only. Measured with 1.5 (BENCHMARKS.md): median
  // 9.5 iterations on noisy 09_01 but worse accuracy on noisy 05_04 (9.22 vs 8.48 deg, 23.8 vs 21.5 mm) and
  // clean 09_01 (6.27 vs 5.90 deg): the fallback's extra iterations pay.
  double coarse_to_fine_relative = 0;
  // Lost-track detection (residual jump).
  double lost_rms_px = 4.0;
  double lost_jump_factor = 3.0;
  // Recovery on a residual jump below the loss: when the RMS after the fit (and any reset re-fit) exceeds
  // rms_jump_recovery_factor times max(running RMS, rms_jump_recovery_floor_px) -- on clean frames at ~0.27 px,
  // 0.68 px, where the loss needs 1.5 px -- the limb chains are re-fitted as after a coverage failure
  // (Initializer::Recover), then the whole body by the tracking solve from there; kept when that recovery lowers
  // the silhouette disagreement AND the tracking solve ends at a lower RMS than the current fit (on the same
  // distance images). The case: a fast arm stretch the prediction misses (clean CMU 05_04 frames 156-172: 1.1-1.7
  // px, 20-76 mm for 17 frames before the coverage test fired). 0 (default) disables it: measured with 2.5 on the
  // 15 clean initialisation runs (BENCHMARKS.md "Session 9", V2) it fires on 05_04 only and is neutral in sum
  // (angle 53.60 -> 53.64 deg, MPJPE 88.4 -> 88.1 mm; 05_04 from frame 0 4.44 -> 3.99 deg, from frame 30 4.18 ->
  // 4.68), never on the noisy clips (running RMS ~1 px); tracker_test shows the mechanism. With coverage_recovery
  // false the jump is only flagged (FrameResult::rms_jump). The daemon's key: tracker.rms_jump_recovery (inline only).
  double rms_jump_recovery_factor = 0;
  double rms_jump_recovery_floor_px = 0.2;
  // Second start on a poor fit (two motion hypotheses): with constant_velocity, when the fit from the predicted
  // start ends above second_start_rms_factor times max(running RMS, rms_jump_recovery_floor_px), the frame is
  // fitted again from the previous solution (no velocity), and the lower RMS on the same distance images wins.
  // A fast limb that stops or turns is overshot by the prediction (clean CMU 05_04 frames 225-230: 34-35 mm
  // MPJPE from the prediction, 8-13 mm from the previous pose). 0: off. Measured (tracker/BENCHMARKS.md, session 12,
  // Y6): 1.1 fires on 7 % of the clean CMU frames (11 % noisy), the 15 clean initialisation runs 44.60 -> 42.58 deg
  // and 79.3 -> 70.0 mm (no run worse), noisy seed 1 37.04 -> 35.33 deg; 1.0 fires on 41 % (median iterations 6).
  double second_start_rms_factor = 1.1;
  int min_points = 60;               // fewer visible contour points than this: lost
  bool auto_reinitialise = true;     // re-initialise from the silhouettes after a loss
  // Silhouette-coverage test (coverage.h): after the fit, the fraction of observed foreground that no predicted
  // part explains (mean over cameras). Above coverage_lost_fraction the track is taken as lost although the
  // chamfer RMS is low (a limb folded into the torso, a wrong leg); the tracker then re-fits the two least
  // supported limb chains from every start and the mirrored left/right swap (Initializer::Recover, ~50-200 ms),
  // kept when it explains more; if that does not improve the fit at all, it re-initialises the whole body
  // (auto_reinitialise), kept only when that explains more. 0 disables the test. Measured on noisy CMU clips
  // (BENCHMARKS.md): frames within 30 mm MPJPE stay below 0.06 (clean: below 0.02), lost ones are above 0.07.
  double coverage_lost_fraction = 0.05;
  bool coverage_recovery = true;     // false: only measure / flag (FrameResult::coverage_lost)
  double coverage_dilate_px = 2.0;   // tolerance band around the prediction (shape mismatch, jitter)
  // Multi-view test of the unexplained foreground (unexplained_hull.h): when the unexplained fraction is above
  // coverage_hull_min_fraction but not above coverage_lost_fraction, the volume that every camera sees as
  // foreground and at least 3 see unexplained is measured; above coverage_hull_lost_m3 the fit is flagged as
  // by the coverage test (a single folded limb: 0.03-0.05 unexplained, a solid of a litre or more). 0: off.
  // Measured (tracker/BENCHMARKS.md "Session 7", T6): good noisy frames ~0 l (max 1.05 l in 275), the lost
  // stretch of clean 05_04 1.0-2.9 l; 0.8 and 1.2 l behave alike on the CMU clips.
  double coverage_hull_lost_m3 = 1.0e-3;
  double coverage_hull_min_fraction = 0.02;
  // Initialisation (initializer.h).
  int init_heading_samples = 12;     // headings tried for the root
  int init_starts_per_chain = 6;     // starting poses tried per limb chain
  int init_heading_candidates = 4;   // torso headings completed with limbs (the best, its opposite, others)
  bool init_refine_chains = true;    // mirrored left/right pair swaps and least-supported chain re-fits (init)
  // Twist-ambiguity guard (Initializer::TryTwistAlternatives): after the initial fit, each forearm is re-fitted
  // from its twist moved by +-60 / +-90 degrees with the hand flexion negated (the other solution a nearly round
  // forearm allows); kept only when the whole-frame silhouette disagreement drops by init_twist_margin below both
  // the current pose's and the current pose's after the same re-fits. Off: on the clean CMU clips it adds flips
  // (tracker/BENCHMARKS.md, Session 4, E5).
  bool init_twist_alternatives = false;
  double init_twist_margin = 0.01;   // disagreement drop (fraction of the union) an alternative twist must bring
  // Twist-branch choice of the initialisation (Initializer::PreferSmallTwist): each forearm of the chosen start
  // is re-fitted from its mirrored twist branch and from twist 0; of the fits within these tolerances of the best
  // (contour RMS with the twist soft limits, relative; silhouette disagreement, absolute) the branch of the
  // smallest |twist| is kept. Clean CMU, 15 initialisations (tools/eval_init_runs.sh): angle sum 46.51 -> 44.60
  // deg, MPJPE 79.7 -> 79.3 mm, the same 3 flips; init +100-150 ms (tracker/BENCHMARKS.md "Session 10").
  // `conetrack track` keeps it off (TrackSessionDefaults(): no soft limits there).
  bool init_prefer_small_twist = true;
  double init_twist_rms_tolerance = 0.05;
  double init_twist_disagreement_tolerance = 0.002;
  // Reverse (observed-outline-to-model) term of the tracking solves (reverse_term.h): every
  // reverse_sample_step_px-th pixel of the observed silhouette outline (inside the distance-transform box) is
  // matched to the nearest visible predicted extremal contour of its camera at each visibility update and pulls
  // it point-to-line; matches farther than reverse_max_distance_px are dropped. reverse_weight scales the
  // reverse cost against the forward chamfer cost (both normalised per point: 1 = equal weight per point);
  // 0: off. The initialisation and recovery fits never use it. Default 1 since session 7 (with the LM settings
  // above; CMU clean angle sum 25.30 -> 18.95 deg, every median <= 5 iterations: tracker/BENCHMARKS.md T7).
  double reverse_weight = 1;
  double reverse_max_distance_px = 10.0;
  int reverse_sample_step_px = 3;

  bool IsValid(std::string* error) const;
};

// The per-joint-DOF weights of LmOptions::soft_limit for options.twist_soft_limit_weight: that weight on the twists
// (BodyModel::IsTwist), 0 elsewhere; empty when the weight is 0.
std::vector<double> TwistSoftLimitWeights(const BodyModel& model, const TrackerOptions& options);

enum class TrackStatus { kInitialising, kTracking, kLost, kReinitialising };
const char* TrackStatusName(TrackStatus status);

struct FrameResult {
  Pose pose;                          // the estimate for this frame
  TrackStatus status = TrackStatus::kInitialising;
  double rms_px = 0;                  // RMS chamfer distance of the visible contour points after fitting
  double initial_rms_px = 0;          // the same at the start pose (before fitting; paper Fig. 5a)
  std::vector<double> rms_px_per_camera;
  int iterations = 0;                 // LM iterations (initialisation: all of its iterations)
  int num_points = 0;                 // visible contour points used in the last iteration
  int num_hidden = 0;                 // predicted points dropped by the visibility test
  double reverse_rms_px = 0;          // reverse term (TrackerOptions::reverse_weight): RMS of its residuals (px)
  int num_reverse_matches = 0;        // ... and its matched observed outline samples (0: off)
  double ms_distance_transform = 0;   // outlines + column sweeps of the distance images, all cameras (chamfer.h)
  double ms_fit = 0;                  // contour prediction + LM (with the distances its lookups compute)
  double ms_total = 0;
  bool initialised = false;           // this frame ran the automatic initialisation
  int lm_solves = 0;                  // LM runs this frame (the coarse-to-fine fallback adds 2; iterations sums them)
  bool coarse_to_fine = false;        // the coarse-to-fine fallback ran this frame
  int second_start = 0;               // TrackerOptions::second_start_rms_factor: 1 the second start ran, 2 and won
  // Silhouette coverage at the returned pose (coverage.h; -1 when not computed).
  double unexplained_fraction = -1;   // observed foreground no predicted part explains, mean over cameras
  double iou = -1;                    // predicted vs observed silhouette, mean over cameras
  std::vector<double> unexplained_per_camera;
  double unexplained_hull_m3 = -1;    // TrackerOptions::coverage_hull_lost_m3: the measured volume (-1: not measured)
  bool coverage_lost = false;         // the coverage test flagged the fit (before any recovery)
  bool recovered = false;             // a chain re-fit (Initializer::Recover) was accepted this frame
  bool rms_jump = false;              // TrackerOptions::rms_jump_recovery_factor: a residual jump (recovery tried
                                      // when coverage_recovery is on; FrameResult::recovered when kept)
  // A reset re-fit ran this frame (TrackerOptions::twist_reset_interval: a twist in its soft zone, or with
  // limit_reset a swing DOF at a hard limit, re-fitted from 0) ...
  bool twist_reset = false;
  bool twist_reset_kept = false;      // ... and was kept
  // A roll re-fit ran this frame (TrackerOptions::roll_flip_interval: the half-turn flip or a partial roll) ...
  bool roll_flip = false;
  bool roll_flip_kept = false;        // ... and was kept
};

class TrackerImpl;

class Tracker {
 public:
  Tracker(BodyModel model, calib::Rig rig, TrackerOptions options = {});
  ~Tracker();
  Tracker(Tracker&&) noexcept;
  Tracker& operator=(Tracker&&) noexcept;

  // One CV_8UC1 silhouette mask (0 / 255) per rig camera, each of that camera's size.
  // The first call (and any call after a loss or Reset()) initialises automatically from the silhouettes.
  // Throws std::invalid_argument when the masks do not match the rig.
  FrameResult Track(const std::vector<cv::Mat>& masks);
  void SetPose(const Pose& pose);  // start from a known pose (tests, ablations)
  void Reset();

  const BodyModel& model() const;
  const calib::Rig& rig() const;
  const TrackerOptions& options() const;
  // The current estimate (the last frame's result, or the pose given to SetPose).
  const Pose& pose() const;

 private:
  std::unique_ptr<TrackerImpl> impl_;
};

}  // namespace conetrack::tracker
