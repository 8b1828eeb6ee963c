// Automatic first-frame initialisation from silhouettes alone (paper, Fig. 9).
//
// Purpose: a starting pose for the tracker with no prior, that does not rely
// on a T-pose:
//  1. Root position: the least-squares intersection of the viewing rays
//     through the silhouettes' centroids (a visual-hull centroid), corrected
//     by the model's own centroid offset.
//  2. Root orientation: a search over init_heading_samples headings, each
//     refined by fitting the torso parts only (pelvis, abdomen, thorax: root
//     6 DOF + spine DOFs). The torso is nearly front/back symmetric, so the
//     best heading AND the best one about 180 degrees away are both kept.
//  3. For each of these two candidates, the limbs incrementally, chain by
//     chain (legs, arms, head), with only that chain's DOFs free, from
//     init_starts_per_chain starting configurations each; the start whose
//     fit best explains the silhouettes (fewest pixels of disagreement
//     between the predicted and observed silhouettes, all cameras) wins.
//  4. A final fit of all 54 parameters; the candidate with the smaller
//     silhouette disagreement wins. The two candidates are the two
//     left/right interpretations of the silhouettes (turning 180 degrees
//     swaps the sides), so the margin between them (swap_margin) tells how
//     well the sides are determined: the feet, knees and elbows bend one way
//     only and give it away; a small margin is reported, never silent.
//
// Units: metres, radians, pixels. Thread-safety: a per-thread workspace.
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "calib/camera.h"
#include "tracker/body_model.h"
#include "tracker/chamfer.h"
#include "tracker/kinematics.h"
#include "tracker/solver.h"
#include "tracker/tracker.h"

namespace conetrack::tracker {

struct InitResult {
  bool ok = false;
  std::string message;         // what failed, when !ok
  Pose pose;
  double rms_px = 0;
  int iterations = 0;          // LM iterations, all stages
  double disagreement = 0;     // fraction of silhouette pixels (union) where prediction and observation differ
  double swap_disagreement = 0;  // the same for the other (180-degree / side-swapped) candidate
  Pose swap_pose;              // that candidate
};

class Initializer {
 public:
  Initializer(const BodyModel& model, const calib::Rig& rig, const TrackerOptions& options);
  // masks: one CV_8UC1 per camera. Computes its own distance images (the silhouettes' boxes + margin).
  InitResult Run(const std::vector<cv::Mat>& masks);
  // Fraction of disagreeing pixels between the predicted silhouette of `pose` (parts where use[p], all when null)
  // and the observed masks of the last Run() / Prepare(), over all cameras.
  double Disagreement(const Pose& pose, const std::vector<bool>* use = nullptr);
  // Computes the distance images and subsampled masks of Run() without fitting.
  bool Prepare(const std::vector<cv::Mat>& masks, std::string* error);

 private:
  double FitChainFromStarts(const std::vector<int>& chain_parts, std::vector<bool>* placed, Pose* pose, int* iterations);
  LmSummary Fit(const std::vector<bool>& active, const std::vector<bool>& free, int max_iterations, Pose* pose);

  const BodyModel& model_;
  const calib::Rig& rig_;
  TrackerOptions options_;
  std::vector<DistanceImage> images_;
  std::vector<cv::Mat> observed_small_;  // subsampled observed masks (step kStep) inside rois_
  std::vector<cv::Rect> rois_;
  ContourFitProblem problem_;
  LmSolver lm_;
  KinematicsData fk_;
  PredictedSilhouettes silhouettes_;
  cv::Mat predicted_small_;
};

// The parts of each limb chain of the default topology (subtrees of the pelvis and thorax
// children), and the torso parts. Exposed for tests.
std::vector<int> TorsoParts(const BodyModel& model);
std::vector<std::vector<int>> LimbChains(const BodyModel& model);

}  // namespace conetrack::tracker
