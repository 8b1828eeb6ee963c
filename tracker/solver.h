// The chamfer fitting problem of one frame and its Levenberg-Marquardt solver
// (paper, section 5.3, eq. 60-61).
//
// ContourFitProblem: residuals D_j = chamfer distance (chamfer.h) at the
// predicted extremal-contour points x_j(Phi) of every active part in every
// camera (extremal_contour.h), stacked over all cameras. Each row of J_D is
// dD/dx . J_I (A + B) . J_H (eq. 55, 61). Because every point of a part
// shares that part's screw Jacobian J_H (kinematics.h), the normal equations
// are accumulated per part in screw space, M_p = sum w g g^T (6 x 6) with
// g = (dD/dx J_I (A + B))^T, and only then mapped to the 54 parameters:
// J^T J = sum_p J_H,p^T M_p J_H,p. Robust losses are applied by iteratively
// reweighted least squares (weights from the residuals at the linearisation
// point). Points hidden by the visibility test (visibility.h) are decided at
// the linearisation point (UpdateVisibility) and kept for the step's
// evaluation so that the costs compared by LM are consistent.
//
// Point layout: index ((camera * num_parts + part) * 2 + ruling) * S + sample,
// S = samples_per_ruling; rulings keep their identity across small pose
// changes (matched to the nearest theta of the last UpdateVisibility()).
//
// Reverse term (reverse_term.h; on when options.reverse_weight > 0 and observed outline samples are given by
// SetObservedOutlines): at every UpdateVisibility each observed outline sample q_k is matched to the nearest
// visible predicted outline (the rulings through their ends and samples, and kCapPoints points on each end-cap
// ellipse) and the match (vertex v, frozen unit normal n_k) is kept until the next update, adding
//   1/2 s sum_k rho(r_k),  r_k = n_k . (q_k - x_v(Phi)),  dr_k/dPhi = -n_k^T J_I (A + B) J_H,
// accumulated in the same per-part screw-space normal matrices as the forward rows. The scale
//   s = reverse_weight * N_f / N_q
// (N_f: visible forward points inside the distance images, N_q: observed samples of all cameras, matched or not,
// both counted at the update and frozen with the matches) weights one observed sample like one predicted point
// at reverse_weight 1, whatever the sampling densities; dividing by all samples rather than the matched ones keeps
// a few surviving matches from being blown up when most are rejected. Matches to parts that are not active
// (coarse-to-fine torso stage) absorb their samples but add nothing.
//
// LmSolver: dense Levenberg-Marquardt (Marquardt's diagonal scaling, Nielsen's
// damping update, as Ceres' TinySolver) over the 54 pose parameters with
// Pose::Plus as the update and joint limits enforced by projection
// (Pose::ClampToLimits) after every step. Parameters not marked free are held.
// All buffers are preallocated: no allocation while solving.
//
// Units: pixels (residuals), radians and metres (parameters).
// Thread-safety: both classes are per-thread workspaces.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <vector>

#include "calib/camera.h"
#include "tracker/body_model.h"
#include "tracker/chamfer.h"
#include "tracker/kinematics.h"
#include "tracker/reverse_term.h"
#include "tracker/tracker.h"
#include "tracker/visibility.h"

namespace conetrack::tracker {

struct ContourFitOptions {
  bool use_sliding = true;
  bool visibility = true;
  double visibility_margin_px = 2.0;  // hidden when inside or within this distance of another part's silhouette
  int samples_per_ruling = 8;
  RobustLoss robust_loss = RobustLoss::kHuber;
  double robust_cap_px = 8.0;
  // Reverse (observed-outline-to-model) term: weight (0: off) and the outlier cap of a match (px).
  double reverse_weight = 0;
  double reverse_max_distance_px = 10.0;
};

// The contour-fit settings of a tracker's options (sliding term, visibility test, sampling, robust loss).
ContourFitOptions ContourFitOptionsFrom(const TrackerOptions& options);

// Robust loss rho(r) (so that the cost is 1/2 sum rho) and its IRLS weight rho'(r) / (2 r); c is the loss's scale.
inline double RobustRho(RobustLoss loss, double c, double r, double* w) {  // inline: once per residual
  const double a = std::abs(r);
  switch (loss) {
    case RobustLoss::kNone:
      *w = 1;
      return r * r;
    case RobustLoss::kHuber:
      if (a <= c) {
        *w = 1;
        return r * r;
      }
      *w = c / a;
      return 2 * c * a - c * c;
    case RobustLoss::kCauchy: {
      const double q = r * r / (c * c);
      *w = 1.0 / (1.0 + q);
      return c * c * std::log1p(q);
    }
    case RobustLoss::kTruncated:
      if (a <= c) {
        *w = 1;
        return r * r;
      }
      *w = 0;
      return c * c;
  }
  *w = 1;
  return r * r;
}

struct FitStats {
  double cost = 0;                         // 1/2 sum rho(D_j) (+ the reverse cost when on)
  double rms_px = 0;                       // RMS of D_j over visible points inside the distance images
  std::vector<double> rms_px_per_camera;
  int num_points = 0;                      // visible points inside the distance images
  int num_hidden = 0;                      // dropped by the visibility test
  int num_outside = 0;                     // outside the distance images (cost = rho(outside_value))
  // Reverse term (zero when off): its cost 1/2 s sum rho(r_k), the RMS of r_k over the evaluated matches (px),
  // the matches evaluated (active parts, projecting), the observed samples and those beyond the cap at the
  // last visibility update.
  double reverse_cost = 0;
  double reverse_rms_px = 0;
  int num_reverse_matches = 0;
  int num_reverse_samples = 0;
  int num_reverse_rejected = 0;
};

class ContourFitProblem {
 public:
  ContourFitProblem(const BodyModel& model, const calib::Rig& rig);

