// Evaluation on the synthetic rig: synthesise a motion, track it from
// automatic initialisation, compare with the ground truth, write a report.
//
// Purpose: the library code path of `conetrack eval` (tools/cmd_eval.cc), of
// its ctest and of the benchmarks in tracker/BENCHMARKS.md. A motion (the
// built-in one, or a BVH clip retargeted to the body model, resampled to the
// rig's frame rate) poses the RENDER model of a SyntheticScene (optionally
// with shape mismatch, silhouette noise and calibration error); every frame's
// masks go to tracker::Tracker (tracker.h, nothing else of the tracker core);
// its estimate is compared with the truth:
//   angle error  = mean over the joint DOFs of |wrap(lambda_est - lambda_true)|
//                  (the 48 joint angles of the default model; root excluded)
//   joint error  = |c_est - c_true| for every part's joint centre (the origin
//                  of its frame; the root joint is the pelvis centre), the
//                  estimate with the tracking model, the truth with the render
//                  model (so shape mismatch shows up in it, as it would on a
//                  real subject); MPJPE = their mean.
// "Before fitting" is the tracker's start pose for the frame: the previous
// estimate with the same constant-velocity prediction the tracker makes
// (TrackerOptions::constant_velocity), as in the paper's Fig. 5.
//
// Summary (EvalSummary), over all frames of a run:
//   mean_angle_error_deg   mean over frames of the angle error
//   mpjpe_mm               mean over frames and joint centres
//   rms_px                 mean over frames of the tracker's RMS chamfer distance after fitting
//   median/mean_iterations LM iterations per frame, over the frames that were tracked
//                          (not (re-)initialised; the initialisation's iterations are separate)
//   lost_frames            frames whose MPJPE exceeds 100 mm (lost_threshold_mm)
//   tracker_ms_per_frame   mean wall time of Tracker::Track() over the tracked frames
//                          (rendering excluded; distance transforms included;
//                          the initialisation frames are reported apart in init_ms)
//
// Report folder (WriteEvalReport): summary.json, per_frame.csv, fig5_errors.png,
// fig6_elbows.png, fig7_shoulders.png, fig13_sliding.png and overlay_NNNN.png
// (grey images with the observed outline and the fitted extremal contours).
//
// Units: degrees and millimetres in the summary/CSV (named so), radians and
// metres in poses, pixels, milliseconds. Thread-safety: free functions.
#pragma once

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "calib/camera.h"
#include "tracker/body_model.h"
#include "tracker/kinematics.h"
#include "tracker/motion.h"
#include "tracker/subject_fit.h"
#include "tracker/synthetic_scene.h"
#include "tracker/tracker.h"

