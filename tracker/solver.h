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
#include <vector>

#include "calib/camera.h"
#include "tracker/body_model.h"
#include "tracker/chamfer.h"
#include "tracker/kinematics.h"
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
};

// The contour-fit settings of a tracker's options (sliding term, visibility test, sampling, robust loss).
ContourFitOptions ContourFitOptionsFrom(const TrackerOptions& options);

// Robust loss rho(r) (so that the cost is 1/2 sum rho) and its IRLS weight rho'(r) / (2 r).
double RobustRho(RobustLoss loss, double cap, double r, double* weight);

struct FitStats {
  double cost = 0;                         // 1/2 sum rho(D_j)
  double rms_px = 0;                       // RMS of D_j over visible points inside the distance images
  std::vector<double> rms_px_per_camera;
  int num_points = 0;                      // visible points inside the distance images
  int num_hidden = 0;                      // dropped by the visibility test
  int num_outside = 0;                     // outside the distance images (cost = rho(outside_value))
};

class ContourFitProblem {
 public:
  ContourFitProblem(const BodyModel& model, const calib::Rig& rig);

  ContourFitOptions options;
  std::vector<bool> active_parts;  // parts whose points enter the cost (default: all)
  std::vector<bool> occluders;     // parts that hide others in the visibility test (default: all)

  void SetDistanceImages(const std::vector<DistanceImage>* images) { images_ = images; }
  // Recomputes the predicted silhouettes and the hidden flags at `pose`.
  void UpdateVisibility(const Pose& pose);
  void ClearVisibility();  // no point hidden
  // Cost (and stats) at pose; with_jacobian also fills jtj() and jtr() (54 x 54, 54).
  double Evaluate(const Pose& pose, bool with_jacobian, FitStats* stats = nullptr);
  const Eigen::MatrixXd& jtj() const { return jtj_; }
  const Eigen::VectorXd& jtr() const { return jtr_; }

  // Raw residuals D_j in the point layout (0 where invalid) and, if J is not null, the dense analytic
  // Jacobian dD_j / dPhi (rows of invalid points are zero). valid[j] tells which points exist.
  void Residuals(const Pose& pose, Eigen::VectorXd* r, Eigen::MatrixXd* J, std::vector<char>* valid);
  int num_points_max() const { return static_cast<int>(hidden_.size()); }

  const PredictedSilhouettes& silhouettes() const { return silhouettes_; }
  const BodyModel& model() const { return model_; }
  const calib::Rig& rig() const { return rig_; }
  const KinematicsData& fk() const { return fk_; }

 private:
  int RulingIndex(int cam, int part) const { return (cam * model_.num_parts() + part) * 2; }
  template <typename PointFn>
  void ForEachPoint(const Pose& pose, bool with_jacobian, PointFn&& fn);

  const BodyModel& model_;
  const calib::Rig& rig_;
  const std::vector<DistanceImage>* images_ = nullptr;
  KinematicsData fk_;
  PredictedSilhouettes silhouettes_;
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
};

struct LmOptions {
  int max_iterations = 20;
  double function_tolerance = 1e-4;  // relative cost decrease
  double step_tolerance = 1e-4;      // |dx| (rad, m)
  double initial_lambda = 1e-4;
  bool update_visibility_each_step = true;
  int max_visibility_updates = -1;       // with the above: at most this many updates after accepted steps (-1: all)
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
};

struct LmSummary {
  int iterations = 0;    // steps attempted (each one solve of the normal equations)
  int evaluations = 0;   // cost evaluations
  double initial_cost = 0, final_cost = 0;
  double initial_rms_px = 0;  // FitStats::rms_px at the start pose
  int extrapolations = 0;     // accepted extrapolated steps (LmOptions::extrapolation_max)
  bool converged = false;
};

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