  ContourFitOptions options;
  std::vector<bool> active_parts;  // parts whose points enter the cost (default: all)
  std::vector<bool> occluders;     // parts that hide others in the visibility test (default: all)

  void SetDistanceImages(const std::vector<DistanceImage>* images) { images_ = images; }
  // Observed outline samples per camera (SampleObservedOutline) for the reverse term; null (default): no reverse
  // term whatever options.reverse_weight. Takes effect at the next UpdateVisibility.
  void SetObservedOutlines(const std::vector<std::vector<Eigen::Vector2d>>* samples) { outlines_ = samples; }
  // Recomputes the predicted silhouettes and the hidden flags at `pose`.
  void UpdateVisibility(const Pose& pose);
  // The predicted silhouettes at `pose` (silhouettes()), as UpdateVisibility computes them; the next
  // UpdateVisibility at exactly this pose (every parameter bitwise equal) reuses them instead of computing them
  // again (the tracker takes its distance-transform box from them, then fits from that pose).
  void ComputeSilhouettes(const Pose& pose);
  void ClearVisibility();  // no point hidden
  // Cost (and stats) at pose; with_jacobian also fills jtj() and jtr() (54 x 54, 54).
  double Evaluate(const Pose& pose, bool with_jacobian, FitStats* stats = nullptr);
  const Eigen::MatrixXd& jtj() const { return jtj_; }
  const Eigen::VectorXd& jtr() const { return jtr_; }

  // Raw residuals D_j in the point layout (0 where invalid) and, if J is not null, the dense analytic
  // Jacobian dD_j / dPhi (rows of invalid points are zero). valid[j] tells which points exist.
  void Residuals(const Pose& pose, Eigen::VectorXd* r, Eigen::MatrixXd* J, std::vector<char>* valid);
  int num_points_max() const { return static_cast<int>(hidden_.size()); }
  // The reverse residuals r_k (unscaled, one per frozen match, 0 where invalid) and, if J is not null, their dense
  // analytic Jacobian; valid[k]: the match's part is active and its point projects.
  void ReverseResiduals(const Pose& pose, Eigen::VectorXd* r, Eigen::MatrixXd* J, std::vector<char>* valid);
  bool reverse_on() const { return reverse_scale_ > 0; }  // the reverse term enters the cost until the next update
  double reverse_scale() const { return reverse_scale_; }  // s (above)
  const ReverseMatcher& reverse_matcher() const { return matcher_; }

  const PredictedSilhouettes& silhouettes() const { return silhouettes_; }
  const BodyModel& model() const { return model_; }
  const calib::Rig& rig() const { return rig_; }
  const KinematicsData& fk() const { return fk_; }