namespace conetrack::tracker {

// ---- Error arithmetic -------------------------------------------------------
struct PoseError {
  double mean_angle_error_deg = 0;   // mean |wrap(est - true)| over the joint DOFs
  double max_angle_error_deg = 0;
  double mpjpe_mm = 0;               // mean joint-centre distance
  double max_joint_error_mm = 0;
  double root_position_error_mm = 0;
  double root_rotation_error_deg = 0;
  // Diagnostics that do not depend on the joint parameterisation: the mean over
  // the joint DOFs that are not twists (names ending ".twist": a twist of a
  // nearly round limb is barely visible in silhouettes), and the mean angle
  // between estimated and true bone axes (joint -> far end of the part's cone).
  double mean_angle_error_no_twist_deg = 0;
  double mean_bone_direction_error_deg = 0;
  std::vector<double> joint_error_mm;       // per part (its joint centre)
  std::vector<double> angle_error_deg;      // per joint DOF, |wrap(est - true)|
};

// Compares an estimate (a pose of est_model) with the truth (a pose of
// truth_model). The models must have the same parts and DOFs (they may differ
// in shape); throws std::invalid_argument otherwise.
PoseError ComparePoses(const BodyModel& est_model, const Pose& estimate, const BodyModel& truth_model,
                       const Pose& truth);

// Angle difference wrapped into (-pi, pi].
double WrapAngle(double radians);

// ---- Running an evaluation --------------------------------------------------
struct EvalOptions {
  std::string motion = "builtin";   // "builtin" or a BVH file
  std::string mapping_file;         // BVH joint mapping (retarget.h); empty: CMU / common naming
  std::string model_file;           // body model file (BodyModel::Load); empty: BodyModel::DefaultAdult()
  double bvh_scale_m_per_unit = 0;  // 0: auto
  // The BVH's roll of the round clavicles kept in the truth (RetargetOptions::roll_free_round_parts false): the
  // truth of evaluations before 2026-12-23 (a constant ~10 deg no image shows). false: roll-free (default).
  bool keep_bvh_roll = false;
  // The CMU wrist roll kept in the hand twist (RetargetOptions::roll_joints false): the truth of sessions 1-8.
  // false: it is the forearm twist (pronation, retarget.h step 6; default).
  bool keep_wrist_roll = false;
  // The CMU feet's inherited roll kept in the truth (RetargetOptions::swing_only_parts false): the truth of
  // sessions 1-8. false: the feet take the swing only (retarget.h step 7; default).
  bool keep_foot_roll = false;
  // Each truth angle clamped into its limits on its own (RetargetOptions::bounded_fit false): the truth of
  // sessions 1-15.
  bool clamped_truth = false;
  int frames = 0;                   // 0: builtin: one cycle; BVH: the whole clip
  int start_frame = 0;              // first frame of the motion used
  double fps = 30;
  int cameras = 6;                  // calib::MakeRingRig(cameras), 800x600
  calib::Rig rig;                   // used instead when it has cameras
  TrackerOptions tracker;
  SyntheticSceneOptions scene;
  bool compare_sliding = false;     // also track with use_sliding flipped (the Fig. 13 ablation)
  // Subject calibration before the tracking (0: off): the first subject_fit_frames frames are synthesised, frame
  // 0 is initialised automatically with the tracking model, and FitSubject (subject_fit.h: overall scale, then
  // lengths and radii of the symmetric part groups, scored by (1 - IoU) + w RMS) fits the tracking model to
  // those frames; the run then tracks every frame with the fitted model from the fitted frame-0 pose, and the
  // errors are those of the fitted model (its joint centres for the MPJPE). What a real session does with its
  // first frames (`conetrack track`); the shape mismatch is what it can reduce.
  int subject_fit_frames = 0;
  SubjectFitOptions subject_fit;
  double lost_threshold_mm = 100;
  // Frames that get overlay images; empty: 4 evenly spaced (first and last included).
  std::vector<int> overlay_frames;
  std::string report_dir;           // empty: no files
  // Progress lines (final = the last one). May be null.
  std::function<void(const std::string& line, bool final)> progress;

