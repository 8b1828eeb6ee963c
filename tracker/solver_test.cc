#include "tracker/solver.h"

#include <gtest/gtest.h>

#include "calib/synthetic_rig.h"
#include "tracker/render.h"
#include "tracker/reverse_term.h"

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

// A clean frame and a start pose a few degrees off it, with the distance images (and the observed outline
// samples of the reverse term) set up.
struct PerturbedFrame {
  BodyModel model = BodyModel::DefaultAdult();
  calib::Rig rig = calib::MakeRingRig();
  std::vector<DistanceImage> images;
  std::vector<std::vector<Eigen::Vector2d>> outlines;
  Pose truth, start;
  explicit PerturbedFrame(double l_forearm_twist_rad = 0) {
    truth = Pose::Zero(model);
    truth.joint_angles_rad[model.DofIndex("l_forearm.twist")] = l_forearm_twist_rad;
    truth.joint_angles_rad[model.DofIndex("r_upperarm.abd")] = -0.6;
    truth.joint_angles_rad[model.DofIndex("l_forearm.flex")] = 0.8;
    truth.joint_angles_rad[model.DofIndex("r_thigh.flex")] = 0.4;
    truth.joint_angles_rad[model.DofIndex("abdomen.flex")] = 0.2;
    KinematicsData fk(model);
    ForwardKinematics(model, truth, &fk, false);
    images.resize(rig.cameras.size());
    outlines.resize(rig.cameras.size());
    for (size_t c = 0; c < rig.cameras.size(); ++c) {
      cv::Mat mask;
      RenderSilhouette(model, fk, rig.cameras[c], &mask);
      images[c].Compute(mask, cv::Rect(), true);
      SampleObservedOutline(mask, cv::Rect(), 3, &outlines[c]);
    }
    start = truth;
    Eigen::VectorXd delta = Eigen::VectorXd::Zero(model.num_params());
    for (int j = 0; j < model.num_params(); ++j) delta[j] = 0.04 * std::sin(2.3 * j + 0.7);
    delta.segment<3>(3) *= 0.5;  // 2 cm
    start.Plus(delta);
    start.ClampToLimits(model);
  }
};

// ComputeSilhouettes lets the next UpdateVisibility at the same pose reuse the silhouettes (the tracker's box
// before its fit): the costs, normal equations and hidden points are those of a problem that computed everything
// itself, at that pose and, after a pose one joint 1e-3 rad away, at the new one (no stale reuse).
TEST(ContourFitProblem, PrecomputedSilhouettesGiveTheSameFitAsUpdateVisibility) {
  const PerturbedFrame f;
  const BodyModel& model = f.model;
  const calib::Rig& rig = f.rig;
  auto make = [&](ContourFitProblem* p) {
    p->options.reverse_weight = 1.0;
    p->SetDistanceImages(&f.images);
    p->SetObservedOutlines(&f.outlines);
  };
  ContourFitProblem reused(model, rig);
  make(&reused);
  const Pose a = f.start;
  Pose b = a;
  b.joint_angles_rad[model.DofIndex("r_upperarm.abd")] += 1e-3;
  // `reused` after its UpdateVisibility at pose against a new problem that computes everything there.
  auto same = [&](const Pose& pose, const char* what) -> int {
    ContourFitProblem fresh(model, rig);
    make(&fresh);
    fresh.UpdateVisibility(pose);
    FitStats sr, sf;
    const double cr = reused.Evaluate(pose, true, &sr), cf = fresh.Evaluate(pose, true, &sf);
    EXPECT_EQ(cr, cf) << what;
    EXPECT_EQ(sr.num_hidden, sf.num_hidden) << what;
    EXPECT_EQ(sr.num_reverse_matches, sf.num_reverse_matches) << what;
    EXPECT_TRUE(reused.jtj() == fresh.jtj()) << what;
    int differ = 0;
    for (size_t c = 0; c < rig.cameras.size(); ++c)
      for (int p = 0; p < model.num_parts(); ++p) {
        const ConvexPolygon& x = reused.silhouettes().PartPolygon(static_cast<int>(c), p);
        const ConvexPolygon& y = fresh.silhouettes().PartPolygon(static_cast<int>(c), p);
        differ += x.num_vertices != y.num_vertices;
        for (int v = 0; v < std::min(x.num_vertices, y.num_vertices); ++v) differ += !(x.vertices[v] == y.vertices[v]);
      }
    EXPECT_EQ(differ, 0) << what << ": polygon vertices that differ";
    return sr.num_hidden;
  };
  reused.ComputeSilhouettes(a);
  reused.UpdateVisibility(a);
  const int hidden_a = same(a, "at the precomputed pose");
  reused.ComputeSilhouettes(a);
  reused.UpdateVisibility(b);
  same(b, "at another pose");
  EXPECT_GT(hidden_a, 0);  // the visibility test is at work in this scene
}

