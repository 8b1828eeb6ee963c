// Test support: the finite-difference side of the pose-Jacobian checks (tracker_chamfer_test,
// tracker_reverse_term_test), kept in one place so that every check perturbs the pose the same way.
//
// RelativeJacobianErrors compares an analytic Jacobian J (rows: residuals, columns: the 54 pose parameters in
// Pose::Plus order, rad and m) with central differences of the same residual function, r(Pose::Plus(pose, +-e
// along parameter j)), and returns |J_i - fd_i| / |J_i| for every row i that is valid at the pose and at all
// 2 x 54 perturbed poses (a contour point that changes visibility or match in between is skipped) and whose
// analytic row is not negligible (|J_i| >= min_row_norm). Header-only, no state: thread-safe.
#ifndef CONETRACK_TRACKER_POSE_JACOBIAN_CHECK_H_
#define CONETRACK_TRACKER_POSE_JACOBIAN_CHECK_H_

#include <Eigen/Core>
#include <vector>

#include "tracker/kinematics.h"

namespace conetrack::tracker {

// residuals(q, &r, &J_or_null, &valid) fills the residual vector at pose q (and the Jacobian when asked);
// its row count must not depend on q (frozen visibility / matches).
template <class ResidualFn>
std::vector<double> RelativeJacobianErrors(const Pose& pose, ResidualFn residuals, double e = 1e-6,
                                           double min_row_norm = 1e-2) {
  Eigen::VectorXd r, rp, rm;
  Eigen::MatrixXd J;
  std::vector<char> ok, vp, vm;
  residuals(pose, &r, &J, &ok);
  const int n = static_cast<int>(J.cols());
  Eigen::MatrixXd fd = Eigen::MatrixXd::Zero(r.size(), n);
  for (int j = 0; j < n; ++j) {
    Pose qp = pose, qm = pose;
    Eigen::VectorXd d = Eigen::VectorXd::Zero(n);
    d[j] = e;
    qp.Plus(d);
    qm.Plus(-d);
    residuals(qp, &rp, nullptr, &vp);
    residuals(qm, &rm, nullptr, &vm);
    fd.col(j) = (rp - rm) / (2 * e);
    for (size_t i = 0; i < ok.size(); ++i) ok[i] = ok[i] && vp[i] && vm[i];
  }
  std::vector<double> rel;
  for (int i = 0; i < r.size(); ++i)
    if (ok[i] && J.row(i).norm() >= min_row_norm) rel.push_back((J.row(i) - fd.row(i)).norm() / J.row(i).norm());
  return rel;
}

}  // namespace conetrack::tracker

#endif  // CONETRACK_TRACKER_POSE_JACOBIAN_CHECK_H_