 private:
  int RulingIndex(int cam, int part) const { return (cam * model_.num_parts() + part) * 2; }
  // Calls fn(camera, part, ruling, k, theta, pixel, d pixel / d screw) for the contour points of the active parts
  // (all parts when all_parts), ruling = RulingIndex + r; k = 0 .. S - 1 the samples, and with ends also k = -1
  // (z1) and k = S (z2); with ends_matched_only only the ends that have frozen reverse matches. With skip_hidden
  // the samples the last visibility update hid are skipped unless they have reverse matches (with_ends): they
  // add nothing to the cost, and their pixels and Jacobians are not computed; skipped_hidden_ counts them.
  template <typename PointFn>
  void ForEachPoint(const Pose& pose, bool with_jacobian, bool with_ends, bool all_parts, PointFn&& fn,
                    bool ends_matched_only = false, bool skip_hidden = false);
  // Reverse point layout, per (camera, part): 2 rulings of S + 2 points (k = -1 .. S), then 2 caps of kCapPoints.
  static constexpr int kCapPoints = 16;
  static constexpr double kReverseMarginPx = 0.5;  // a reverse point is hidden when inside another part by more
  int ReverseStride() const { return 2 * (options.samples_per_ruling + 2) + 2 * kCapPoints; }
  int ReverseIndex(int ruling, int k) const {
    return (ruling / 2) * ReverseStride() + (ruling % 2) * (options.samples_per_ruling + 2) + k + 1;
  }
  int CapIndex(int cam, int part, int cap, int m) const {
    return (cam * model_.num_parts() + part) * ReverseStride() + 2 * (options.samples_per_ruling + 2) +
           cap * kCapPoints + m;
  }
  // Calls fn(camera, part, index, pixel, d pixel / d screw) for the end-cap points (rigid: no sliding) of the active
  // parts (all when all_parts), only those with reverse matches when only_matched. Uses fk_ as it is; the
  // Jacobian is filled only with_jacobian.
  template <typename CapFn>
  void ForEachCapPoint(bool with_jacobian, bool all_parts, bool only_matched, CapFn&& fn);