LmOptions TrackingLm() {  // the tracker's settings (TrackerOptions defaults)
  LmOptions o;
  o.function_tolerance = 3e-3;
  o.initial_lambda = 1e-2;
  o.min_lambda = 1e-2;
  o.diagonal_floor = 1e4;
  o.max_visibility_updates = 2;
  return o;
}

// The extrapolating line search (LmOptions::extrapolation_max) is taken only when it lowers that step's cost: with
// a short iteration budget it ends lower than the plain solve; with a longer one both reach the same optimum
// (within 1 %: the trajectories differ, and with them the visibility updates).
TEST(LmSolver, ExtrapolationLowersTheCostForTheSameIterations) {
  PerturbedFrame f;
  ContourFitProblem problem(f.model, f.rig);
  problem.SetDistanceImages(&f.images);
  LmSolver lm(f.model.num_params());
  for (const int budget : {2, 3, 8}) {
    LmOptions o = TrackingLm();
    o.max_iterations = budget;
    o.function_tolerance = 1e-12;  // run the whole budget
    Pose plain = f.start, extrapolated = f.start;
    const LmSummary a = lm.Solve(&problem, o, {}, &plain);
    o.extrapolation_max = 2.0;
    const LmSummary b = lm.Solve(&problem, o, {}, &extrapolated);
    std::printf("%d iterations: cost %.3f -> %.3f plain, %.3f extrapolated (%d extrapolations, %d vs %d evaluations)\n",
                budget, a.initial_cost, a.final_cost, b.final_cost, b.extrapolations, a.evaluations, b.evaluations);
    EXPECT_EQ(a.initial_cost, b.initial_cost);
    EXPECT_EQ(a.extrapolations, 0);
    EXPECT_GT(b.extrapolations, 0);
    if (budget < 8) {
      EXPECT_LT(b.final_cost, a.final_cost);
    } else {
      EXPECT_LT(std::abs(b.final_cost - a.final_cost), 0.01 * a.final_cost);
    }
    EXPECT_GT(b.evaluations, a.evaluations);  // the line search costs evaluations, not iterations
  }
}

// The step-effect stopping rule (LmOptions::stop_displacement_px): a threshold above any step's effect stops
// after the first accepted step; a tiny one runs until the relative-cost or step tests would not matter.
TEST(LmSolver, StepEffectStoppingRule) {
  PerturbedFrame f;
  ContourFitProblem problem(f.model, f.rig);
  problem.SetDistanceImages(&f.images);
  LmSolver lm(f.model.num_params());
  LmOptions o = TrackingLm();
  o.max_iterations = 20;
  o.stop_displacement_px = 1e3;
  o.stop_joint_step_rad = 10;
  Pose p1 = f.start;
  const LmSummary s1 = lm.Solve(&problem, o, {}, &p1);
  EXPECT_TRUE(s1.converged);
  EXPECT_EQ(s1.iterations, 1);
  EXPECT_LT(s1.final_cost, s1.initial_cost);
  o.stop_displacement_px = 1e-9;  // never small enough: only the budget ends it
  o.max_iterations = 8;
  o.step_tolerance = 1e-12;
  o.function_tolerance = 1e-12;  // (still used after a rejected step)
  Pose p2 = f.start;
  const LmSummary s2 = lm.Solve(&problem, o, {}, &p2);
  EXPECT_EQ(s2.iterations, 8);
  EXPECT_LT(s2.final_cost, s1.final_cost);
  // The joint-step condition alone also holds the solve: effect threshold large, joint threshold tiny.
  o.stop_displacement_px = 1e3;
  o.stop_joint_step_rad = 1e-9;
  Pose p3 = f.start;
  EXPECT_EQ(lm.Solve(&problem, o, {}, &p3).iterations, 8);
}

