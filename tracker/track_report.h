// Track session: multi-view video (or masks) -> silhouettes -> tracker -> report.
//
// Purpose: the library code path of `conetrack track` (tools/cmd_track.cc)
// and of its ctest: reads one input per camera (video file, image file or
// printf-style image sequence, anything cv::VideoCapture opens), learns a
// BackgroundModel per camera from empty-scene inputs (or takes silhouette
// masks as given), runs tracker::Tracker on every frame set, evaluates each
// frame (RMS chamfer per camera from the tracker; IoU of the rendered
// predicted union mask against the observed mask; joint-centre motion), and
// writes a report folder:
//   summary.json   frames, lost_frames, median/max RMS, median IoU per camera
//                  and overall, p99 joint step, ms per frame (and per stage)
//   frames.csv     per frame: status, iterations, RMS per camera and overall,
//                  IoU per camera, stage timings
//   poses.csv      frame + the 54 parameters + joint centres (world, m)
//   contact_sheet.png  every Nth frame, all views: image, observed outline
//                  (green), fitted model outline (red)
//   overlays.avi   MJPG video of the same overlays (all frames, views tiled)
//   body_views.png the fitted body from above and from the side at a few frames
//   subject.body   the model tracked with (subject fit and hull shape applied),
//                  in the model file format: `--model` of a later run
//   silhouette_*.png  learnt background and first masks (diagnostics)
//
// World frame: the tracker's body model is z-up (body_model.h). A rig whose
// world "up" is another axis (the Utrecht calibration: up = -z) is rotated
// once, here, by RigInZUpWorld(); poses and joint centres in the report are in
// that z-up world (same origin, metres).
//
// Units: metres, radians, pixels, milliseconds. Thread-safety: free functions,
// no shared state.
#pragma once

#include <Eigen/Core>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "calib/camera.h"
#include "tracker/body_model.h"
#include "tracker/hull_shape.h"
#include "tracker/kinematics.h"
#include "tracker/posture_init.h"
#include "tracker/silhouette.h"
#include "tracker/subject_fit.h"
#include "tracker/tracker.h"

namespace conetrack::tracker {

// ---- World frame ----------------------------------------------------------
// The rotation zup_from_world that maps the given world "up" axis ("+x", "-x",
// "+y", "-y", "+z", "-z") onto +z (a proper rotation; 180 deg about x for "-z").
// Throws std::invalid_argument for anything else.
Eigen::Matrix3d ZUpFromWorld(const std::string& world_up);
// Guesses the world up axis of a rig: studio cameras are mounted upright, so
// the mean of the cameras' image-up directions (-y of each camera frame, in
// the world) gives the signed coordinate axis "up"; when they disagree (mean
// shorter than 0.5), the axis along which the camera centres lie furthest
// from the origin plane on average. Ties prefer z. Returns e.g. "-z".
std::string DetectWorldUp(const calib::Rig& rig);
// The same rig with world coordinates rotated: point_in_zup = zup_from_world * point_in_world.
calib::Rig RigInZUpWorld(const calib::Rig& rig, const Eigen::Matrix3d& zup_from_world);

// ---- Inputs ---------------------------------------------------------------
// Opens every input (video, image, image sequence). Throws std::runtime_error
// naming the path when one cannot be opened.
class FrameSources {
 public:
  explicit FrameSources(const std::vector<std::string>& paths);
  ~FrameSources();
  // Reads the next frame of every input; false when any input is exhausted.
  bool Read(std::vector<cv::Mat>* frames);
  // Frame counts reported by the inputs (-1 unknown).
  std::vector<int> FrameCounts() const;
  size_t size() const { return paths_.size(); }

