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
//     best heading AND the best one about 180 degrees away are both kept,
//     and further headings more than 60 degrees from those kept, up to
//     init_heading_candidates in all.
//  3. For each of these candidates, the limbs incrementally, chain by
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
//     Before each final fit, each left/right pair of chains is also tried
//     swapped and mirrored (TryMirroredPairs: legs placed one after the
//     other can take each other's silhouettes in a stride).
//     After the final fit, the candidate's two least supported chains
//     (ChainSupport) are re-fitted from every start, as in Recover(), and
//     all 54 parameters again; kept when the disagreement drops.
//     Optionally (init_twist_alternatives) each forearm is then re-fitted from its
//     twist moved by +-60 / +-90 degrees with the hand flexion negated
//     (TryTwistAlternatives), kept on the same margin.
//  5. The winner's forearm twists: of the pose, its mirrored twist branch and a start at twist 0, re-fitted,
//     the smallest twist among the equally good fits (PreferSmallTwist; TrackerOptions::init_prefer_small_twist).
//
// The twist soft limits of the tracking (TrackerOptions::twist_soft_limit_weight) enter its fits only as
// TrackerOptions::twist_soft_limit_init says (default: none).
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
  // Recovery from a fit that leaves observed silhouette unexplained (tracker.h, coverage test): starting from
  // `pose`, the two limb chains least supported by the observation (ChainSupport) are re-fitted (the rest of the
  // body held, all parts occluding) from their current configuration and every init start; then the least
  // supported chain and its left/right partner are tried swapped (each takes the other's configuration,
  // mirrored, and both are refitted); each change is kept only when it lowers the silhouette disagreement.
  // A final 54-DOF fit follows. InitResult::disagreement is that of the result, and
  // swap_disagreement that of `pose` itself (the score to beat).
  InitResult Recover(const std::vector<cv::Mat>& masks, const Pose& pose);
  // The mirror image of the left/right chain pair (a, b) of LimbChains(): a takes b's joint angles and b takes
  // a's, reflected through the sagittal plane (x): angles about x are kept, about y and z negated.
  // Returns false (pose unchanged) when the chains are not mirror images of each other.
  bool SwapMirrored(const std::vector<int>& a, const std::vector<int>& b, Pose* pose) const;
  // Twist-ambiguity guard (TrackerOptions::init_twist_alternatives; Run() calls it after the least-supported
  // re-fit): for each limb chain holding a forearm, starts with that forearm's twist moved by +-60 / +-90 degrees
  // (clamped to its limits) and the hand flexion negated; each is re-fitted (that chain's DOFs only, then all
  // parameters) and kept only when its whole-frame disagreement is below both that of *pose and that of *pose
  // given the same two re-fits, by init_twist_margin (0.01). Uses the masks
  // of the last Prepare() / Run(). Returns the disagreement of *pose on return.
  double TryTwistAlternatives(Pose* pose, int* iterations);
  // Twist-branch choice (TrackerOptions::init_prefer_small_twist; Run() calls it on the winning candidate): a flat
  // hand turned by half a turn about its bone, with its other DOFs negated, casts the same silhouettes, and the
  // forearm is nearly round, so the forearm twist theta has a mirrored solution near theta -+ 180 deg (held at a
  // limit). For each forearm the chain and then all parameters are re-fitted from the pose itself, from the
  // mirrored start (theta - 180 sign(theta) clamped, the DOFs of the parts it carries negated) and from theta = 0
  // with those DOFs at 0. Each candidate (these three and the pose as it is) is scored by its contour RMS with the
  // tracking's twist soft limits (TrackerOptions::twist_soft_limit_weight) added, sqrt((sum D^2 + sum w e^2) / n).
  // Of the candidates whose score is within init_twist_rms_tolerance (relative) and whose disagreement is within
  // init_twist_disagreement_tolerance (absolute) of the best, the one of smallest |theta| sets the branch (the
  // candidates within 60 deg of it); in that branch the pose's own fit (as is or re-fitted) is kept when it is
  // there, else the lowest score. When no candidate is within both tolerances, the pose's own fit of the lower
  // disagreement. The anatomical pronation range is about +-90 deg from the neutral zero, so the true branch is
  // the smaller twist. Uses the masks of the last Prepare() / Run(). Returns the disagreement of *pose on return.
  double PreferSmallTwist(Pose* pose, int* iterations);

 private:
  // keep_current: the chain's configuration in *pose is one of the starts (recovery).
  double FitChainFromStarts(const std::vector<int>& chain_parts, std::vector<bool>* placed, Pose* pose, int* iterations,
                            bool keep_current = false);
  // Tries the mirrored (swapped) configuration of each left/right pair of limb chains (legs, arms), refitting
  // both chains of the pair; keeps it when the disagreement (parts `active`) drops. Returns the disagreement.
  double TryMirroredPairs(const std::vector<bool>& active, Pose* pose, int* iterations);
  // Re-fits the `count` chains of lowest ChainSupport from every start (keeping the current configuration as
  // one), then all 54 parameters; keeps the result when the disagreement drops. Returns the disagreement.
  double RefitLeastSupported(const std::vector<std::vector<int>>& chains, int count, Pose* pose, int* iterations);
  // Chamfer statistics of `pose`, all parts active and occluding; ContourRms: their robust RMS (px).
  FitStats ContourStats(const Pose& pose);
  double ContourRms(const Pose& pose);
  // The twist re-fits: the parameters `free` (a chain) for 15 iterations with every start's cheaper fits
  // (recovering_), then all parameters for 20. Returns the LM iterations.
  int RefitChainThenAll(const std::vector<bool>& free, Pose* pose);
  LmSummary Fit(const std::vector<bool>& active, const std::vector<bool>& free, int max_iterations, Pose* pose);
  // Indices into `chains`, least supported (ChainSupport at `pose`) first.
  std::vector<int> ChainsBySupport(const Pose& pose, const std::vector<std::vector<int>>& chains);
  // Free parameters: the joint DOFs of the parts of chains a and b.
  std::vector<bool> ChainPairDofs(const std::vector<int>& a, const std::vector<int>& b) const;

 public:
  // Per chain of `chains`: the fraction of its predicted pixels (all cameras) that are observed foreground and
  // covered by no other part. Near 0 for a limb folded into the torso or lying on another limb (Recover() re-fits
  // the least supported chains first). Uses the masks of the last Prepare().
  std::vector<double> ChainSupport(const Pose& pose, const std::vector<std::vector<int>>& chains);

 private:
  bool recovering_ = false;              // Recover(): all starts, cheaper fits (see Fit)
  std::vector<cv::Mat> chain_small_;

  const BodyModel& model_;
  const calib::Rig& rig_;
  TrackerOptions options_;
  std::vector<double> twist_soft_limit_;  // LmOptions::soft_limit of every fit (TwistSoftLimitWeights)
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
