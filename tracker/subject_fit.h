// Subject fitting and static foreground objects for real footage.
//
// Two problems of real recordings that the per-frame tracker (tracker.h) does
// not solve by itself, handled outside it, on its inputs and its model:
//
// 1. StaticObjectMask: an object that is foreground because it is absent
//    from the background recording but that the body model does not explain
//    (the Utrecht chair). Left in the masks, its outline attracts the
//    predicted contours and bends the body into it. Estimate: over a set of
//    frames whose pose is known, a pixel is "static object" in camera c when
//    it is observed foreground AND farther than explain_margin_px from the
//    predicted (rendered) body silhouette in at least min_fraction of the
//    frames; small specks (< min_area_px) are dropped. Use: the tracker's
//    input mask becomes
//        M_eff = (M and not C) or (C and P)
//    with M the observed mask, C the static-object mask and P the predicted
//    silhouette at the frame's start pose: inside C the observation is
//    replaced by the model's own prediction, so the chair's outline neither
//    attracts nor repels a contour (no residual there; a limb that moves in
//    front of the chair is held where the previous frame put it). Outside C
//    nothing changes.
//
// 2. FitSubject: the default body model is not this person ("more accurate
//    model parameters will result in smaller RMS errors", paper section 6).
//    From the first frames: (a) the overall scale s (BodyModel::Scaled,
//    lengths and radii by s) by a search over [min_scale, max_scale]
//    followed by a parabolic refinement; (b) optionally, by coordinate
//    descent, a length scale and a radius scale per symmetric part group
//    (thighs, shins, upper arms, forearms, torso, head, ...), each kept
//    within [1 - max_part_change, 1 + max_part_change]. A candidate model is
//    scored by tracking the fitting frames from the same start pose and
//    taking the mean over frames and cameras of
//        score = (1 - IoU(rendered model, observed mask)) + rms_weight * RMS_px.
//    Both terms matter: the directed chamfer RMS alone prefers a model that
//    is too thin (its contours fit inside the outline), the IoU alone is
//    coarse at low resolution.
//
// Units: pixels, metres. Frames: the tracker's (z-up world of the rig).
// Thread-safety: StaticObjectMask is a value without shared state;
// FitSubject is a pure function (it creates its own Tracker).
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "calib/camera.h"
#include "tracker/body_model.h"
#include "tracker/kinematics.h"
#include "tracker/tracker.h"

namespace conetrack::tracker {

struct StaticObjectOptions {
  double explain_margin_px = 3.0;  // foreground within this of the predicted body is the body's
  double min_fraction = 0.8;       // unexplained in at least this fraction of the frames: static object
  int min_area_px = 12;            // connected pieces smaller than this are dropped
  bool IsValid(std::string* error) const;
};

class StaticObjectMask {
 public:
  StaticObjectMask() = default;
  StaticObjectMask(int num_cameras, StaticObjectOptions options = {});

  // Counts, per pixel, whether observed[c] is foreground and unexplained by predicted[c]
  // (both CV_8UC1 0/255, one per camera, equal sizes per camera).
  void Accumulate(const std::vector<cv::Mat>& observed, const std::vector<cv::Mat>& predicted);
  // Thresholds the counts into the masks (may be called again after more Accumulate()).
  void Finish();
  void Clear();
  bool ready() const { return ready_; }
  int frames() const { return frames_; }
  int num_cameras() const { return static_cast<int>(counts_.size()); }
  // CV_8UC1 0/255 per camera (empty before Finish()).
  const cv::Mat& mask(int camera) const { return masks_.at(camera); }
  int area_px(int camera) const;
  // M_eff = (observed and not C) or (C and predicted), per camera. `out` may alias `observed`.
  // Without a mask (not ready) the observation is copied.
  void Apply(const std::vector<cv::Mat>& observed, const std::vector<cv::Mat>& predicted,
             std::vector<cv::Mat>* out) const;
  // The observed person alone: observed and not C (for evaluation: IoU against the body).
  void RemoveFrom(const std::vector<cv::Mat>& observed, std::vector<cv::Mat>* out) const;