// LmOptions::record_rms_history: one RMS per iteration, the last one the returned fit's, and recording does not
// change the solve.
TEST(LmSolver, RmsHistoryHasOneEntryPerIterationEndingAtTheFit) {
  PerturbedFrame f;
  ContourFitProblem problem(f.model, f.rig);
  problem.SetDistanceImages(&f.images);
  LmSolver lm(f.model.num_params());
  LmOptions o = TrackingLm();
  o.max_iterations = 12;
  Pose plain = f.start, recorded = f.start;
  const LmSummary a = lm.Solve(&problem, o, {}, &plain);
  EXPECT_TRUE(a.rms_px_history.empty());
  o.record_rms_history = true;
  FitStats st;
  const LmSummary b = lm.Solve(&problem, o, {}, &recorded, &st);
  EXPECT_EQ(a.iterations, b.iterations);
  EXPECT_EQ(a.final_cost, b.final_cost);
  ASSERT_EQ(static_cast<int>(b.rms_px_history.size()), b.iterations);
  ASSERT_GT(b.iterations, 1);
  EXPECT_EQ(b.rms_px_history.back(), st.rms_px);
  EXPECT_LT(b.rms_px_history.back(), b.initial_rms_px);
}

// Soft joint limits (LmOptions::soft_limit): no cost inside the inner range, 1/2 w e^2 in the outer margin (the
// solver's cost includes exactly that), and a strong one moves a twist that the truth holds deep in the margin
// back to the margin's edge, while the same solve without it stays at the truth.
TEST(LmSolver, SoftLimitsActOnlyInTheOuterMargin) {
  Dof dof;
  dof.lower_rad = -M_PI / 2;
  dof.upper_rad = M_PI / 2;
  const double edge = M_PI / 2 - 0.2 * M_PI;  // 54 deg
  EXPECT_EQ(SoftLimitExcess(dof, 0.2, 0.9), 0.0);
  EXPECT_EQ(SoftLimitExcess(dof, 0.2, -0.9), 0.0);
  EXPECT_NEAR(SoftLimitExcess(dof, 0.2, 1.2), 1.2 - edge, 1e-15);
  EXPECT_NEAR(SoftLimitExcess(dof, 0.2, -1.4), -1.4 + edge, 1e-15);
  EXPECT_EQ(SoftLimitExcess(dof, 0, 1.5), 0.0);

  const double twist = -80 * M_PI / 180;
  PerturbedFrame f(twist);
  ContourFitProblem problem(f.model, f.rig);
  problem.SetDistanceImages(&f.images);
  LmSolver lm(f.model.num_params());
  const int d = f.model.DofIndex("l_forearm.twist");
  LmOptions o = TrackingLm();
  o.max_iterations = 30;
  o.prior_weight = 0;
  f.start.joint_angles_rad[d] = twist;  // start at the truth's twist, the rest perturbed
  Pose plain = f.start, soft = f.start;
  const LmSummary a = lm.Solve(&problem, o, {}, &plain);
  const double w = 1e6;
  o.soft_limit.assign(f.model.num_joint_dofs(), 0.0);
  o.soft_limit[d] = w;
  const LmSummary b = lm.Solve(&problem, o, {}, &soft);
  const double e = SoftLimitExcess(f.model.dofs()[d], o.soft_limit_margin, twist);
  std::printf("twist %.1f deg: plain %.2f deg (cost %.3f -> %.3f), soft %.2f deg (cost %.3f -> %.3f), edge %.1f\n",
              twist * 180 / M_PI, plain.joint_angles_rad[d] * 180 / M_PI, a.initial_cost, a.final_cost,
              soft.joint_angles_rad[d] * 180 / M_PI, b.initial_cost, b.final_cost, -edge * 180 / M_PI);
  EXPECT_NEAR(b.initial_cost - a.initial_cost, 0.5 * w * e * e, 1e-6 * b.initial_cost);
  EXPECT_NEAR(plain.joint_angles_rad[d], twist, 3 * M_PI / 180);
  EXPECT_GT(soft.joint_angles_rad[d], -edge - 2 * M_PI / 180);
  // A weight on a DOF that stays inside its inner range changes nothing.
  o.soft_limit[d] = 0;
  o.soft_limit[f.model.DofIndex("r_thigh.twist")] = w;
  Pose inner = f.start;
  const LmSummary c = lm.Solve(&problem, o, {}, &inner);
  EXPECT_EQ(c.initial_cost, a.initial_cost);
}

}  // namespace
}  // namespace conetrack::tracker