 private:
  std::vector<std::string> paths_;
  struct Impl;
  Impl* impl_;
};

// ---- Session --------------------------------------------------------------
struct TrackSessionOptions {
  std::vector<std::string> videos;       // one per camera, rig order
  std::vector<std::string> backgrounds;  // one per camera (empty scene), or empty when masks given
  std::vector<std::string> masks;        // one per camera: silhouettes fed straight to the tracker
  calib::Rig rig;                        // in the tracker's z-up world (RigInZUpWorld)
  BodyModel model = BodyModel::DefaultAdult();
  int max_frames = 0;                    // 0: all frames
  int max_background_frames = 0;         // 0: all frames of the background inputs
  SilhouetteOptions silhouette;
  TrackerOptions tracker;
  // Bootstrap on the first bootstrap_frames frame sets (subject_fit.h, posture_init.h):
  //  initialisation (the tracker's own initializer and the posture templates, best IoU/RMS score wins),
  //  static-object mask (the chair), subject scale / part groups; then tracking starts at frame 0.
  int bootstrap_frames = 8;
  // A known pose of frame 0 (of `model`, in the z-up world), e.g. read from an earlier run's poses.csv
  // (pose_table.h): the bootstrap skips the initialisation (initializer, posture templates, start selection)
  // and starts there; static objects, subject fit and hull shape follow as configured. start_pose_source names
  // it in the notes and in init_method.
  std::optional<Pose> start_pose;
  std::string start_pose_source;
  // The tracker's silhouette-coverage test and chain re-fits (TrackerOptions::coverage_lost_fraction) during
  // the bootstrap's many candidate fits; off: ~5x faster bootstrap (tracking keeps o.tracker's setting).
  bool bootstrap_coverage = false;
  // Starting poses carried through the whole bootstrap (static objects, subject fit): the best on frame 0 and
  // the next posture-template candidates; the one whose end result scores best on the raw bootstrap masks
  // wins. Each one costs a subject fit (~15-20 s). Default 1: on Utrecht (426 frames) 2 and 3 starts chose the
  // same start as 1 (end scores 0.387 vs 0.543 / 0.452), at 44 / 56 s instead of ~30 s of bootstrap.
  int bootstrap_candidates = 1;
  // Robust losses of whole bootstraps to compare (TrackerOptions::robust_loss; empty: tracker.robust_loss only).
  // The bootstrap runs once per loss; the result with the lowest end score on the raw bootstrap masks ((1 - IoU)
  // + w RMS at the pose its own loss refines) is kept, and its loss also tracks the frames (unless
  // tracking_robust_loss is set). The chosen start and model swing with small changes of the bootstrap's inputs
  // (Utrecht: 1.85-3.39 px median RMS over 4 inputs x 3 losses, tracker/README.md); for Huber against Cauchy the
  // end score followed the outcome (not across other bootstrap variants); each loss costs one bootstrap (~18 s).
  std::vector<RobustLoss> bootstrap_losses;
  // Threads for those bootstraps (they are independent; the result is the same for any count). 0: one per
  // hardware thread (std::thread::hardware_concurrency), at most one per bootstrap (loss x frame count).
  int bootstrap_threads = 0;
  // Frame counts of those bootstraps: each loss bootstraps on each count (empty: bootstrap_frames only). With
  // more than one count every end score is measured on the frames of the largest.
  std::vector<int> bootstrap_frame_variants;
  // Screening before that: the best bootstrap_screen posture candidates of frame 0 are re-ranked by the score
  // over all bootstrap frames (tracked from each candidate, raw masks). 0/1: off.
  int bootstrap_screen = 0;
  // Start selection by a short bootstrap (the frame-0 score ranks the posture candidates poorly; the end score
  // after static objects and subject fit on the raw masks is the reliable selector, but a full subject fit per
  // candidate is costly): the best bootstrap_select frame-0 candidates each get one static-object pass and the
  // overall scale only (select_scale_steps samples, no part groups), then the score over the bootstrap frames
  // on the RAW masks (the same for every candidate) ranks them; the full bootstrap then runs for the best
  // bootstrap_candidates of that ranking. 0/1: off.
  int bootstrap_select = 0;
  int select_scale_steps = 5;
  bool select_parts = false;  // the selection's short fit also runs one step size of the part-group descent
  int select_frames = 0;      // bootstrap frames used by the selection (evenly spaced; 0: all)
  bool posture_init = true;              // also try the whole-body posture templates (seated, standing)
  PostureInitOptions posture = [] {      // their options: scale and placement from the visual hull
    PostureInitOptions p;
    p.hull_scale = true;
    p.headings = 12;
    return p;
  }();
  bool estimate_subject = true;          // overall scale from the first frames
  bool estimate_parts = true;            // and lengths / radii per part group
  bool static_object_model = true;       // chair: foreground that stays and the model does not explain
  StaticObjectOptions static_objects;
  // Tracker input inside the static-object mask: the model's own prediction at the frame's start pose (true,
  // StaticObjectMask::Apply), or background (false: the static object is cut out of the mask, so the border
  // between the person and the object becomes outline).
  bool static_fill = true;
  SubjectFitOptions subject_fit;
  // Subject shape from the visual hull (hull_shape.h), after (or before) the subject fit of every start: the half-axes a, b
  // of hull_shape.parts are measured on the visual hull of the person masks (observed minus static objects) at
  // the fitted poses of hull_shape_frames bootstrap frames (evenly spaced), applied, and the pose re-fitted;
  // hull_shape_iterations times. Deterministic (no re-tracking per candidate model). Off in this struct, on in
  // TrackSessionDefaults() (Utrecht, head / neck / thorax, 3 rounds: 2.45 -> 2.03 px with 132 background frames,
  // 2.06 -> 2.01 px with 40; tracker/README.md).
  bool hull_shape = false;
  HullShapeOptions hull_shape_options;
  int hull_shape_frames = 1;
  int hull_shape_iterations = 3;
  bool hull_shape_before_fit = false;  // run it before the subject fit (scale, part descent) instead of after
  // Temporal prior of the tracking (not of the bootstrap): when > 0, TrackerOptions::prior_weight of the
  // per-frame tracker (px^2/rad^2, the pull of every joint angle towards its value at the frame's start, i.e.
  // the previous estimate) is this. The bootstrap (initialisation, subject fit) keeps tracker.prior_weight.
  double temporal_prior_weight = 0;
  // Reverse term of the per-frame tracking only (TrackerOptions::reverse_weight of the tracker after the
  // bootstrap; the bootstrap keeps tracker.reverse_weight). 0: tracker.reverse_weight throughout.
  double tracking_reverse_weight = 0;
  // Robust loss of the per-frame tracking only (TrackerOptions::robust_loss of the tracker after the bootstrap);
  // unset: tracker.robust_loss throughout.
  std::optional<RobustLoss> tracking_robust_loss;
  // Temporal stability (the tracker's LM finds a different local optimum for a limb from one frame to the
  // next although the person barely moves): a fitted pose whose largest joint-centre displacement from the
  // frame's start pose (the previous estimate) exceeds jump_reject_mm is rejected, and the start pose kept,
  // unless the fit lowered the RMS by more than jump_min_gain_px (a real motion does) or the start pose's RMS
  // exceeds the running RMS of the recent frames by more than jump_min_gain_px (the observation changed).
  // 0 disables it.
  double jump_reject_mm = 0;
  double jump_min_gain_px = 0.5;
  std::string report_dir;                // empty: no report files
  int contact_sheet_every = 25;
  bool write_video = true;
  int video_max_frames = 0;              // 0: all frames in overlays.avi
  double fps = 0;                        // 0: from the first video (else 25)
  std::function<void(const std::string& line, bool final)> progress;  // progress lines (may be null)
};

struct FrameRecord {
  int frame = 0;
  bool tracked = false;               // the tracker ran (false: silhouettes only)
  TrackStatus status = TrackStatus::kInitialising;
  bool initialised = false;           // automatic (re-)initialisation ran on this frame
  bool jump_rejected = false;         // the fit jumped with little RMS gain; the previous pose was kept
  double rms_px = 0;
  std::vector<double> rms_px_per_camera;
  std::vector<double> iou_per_camera;  // rendered prediction vs the observed person (mask minus static objects)
  std::vector<double> raw_iou_per_camera;  // rendered prediction vs the raw observed mask (chair included)
  std::vector<double> mask_area_px;    // observed mask area per camera
  int iterations = 0;
  double ms_silhouette = 0, ms_track = 0;
  double joint_step_mm = 0;           // max joint-centre displacement since the previous frame
  Pose pose;
  std::vector<Eigen::Vector3d> joints_in_world;
};

struct TrackSummary {
  int frames = 0;
  int lost_frames = 0;                // frames not ending in kTracking, plus re-initialised frames after the first
  int reinitialisations = 0;          // automatic initialisations after the first frame
  int jump_rejections = 0;            // frames whose fit was rejected for a jump (jump_reject_mm)
  double median_rms_px = 0, max_rms_px = 0;
  std::vector<double> median_iou_per_camera;
  double median_iou = 0;              // over all cameras and frames
  double p99_joint_step_mm = 0, max_joint_step_mm = 0;
  double ms_per_frame = 0;            // silhouettes + tracking, per frame set (median)
  double ms_silhouette = 0, ms_track = 0;  // medians
  double subject_scale = 1;           // overall scale applied to the default model
  double median_raw_iou = 0;          // IoU against the raw masks (static objects included)
  std::string init_method;            // which initialisation won, with its score
  std::string tracking_loss;          // the robust loss of the per-frame tracking (RobustLossName)
  std::vector<int> static_object_area_px;  // per camera
  std::string subject_log;
  std::string notes;
};

struct TrackSessionResult {
  BodyModel model;                    // the (subject-fitted) model tracked with
  calib::Rig rig;
  std::vector<std::string> camera_names;
  std::vector<FrameRecord> frames;
  TrackSummary summary;
  std::vector<std::string> files;     // report files written
  double fps = 25;
};

// The defaults of `conetrack track` (and of its ctest) for real footage, which differ from the synthetic rig's
// TrackerOptions where measured on Utrecht (tracker/README.md): lost_rms_px, no constant-velocity prediction,
// the temporal prior, the jump rejection and the hull cross-sections of head, neck and thorax (hull_shape).
TrackSessionOptions TrackSessionDefaults();

// Runs the whole session; throws std::runtime_error with a clear message on
// bad input (unreadable file, size mismatch with the calibration, ...).
TrackSessionResult RunTrackSession(const TrackSessionOptions& options);

// Summary statistics of a list of frame records (exposed for tests).
TrackSummary Summarise(const std::vector<FrameRecord>& frames, int num_cameras);
// The summary as JSON text.
std::string SummaryJson(const TrackSessionResult& result);

// Overlay of one view: the image, the observed outline (green) and the
// outline of the rendered model (red) when fk is given.
cv::Mat DrawOverlay(const cv::Mat& image, const cv::Mat& observed_mask, const cv::Mat& predicted_mask);
// Agreement image of one view (same size as the masks): white = observed and predicted, green = observed
// only (the model misses it), red = predicted only (the model sticks out), dark blue = static-object mask
// outside both. observed: the person mask the IoU is computed on; static_objects may be empty.
cv::Mat DrawMismatch(const cv::Mat& observed, const cv::Mat& predicted, const cv::Mat& static_objects);

}  // namespace conetrack::tracker