 private:
  StaticObjectOptions options_;
  std::vector<cv::Mat> counts_;  // CV_16UC1
  std::vector<cv::Mat> masks_;
  int frames_ = 0;
  bool ready_ = false;
};

struct SubjectFitOptions {
  double min_scale = 0.80, max_scale = 1.20;  // overall scale search range
  int scale_steps = 9;                        // samples of the range (then a parabolic refinement)
  bool fit_parts = true;                      // per part-group lengths and radii after the scale
  double part_step = 0.10;                    // first step of the coordinate descent (relative)
  double min_part_step = 0.03;                // the descent halves the step down to this
  double max_part_change = 0.35;              // part scales stay within 1 +- this
  double rms_weight = 0.05;                   // score = (1 - IoU) + rms_weight * RMS_px
  // Per-part shape: the torso split into pelvis, abdomen and thorax, and for the groups in axes_groups the two
  // half-axes a (cone x: left-right for the trunk and head) and b (cone y: front-back) scaled separately, after
  // the length and the radius, in the same descent (a real subject's head / torso is not the model's ellipse).
  bool fit_axes = false;
  bool split_torso = true;  // with fit_axes: pelvis, abdomen and thorax as groups of their own
  double max_axis_change = 0.35;              // a and b scales stay within 1 +- this (on top of the radius)
  bool extend_moves = false;                  // an accepted step is repeated while the score keeps falling
  // Left and right parts as groups of their own ("l_thigh", "r_thigh") instead of one symmetric group ("thigh"):
  // for a body whose two sides differ (axes_groups then name the side's groups, e.g. "l_thigh").
  bool per_side = false;
  std::vector<std::string> axes_groups = {"head", "neck", "thorax", "abdomen", "pelvis", "thigh"};
  bool IsValid(std::string* error) const;
};

struct SubjectFitResult {
  BodyModel model;                 // the fitted model
  double scale = 1;                // overall scale applied to the base model
  // Per part group (e.g. "thigh", "torso"): name, length scale, radius scale (relative to the scaled model).
  struct Group {
    std::string name;
    std::vector<int> parts;
    double length_scale = 1, radius_scale = 1;
    double a_scale = 1, b_scale = 1;  // on top of radius_scale (SubjectFitOptions::fit_axes)
  };
  std::vector<Group> groups;
  double score_base = 0;           // score of the base model
  double score_scaled = 0;         // after the overall scale
  double score_final = 0;          // after the part groups
  double iou_final = 0, rms_final_px = 0;
  Pose pose;                       // the fitted pose of the first fitting frame
  int evaluations = 0;             // candidate models scored
  std::string log;                 // one line per accepted change
};

// Score of a model over a set of frames: a Tracker with `options` (no automatic
// re-initialisation) starts at `start` and tracks every frame set of `masks`
// (masks[frame][camera]). Returns the mean score (see above); *mean_iou, *mean_rms_px
// and *first_pose (the pose fitted on the first frame) when not null.
double ScoreSubjectModel(const BodyModel& model, const calib::Rig& rig, const TrackerOptions& options,
                         const Pose& start, const std::vector<std::vector<cv::Mat>>& masks, double rms_weight,
                         double* mean_iou = nullptr, double* mean_rms_px = nullptr, Pose* first_pose = nullptr);

// The symmetric part groups of a model whose parts are named like the default
// adult ("l_thigh"/"r_thigh" -> "thigh"; pelvis, abdomen and thorax -> "torso" unless split_torso); with
// per_side every left and right part is a group of its own.
std::vector<SubjectFitResult::Group> SubjectPartGroups(const BodyModel& model, bool split_torso = false,
                                                       bool per_side = false);

// Fits the overall scale (and the part groups) of `base` to the frames `masks`, starting at `start` (a pose
// of the base model that explains the first frame, e.g. from the automatic initialisation).
SubjectFitResult FitSubject(const BodyModel& base, const calib::Rig& rig, const TrackerOptions& options,
                            const Pose& start, const std::vector<std::vector<cv::Mat>>& masks,
                            const SubjectFitOptions& fit_options = {});

}  // namespace conetrack::tracker
