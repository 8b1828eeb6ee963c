#include "tracker/solver.h"

#include <gtest/gtest.h>

#include "calib/synthetic_rig.h"
#include "tracker/render.h"

namespace conetrack::tracker {
namespace {

// The normal equations accumulated in screw space per part (ContourFitProblem::Evaluate: J^T W J and J^T W r,
// W the robust IRLS weights) equal those formed from the dense analytic Jacobian (Residuals(), which the
// finite-difference tests check), at a pose away from the truth where some points are beyond the Huber cap.
TEST(ContourFitProblem, ScrewSpaceNormalEquationsMatchTheDenseJacobian) {
  const BodyModel model = BodyModel::DefaultAdult();
  const calib::Rig rig = calib::MakeRingRig();
  Pose truth = Pose::Zero(model);
  truth.joint_angles_rad[model.DofIndex("r_upperarm.abd")] = -0.6;
  truth.joint_angles_rad[model.DofIndex("l_forearm.flex")] = 0.8;
  truth.joint_angles_rad[model.DofIndex("r_thigh.flex")] = 0.4;
  KinematicsData fk(model);
  ForwardKinematics(model, truth, &fk, false);
  std::vector<cv::Mat> masks(rig.cameras.size());
  std::vector<DistanceImage> images(rig.cameras.size());
  for (size_t c = 0; c < rig.cameras.size(); ++c) {
    RenderSilhouette(model, fk, rig.cameras[c], &masks[c]);
    images[c].Compute(masks[c], cv::Rect(), true);
  }
  ContourFitProblem problem(model, rig);
  problem.SetDistanceImages(&images);
  for (const double cap : {8.0, 2.0}) {
    problem.options.robust_cap_px = cap;
    Pose pose = truth;
    Eigen::VectorXd delta = Eigen::VectorXd::Zero(model.num_params());
    for (int j = 0; j < model.num_params(); ++j) delta[j] = 0.03 * std::sin(1.7 * j + 0.3);
    pose.Plus(delta);
    problem.UpdateVisibility(pose);
    FitStats st;
    problem.Evaluate(pose, true, &st);
    const Eigen::MatrixXd H = problem.jtj();
    const Eigen::VectorXd g = problem.jtr();
    Eigen::VectorXd r;
    Eigen::MatrixXd J;
    std::vector<char> valid;
    problem.Residuals(pose, &r, &J, &valid);
    Eigen::MatrixXd H2 = Eigen::MatrixXd::Zero(model.num_params(), model.num_params());
    Eigen::VectorXd g2 = Eigen::VectorXd::Zero(model.num_params());
    int n = 0, capped = 0;
    for (int i = 0; i < r.size(); ++i) {
      if (!valid[i]) continue;
      double w;
      RobustRho(problem.options.robust_loss, cap, r[i], &w);
      H2 += w * J.row(i).transpose() * J.row(i);
      g2 += w * r[i] * J.row(i).transpose();
      ++n;
      capped += w < 1;
    }
    std::printf("cap %.0f px: %d points (%d beyond the cap), |H - H2| / |H2| = %.2e, |g - g2| / |g2| = %.2e, "
                "H(0,0) %.4g vs %.4g\n",
                cap, n, capped, (H - H2).norm() / H2.norm(), (g - g2).norm() / g2.norm(), H(0, 0), H2(0, 0));
    EXPECT_EQ(n, st.num_points);
    EXPECT_LT((H - H2).norm(), 1e-9 * H2.norm());
    EXPECT_LT((g - g2).norm(), 1e-9 * g2.norm());
    if (cap < 3) {
      EXPECT_GT(capped, 0);
    }
  }
}

}  // namespace
}  // namespace conetrack::tracker