  bool IsValid(std::string* error) const;
};

// Joint angles followed by the trajectory plots (Figs. 6 and 7): DOF names.
struct TrackedDof {
  std::string name;
  int dof = -1;
};

struct EvalFrame {
  int frame = 0;
  TrackStatus status = TrackStatus::kInitialising;
  bool initialised = false;
  int iterations = 0;
  double initial_rms_px = 0, rms_px = 0;
  PoseError before, after;          // at the start pose and after fitting
  double ms_track = 0;              // wall time of Tracker::Track()
  double ms_distance_transform = 0, ms_fit = 0;
  int num_points = 0, num_hidden = 0;
  int lm_solves = 0;                // FrameResult::lm_solves
  bool coarse_to_fine = false;      // FrameResult::coarse_to_fine
  double unexplained_fraction = -1; // FrameResult::unexplained_fraction (coverage.h), -1 when not computed
  double unexplained_hull_m3 = -1;  // FrameResult::unexplained_hull_m3 (unexplained_hull.h), -1 when not measured
  double iou = -1;
  bool coverage_lost = false, recovered = false;
  bool twist_reset = false, twist_reset_kept = false;  // FrameResult::twist_reset / twist_reset_kept
  bool roll_flip = false, roll_flip_kept = false;      // FrameResult::roll_flip / roll_flip_kept
  bool rms_jump = false;                               // FrameResult::rms_jump
  int second_start = 0;                                // FrameResult::second_start (1 ran, 2 won)
  Pose truth, estimate;
};

struct EvalSummary {
  int frames = 0;
  int tracked_frames = 0;           // frames not (re-)initialised
  int initialisations = 0;          // including the first frame
  double mean_angle_error_deg = 0, median_angle_error_deg = 0, max_angle_error_deg = 0;
  double mpjpe_mm = 0, median_mpjpe_mm = 0, max_mpjpe_mm = 0;
  double mean_angle_error_before_deg = 0, mpjpe_before_mm = 0;
  double mean_angle_error_no_twist_deg = 0, mean_bone_direction_error_deg = 0;
  double rms_px = 0, median_rms_px = 0, initial_rms_px = 0;
  double median_iterations = 0, mean_iterations = 0;
  double mean_lm_solves = 0;        // LM solves per tracked frame (1; +2 coarse-to-fine fallback; +1 recovery)
  int coarse_to_fine_frames = 0;    // tracked frames that ran the coarse-to-fine fallback
  int lost_frames = 0;              // MPJPE > lost_threshold_mm
  int frames_any_joint_over_threshold = 0;
  int tracker_lost_frames = 0;      // frames the tracker itself flagged (lost / re-initialising)
  int coverage_flagged_frames = 0;  // frames whose fit the coverage test flagged (FrameResult::coverage_lost)
  int recovered_frames = 0;         // frames where a chain re-fit was accepted (FrameResult::recovered)
  int twist_reset_frames = 0;       // frames that ran a twist reset re-fit (TrackerOptions::twist_reset_interval)
  int twist_reset_kept_frames = 0;  // ... and kept it
  int roll_flip_frames = 0;         // frames with a roll-flip re-fit (TrackerOptions::roll_flip_interval)
  int roll_flip_kept_frames = 0;    // ... and kept it
  int rms_jump_frames = 0;          // frames where the residual-jump recovery ran (FrameResult::rms_jump)
  int second_start_frames = 0;      // frames fitted from a second start (TrackerOptions::second_start_rms_factor)
  int second_start_kept = 0;        // ... where that fit won
  int flagged_frames = 0;           // tracker_lost or coverage-flagged
  int lost_frames_flagged = 0;      // lost frames (MPJPE > threshold) that were flagged
  double mean_unexplained_fraction = 0, max_unexplained_fraction = 0, mean_iou = 0;  // frames where computed
  double tracker_ms_per_frame = 0, median_tracker_ms = 0, ms_distance_transform = 0, ms_fit = 0;
  double init_ms = 0;               // mean wall time of the initialisation frames
  double mean_points = 0;
  // Diagnostics: mean over frames per joint DOF and per part (empty without frames).
  std::vector<double> angle_error_deg_per_dof, joint_error_mm_per_part;
};

// Summary statistics of a run (exposed for tests).
EvalSummary SummariseEval(const std::vector<EvalFrame>& frames, double lost_threshold_mm = 100);

struct EvalRun {
  TrackerOptions tracker;
  std::vector<EvalFrame> frames;
  EvalSummary summary;
};

struct EvalResult {
  std::string motion_name;
  EvalOptions options;
  BodyModel tracking_model;         // the model tracked with (scaled to a BVH subject; the fitted one
                                    // with subject_fit_frames)
  BodyModel render_model;           // with the shape mismatch
  // The shape mismatch's (length, radius) factor per part of the render model (SyntheticScene::part_scales).
  std::vector<std::pair<double, double>> render_part_scales;
  calib::Rig rig;                   // the true rig
  std::vector<std::string> warnings;  // retargeting, subject leaving a view, ...
  std::vector<std::string> notes;     // retargeting summary lines
  // The subject calibration (EvalOptions::subject_fit_frames > 0): its result and wall time.
  std::optional<SubjectFitResult> subject_fit;
  double subject_fit_ms = 0;
  EvalRun run;
  std::optional<EvalRun> ablation;  // compare_sliding: the run with use_sliding flipped
  std::vector<TrackedDof> plotted_dofs;
  calib::Rig tracker_rig;           // the rig handed to the tracker (with the calibration error)
  // Camera images and masks of the overlay frames (main run), kept for the report.
  struct OverlaySource {
    int frame = 0;                  // index into run.frames
    std::vector<cv::Mat> images, masks;
  };
  std::vector<OverlaySource> overlay_sources;
  std::vector<std::string> files;   // report files written
};

// Loads the motion (retargeting a BVH), synthesises, tracks, and writes the
// report when options.report_dir is set. Throws std::invalid_argument for bad
// options and BvhError / std::runtime_error for unreadable inputs, with messages
// that name the option or file.
EvalResult RunEvaluation(const EvalOptions& options);

// The summary as JSON text (the keys of summary.json).
std::string EvalSummaryJson(const EvalResult& result);
// Writes the report folder (created); returns the files written. Throws
// std::runtime_error naming the file when one cannot be written.
std::vector<std::string> WriteEvalReport(const EvalResult& result, const std::string& dir);

}  // namespace conetrack::tracker