  const BodyModel& model_;
  const calib::Rig& rig_;
  const std::vector<DistanceImage>* images_ = nullptr;
  KinematicsData fk_;
  PredictedSilhouettes silhouettes_;
  Pose silhouettes_pose_;             // the pose silhouettes_ were computed at, when silhouettes_current_
  bool silhouettes_current_ = false;
  void EnsureSilhouettes(const Pose& pose);  // silhouettes_ at pose (fk_ must already hold it)
  std::vector<std::vector<int>> part_params_;  // parameters moving each part
  std::vector<char> hidden_;                   // per point
  std::vector<double> ruling_theta_;           // per (cam, part, ruling), at the last UpdateVisibility
  std::vector<char> ruling_theta_valid_;
  std::vector<Eigen::Matrix<double, 6, 6>> M_;  // per part, screw-space normal matrix
  std::vector<Eigen::Matrix<double, 6, 1>> b_;
  Eigen::MatrixXd jtj_, T_;
  Eigen::VectorXd jtr_;
  std::vector<double> cam_sum_sq_;
  std::vector<int> cam_count_;
  const std::vector<std::vector<Eigen::Vector2d>>* outlines_ = nullptr;
  ReverseMatcher matcher_;
  double reverse_scale_ = 0;
  std::vector<Eigen::Vector3d> cap_world_;  // ForEachCapPoint: per (part, cap, m) its world point, when computed
  std::vector<char> cap_world_done_;
  std::vector<Eigen::Isometry3d> world_from_cone_;  // ForEachPoint: per part, at its pose
  int skipped_hidden_ = 0;                           // ForEachPoint with skip_hidden: the samples skipped
};

struct LmOptions {
  int max_iterations = 20;
  double function_tolerance = 1e-4;  // relative cost decrease
  double step_tolerance = 1e-4;      // |dx| (rad, m)
  double initial_lambda = 1e-4;
  bool update_visibility_each_step = true;
  int max_visibility_updates = -1;       // with the above: at most this many updates after accepted steps (-1: all)
  // > 0: an accepted step whose predicted RMS effect on the residuals, sqrt(dx^T H dx / N) (px; H and N as for
  // stop_displacement_px), exceeds this updates the visibility (and re-matches the reverse term) even when
  // max_visibility_updates are used up: matches made far from the solution are refreshed while the fit still
  // moves a lot, and frozen once the steps are small. 0: the count alone decides.
  double visibility_update_displacement_px = 0;
  bool update_visibility_at_start = true;  // false when the caller has just called UpdateVisibility(*pose)
  // Weak prior 1/2 w |lambda - lambda_start|^2 on the joint angles (px^2 / rad^2): holds the DOFs that the
  // silhouettes do not observe (e.g. the twist of a round limb) at their previous value; negligible for the
  // others (a visible limb's J^T J diagonal is ~1e4-1e5 px^2 / rad^2).
  double prior_weight = 100.0;
  double max_step_rad = 0.25;  // the largest change of one parameter in one step (m for translations)
  // Marquardt damping lambda * max(diag(J^T J)_j, diagonal_floor): the floor (px^2 / rad^2) keeps weakly observed
  // DOFs (twists of round limbs) from taking huge Gauss-Newton steps along near-null directions.
  double diagonal_floor = 1e-6;
  double min_lambda = 0;  // lambda never drops below this
  // Per joint DOF: weight (px^2 / rad^2) of a pull towards 0 (the model's zero pose); empty = none.
  std::vector<double> rest_prior;
  // > 0: the rest prior of each DOF is scaled by s / (s + H_jj), s this value (px^2 / rad^2) and H_jj the DOF's
  // data-term J^T J diagonal at the start pose (fixed for the solve): full strength on the DOFs the silhouettes
  // do not observe (twists of round limbs, redundant clavicle / shoulder DOFs), negligible on well observed ones.
  double rest_prior_observed_px2 = 0;
  // Soft joint limits. Per joint DOF: weight w (px^2 / rad^2) of a penalty 1/2 w (lambda - e)^2 while the angle
  // lambda lies in the outer soft_limit_margin fraction of its range [lo, hi] (e = lo + m (hi - lo) or
  // hi - m (hi - lo)); 0 inside. Empty: none. The tracker puts it on the twists (TrackerOptions::
  // twist_soft_limit_weight): their silhouettes are nearly symmetric under a half turn, and the data alone lets a
  // forearm + hand twist slide into the mirrored solution, held only by the hard limit.
  std::vector<double> soft_limit;
  double soft_limit_margin = 0.2;
  // Extrapolating line search: after an accepted step dx whose gain ratio rho exceeds 1 (the true cost fell more
  // than the Gauss-Newton model predicted, i.e. the step was too short), the parabola through cost(0), the
  // slope g.dx at 0 and cost(1) along dx is minimised, alpha* = -s / (2 (f1 - f0 - s)), s = g.dx (= 1 / (2 - rho)
  // for an undamped step), clamped to [1, extrapolation_max] and to max_step_rad; pose + alpha* dx is evaluated
  // (one cost evaluation, no Jacobian, same hidden points) and kept when it is lower. <= 1 disables it.
  double extrapolation_max = 0;
  double extrapolation_min_rho = 1.0;  // extrapolate only after steps with a gain ratio above this
  double extrapolation_max_extra_rad = 1e9;  // (alpha - 1) max|dx| <= this (rad, m): no long jumps on big steps
  // > 0: stop after an accepted step whose predicted effect on the residuals is below this RMS (px):
  // sqrt(dx^T H dx / N), H the data term's J^T W J at the linearisation point, N the visible points, AND whose
  // largest joint-angle change is below stop_joint_step_rad. This replaces the relative-cost test
  // (function_tolerance) after accepted steps; 0: relative-cost test only.
  double stop_displacement_px = 0;
  double stop_joint_step_rad = 0.002;
  // Record FitStats::rms_px after every iteration in LmSummary::rms_px_history (diagnostics; off by default).
  bool record_rms_history = false;
};

struct LmSummary {
  int iterations = 0;    // steps attempted (each one solve of the normal equations)
  int evaluations = 0;   // cost evaluations
  double initial_cost = 0, final_cost = 0;
  double initial_rms_px = 0;  // FitStats::rms_px at the start pose
  int extrapolations = 0;     // accepted extrapolated steps (LmOptions::extrapolation_max)
  bool converged = false;
  // With LmOptions::record_rms_history: rms_px after iterations 1, 2, ... (the start's is initial_rms_px).
  std::vector<double> rms_px_history;
};

// The signed excess of angle_rad over the soft zone of LmOptions::soft_limit: angle - (lo + m (hi - lo)) below
// it, angle - (hi - m (hi - lo)) above it, 0 inside (rad; m = margin).
double SoftLimitExcess(const Dof& dof, double margin, double angle_rad);

class LmSolver {
 public:
  explicit LmSolver(int num_params);
  // free_params: size num_params, or empty for all free.
  // final_stats (optional): the fit statistics at the returned pose (no extra evaluation).
  LmSummary Solve(ContourFitProblem* problem, const LmOptions& options, const std::vector<bool>& free_params, Pose* pose,
                  FitStats* final_stats = nullptr);

 private:
  int n_;
  Eigen::MatrixXd A_, jtj_;
  Eigen::VectorXd g_, dx_, rhs_;
  std::vector<double> rest_w_;  // the rest prior weights of the current solve
  Eigen::LLT<Eigen::MatrixXd> llt_;
  Pose candidate_, start_, extrapolated_;
  FitStats stats_, candidate_stats_;
};

}  // namespace conetrack::tracker
