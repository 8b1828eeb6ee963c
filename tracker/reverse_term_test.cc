// Reverse (observed-outline-to-model) term: outline sampling, matching, the analytic Jacobian of the frozen
// point-to-line residuals against central differences, the screw-space normal equations against the dense
// Jacobian, and a synthetic frame that the forward chamfer term alone cannot fit and the reverse term can.
#include "tracker/reverse_term.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "calib/synthetic_rig.h"
#include "tracker/motion.h"
#include "tracker/pose_jacobian_check.h"
#include "tracker/render.h"
#include "tracker/solver.h"

namespace conetrack::tracker {
namespace {

// A filled rectangle: every sample lies on the boundary of its pixel squares (x0 - 0.5, x1 + 0.5, ...), none is
// outside the region of interest, and there is about one per `step` pixels of outline.
TEST(ReverseTerm, OutlineSamplesLieOnTheMaskBoundary) {
  cv::Mat mask = cv::Mat::zeros(100, 120, CV_8UC1);
  const int x0 = 30, x1 = 89, y0 = 20, y1 = 69;  // inclusive
  mask(cv::Rect(x0, y0, x1 - x0 + 1, y1 - y0 + 1)).setTo(255);
  for (const int step : {1, 3, 5}) {
    std::vector<Eigen::Vector2d> s;
    SampleObservedOutline(mask, cv::Rect(10, 10, 100, 80), step, &s);
    const double perimeter = 2.0 * ((x1 - x0 + 1) + (y1 - y0 + 1));
    EXPECT_GT(s.size(), 0.8 * perimeter / step) << step;
    EXPECT_LT(s.size(), 1.5 * perimeter / step + 4) << step;
    for (const Eigen::Vector2d& q : s) {
      const bool on_vertical = (q.x() == x0 - 0.5 || q.x() == x1 + 0.5) && q.y() >= y0 && q.y() <= y1;
      const bool on_horizontal = (q.y() == y0 - 0.5 || q.y() == y1 + 0.5) && q.x() >= x0 && q.x() <= x1;
      EXPECT_TRUE(on_vertical || on_horizontal) << q.transpose();
    }
  }
  // A region of interest that cuts the rectangle: no sample on the cut.
  std::vector<Eigen::Vector2d> s;
  SampleObservedOutline(mask, cv::Rect(50, 0, 70, 100), 1, &s);
  for (const Eigen::Vector2d& q : s) EXPECT_GE(q.x(), 50.0);
  EXPECT_EQ(std::count_if(s.begin(), s.end(), [](const Eigen::Vector2d& q) { return q.x() == 89.5; }), y1 - y0 + 1);
}

// One camera: a ruling (straight block) of 4 points along y = 10, x = 0, 10, 20, 30 (the first and last are its
// ends), and a closed block (a 10 px square at (100, 100)). Point-to-line inside the ruling's extent, bridging a
// hidden point but not a long hidden stretch; point-to-point beyond its ends; chords of the closed block, including
// the closing one; rejection beyond the cap.
TEST(ReverseTerm, MatchesToRulingsCapsAndRejectsFarSamples) {
  ReverseMatcher m;
  auto setup = [&](std::vector<int> hidden) {
    m.Reset(8);
    m.AddBlock(0, 0, 4, true);
    m.AddBlock(0, 4, 4, false);
    for (int k = 0; k < 4; ++k)
      m.SetPoint(k, Eigen::Vector2d(10.0 * k, 10), std::find(hidden.begin(), hidden.end(), k) == hidden.end());
    const double sq[4][2] = {{100, 100}, {110, 100}, {110, 110}, {100, 110}};
    for (int k = 0; k < 4; ++k) m.SetPoint(4 + k, Eigen::Vector2d(sq[k][0], sq[k][1]), true);
  };
  auto only = [&]() -> const ReverseMatch& {
    EXPECT_EQ(m.matches().size(), 1u);
    return m.matches()[0];
  };
  setup({});
  m.Match({{{12, 13}, {36, 16}, {15, 40}, {-3, 6}, {105, 98}, {101, 105}}}, 10.0);
  EXPECT_EQ(m.num_samples(), 6);
  EXPECT_EQ(m.num_rejected(), 1);  // (15, 40): 30 px away
  ASSERT_EQ(m.matches().size(), 5u);
  for (const ReverseMatch& r : m.matches()) {
    const int k = static_cast<int>(&r - m.matches().data());
    EXPECT_TRUE(m.first(r.point) <= k && k < m.first(r.point + 1));  // grouped by point
    switch (r.sample) {
      case 0:  // on the ruling: the nearest point along it (1), normal +-y, 3 px
        EXPECT_FALSE(r.point_to_point);
        EXPECT_EQ(r.point, 1);
        EXPECT_NEAR(std::abs(r.n.y()), 1.0, 1e-12);
        EXPECT_NEAR(r.distance, 3.0, 1e-12);
        EXPECT_NEAR(std::abs(r.n.dot(r.q - Eigen::Vector2d(10, 10))), 3.0, 1e-12);
        break;
      case 1:  // beyond the end (30, 10): point-to-point, 6 sqrt(2) px
        EXPECT_TRUE(r.point_to_point);
        EXPECT_EQ(r.point, 3);
        EXPECT_NEAR(r.n.dot(r.q - Eigen::Vector2d(30, 10)), 6 * std::sqrt(2.0), 1e-12);
        break;
      case 3:  // before the start (0, 10): 5 px
        EXPECT_TRUE(r.point_to_point);
        EXPECT_EQ(r.point, 0);
        EXPECT_NEAR(r.distance, 5.0, 1e-12);
        break;
      case 4:  // chord (100, 100) - (110, 100), at its middle: the second end
        EXPECT_FALSE(r.point_to_point);
        EXPECT_EQ(r.point, 5);
        EXPECT_NEAR(r.distance, 2.0, 1e-12);
        break;
      case 5:  // the closing chord (100, 110) - (100, 100), nearer its end (100, 100)
        EXPECT_FALSE(r.point_to_point);
        EXPECT_EQ(r.point, 4);
        EXPECT_NEAR(r.distance, 1.0, 1e-12);
        EXPECT_NEAR(std::abs(r.n.x()), 1.0, 1e-12);
        break;
      default:
        ADD_FAILURE() << "unexpected sample " << r.sample;
    }
  }
  // Point 1 hidden: the ruling's line still holds (12, 13), through the nearest visible point along it (2).
  setup({1});
  m.Match({{{12, 13}}}, 10.0);
  EXPECT_FALSE(only().point_to_point);
  EXPECT_EQ(only().point, 2);
  EXPECT_NEAR(only().distance, 3.0, 1e-12);
  // Points 0 to 2 hidden: (12, 13) is 18 px along the line from the only visible point (spacing 15): no bridge,
  // and 18.2 px from it: rejected.
  setup({0, 1, 2});
  m.Match({{{12, 13}}}, 10.0);
  EXPECT_EQ(m.matches().size(), 0u);
  EXPECT_EQ(m.num_rejected(), 1);
}

struct Frame {
  BodyModel model = BodyModel::DefaultAdult();
  calib::Rig rig = calib::MakeRingRig(6, 5.0, 2.5, 800, 600, 70.0, {-0.1, 0.03, 0.001, -0.0005, 0, 0, 0, 0});
  std::vector<cv::Mat> masks;
  std::vector<DistanceImage> images;
  std::vector<std::vector<Eigen::Vector2d>> outlines;
  void Render(const Pose& truth, int step = 3) {
    KinematicsData fk(model);
    ForwardKinematics(model, truth, &fk, false);
    masks.resize(rig.cameras.size());
    images.resize(rig.cameras.size());
    outlines.assign(rig.cameras.size(), {});
    for (size_t c = 0; c < rig.cameras.size(); ++c) {
      RenderSilhouette(model, fk, rig.cameras[c], &masks[c]);
      images[c].Compute(masks[c], cv::Rect(), true);
      SampleObservedOutline(masks[c], cv::Rect(), step, &outlines[c]);
    }
  }
};

// dr_k/dPhi = -n_k^T J_I (A + B) J_H (frozen matches) against central differences of r_k over the 54 parameters
// (Pose::Plus), at poses of the built-in motion moved off the truth, in the 6-camera ring with lens distortion.
// The reverse residual is linear in the pixel, hence smooth in Phi: every row is checked. Without the sliding
// term B (use_sliding = false, an approximation) the same comparison must fail: the check can see a missing term.
TEST(ReverseTerm, JacobianMatchesFiniteDifferences) {
  Frame f;
  const Motion motion = BuiltinMotion(f.model, 30, 400);
  const int n = f.model.num_params();
  for (const bool sliding : {true, false}) {
    ContourFitProblem problem(f.model, f.rig);
    problem.options.reverse_weight = 1.0;
    problem.options.use_sliding = sliding;
    problem.SetObservedOutlines(&f.outlines);
    problem.SetDistanceImages(&f.images);
    std::vector<double> rel;
    int point_to_point = 0;
    for (int fr : {60, 250, 380}) {
      f.Render(motion.poses[fr]);
      Pose pose = motion.poses[fr];
      Eigen::VectorXd off(n);
      for (int j = 0; j < n; ++j) off[j] = 0.03 * std::sin(1.3 * j + fr);
      pose.Plus(off);
      problem.UpdateVisibility(pose);
      ASSERT_TRUE(problem.reverse_on());
      int rows = 0;
      const std::vector<double> frame_rel = RelativeJacobianErrors(
          pose, [&](const Pose& q, Eigen::VectorXd* r, Eigen::MatrixXd* J, std::vector<char>* valid) {
            problem.ReverseResiduals(q, r, J, valid);
            if (J) rows = static_cast<int>(r->size());
          });
      ASSERT_GT(rows, 500);
      rel.insert(rel.end(), frame_rel.begin(), frame_rel.end());
      for (const ReverseMatch& m : problem.reverse_matcher().matches()) point_to_point += m.point_to_point;
    }
    ASSERT_GT(rel.size(), 2000u);
    ASSERT_GT(point_to_point, 10);  // both kinds of rows are exercised
    std::sort(rel.begin(), rel.end());
    std::printf("sliding %d: reverse dr/dPhi vs central differences: median %.1e, max %.1e over %zu rows (%d "
                "point-to-point)\n",
                sliding, rel[rel.size() / 2], rel.back(), rel.size(), point_to_point);
    if (sliding) {
      EXPECT_LT(rel[rel.size() / 2], 1e-7);
      EXPECT_LT(rel.back(), 1e-6);
    } else {
      EXPECT_GT(rel.back(), 1e-2);
    }
  }
}

// With the reverse term on, Evaluate's screw-space J^T W J and J^T W r equal the dense forms: the forward rows
// (Residuals) plus s times the reverse rows (ReverseResiduals), W the robust weights; the cost is the forward cost
// plus 1/2 s sum rho(r_k), and s = w N_f / N_q.
TEST(ReverseTerm, NormalEquationsMatchTheDenseJacobian) {
  Frame f;
  Pose truth = Pose::Zero(f.model);
  truth.joint_angles_rad[f.model.DofIndex("r_upperarm.abd")] = -0.6;
  truth.joint_angles_rad[f.model.DofIndex("l_forearm.flex")] = 0.8;
  f.Render(truth);
  ContourFitProblem problem(f.model, f.rig);
  problem.options.reverse_weight = 0.7;
  problem.options.robust_cap_px = 2.0;            // some rows of both terms beyond the Huber cap
  problem.options.reverse_max_distance_px = 4.0;  // and some samples beyond the match cap
  problem.SetDistanceImages(&f.images);
  problem.SetObservedOutlines(&f.outlines);
  Pose pose = truth;
  Eigen::VectorXd delta(f.model.num_params());
  for (int j = 0; j < delta.size(); ++j) delta[j] = 0.03 * std::sin(1.7 * j + 0.3);
  pose.Plus(delta);
  problem.UpdateVisibility(pose);
  FitStats st;
  const double cost = problem.Evaluate(pose, true, &st);
  const Eigen::MatrixXd H = problem.jtj();
  const Eigen::VectorXd g = problem.jtr();
  Eigen::VectorXd r;
  Eigen::MatrixXd J;
  std::vector<char> valid;
  const int n = f.model.num_params();
  Eigen::MatrixXd H2 = Eigen::MatrixXd::Zero(n, n);
  Eigen::VectorXd g2 = Eigen::VectorXd::Zero(n);
  double reverse_cost = 0;
  int capped = 0;
  problem.Residuals(pose, &r, &J, &valid);
  for (int i = 0; i < r.size(); ++i) {
    if (!valid[i]) continue;
    double w;
    RobustRho(problem.options.robust_loss, 2.0, r[i], &w);
    H2 += w * J.row(i).transpose() * J.row(i);
    g2 += w * r[i] * J.row(i).transpose();
  }
  const double s = problem.reverse_scale();
  EXPECT_NEAR(s, 0.7 * st.num_points / static_cast<double>(st.num_reverse_samples), 1e-12 * s);
  problem.ReverseResiduals(pose, &r, &J, &valid);
  int matches = 0;
  for (int i = 0; i < r.size(); ++i) {
    if (!valid[i]) continue;
    double w;
    reverse_cost += 0.5 * s * RobustRho(problem.options.robust_loss, 2.0, r[i], &w);
    H2 += s * w * J.row(i).transpose() * J.row(i);
    g2 += s * w * r[i] * J.row(i).transpose();
    capped += w < 1;
    ++matches;
  }
  std::printf("%d forward points, %d reverse matches (%d beyond the cap) of %d samples (%d rejected), s %.3f, "
              "|H - H2| / |H2| = %.2e\n",
              st.num_points, matches, capped, st.num_reverse_samples, st.num_reverse_rejected, s,
              (H - H2).norm() / H2.norm());
  EXPECT_EQ(matches, st.num_reverse_matches);
  EXPECT_GT(capped, 0);
  EXPECT_GT(st.num_reverse_rejected, 0);  // the 4 px cap drops samples at this 0.03 rad offset
  EXPECT_NEAR(st.reverse_cost, reverse_cost, 1e-9 * reverse_cost);
  EXPECT_EQ(cost, st.cost);
  EXPECT_LT((H - H2).norm(), 1e-9 * H2.norm());
  EXPECT_LT((g - g2).norm(), 1e-9 * g2.norm());
  // Weight 0: the forward problem exactly (no reverse rows, no reverse statistics).
  problem.options.reverse_weight = 0;
  problem.UpdateVisibility(pose);
  FitStats st0;
  const double c0 = problem.Evaluate(pose, false, &st0);
  EXPECT_FALSE(problem.reverse_on());
  EXPECT_NEAR(c0 + reverse_cost, cost, 1e-9 * cost);  // total = forward + reverse
  EXPECT_EQ(st0.num_reverse_matches, 0);
}

}  // namespace
}  // namespace conetrack::tracker

namespace conetrack::tracker {
namespace {

// Fits `start` to the silhouettes of `truth` with the tracker's LM settings, reverse term at weight w.
Pose FitWithReverse(Frame& f, const Pose& start, double w, int iterations, FitStats* st) {
  ContourFitProblem problem(f.model, f.rig);
  problem.options.reverse_weight = w;
  problem.SetDistanceImages(&f.images);
  problem.SetObservedOutlines(&f.outlines);
  LmSolver lm(f.model.num_params());
  LmOptions o;
  o.max_iterations = iterations;
  o.function_tolerance = 1e-6;
  o.initial_lambda = 1e-2;
  o.min_lambda = 1e-2;
  o.diagonal_floor = 1e4;
  o.max_visibility_updates = -1;
  Pose p = start;
  lm.Solve(&problem, o, {}, &p, st);
  return p;
}

// A forearm started folded back onto its upper arm (flexion 115 degrees off, the arm raised sideways): its
// predicted contours lie on the observed upper arm and torso outlines, so the forward chamfer term is satisfied
// with the forearm folded (the observed forearm outline is explained by no predicted contour) and LM stays there
// (> 60 degrees off). With the reverse term the observed forearm outline pulls the forearm's end cap out and the
// fit unfolds it (< 8 degrees). Clean silhouettes of the tracking model, 6-camera ring; the tracker's LM settings.
TEST(ReverseTerm, UnfoldsAForearmTheForwardTermLeavesFolded) {
  Frame f;
  const BodyModel& m = f.model;
  Pose truth = Pose::Zero(m);
  truth.joint_angles_rad[m.DofIndex("r_upperarm.abd")] = -1.2;
  truth.joint_angles_rad[m.DofIndex("r_forearm.flex")] = 0.1;
  truth.joint_angles_rad[m.DofIndex("l_upperarm.flex")] = 0.5;
  truth.joint_angles_rad[m.DofIndex("l_forearm.flex")] = 1.2;
  f.Render(truth);
  const int d = m.DofIndex("r_forearm.flex");
  Pose start = truth;
  start.joint_angles_rad[d] += 2.0;
  start.ClampToLimits(m);
  auto error_deg = [&](const Pose& p) { return std::abs(p.joint_angles_rad[d] - truth.joint_angles_rad[d]) * 180 / M_PI; };
  FitStats forward_st, reverse_st;
  const Pose forward = FitWithReverse(f, start, 0.0, 40, &forward_st);
  const Pose reverse = FitWithReverse(f, start, 1.0, 40, &reverse_st);
  std::printf("r_forearm.flex error: start %.1f deg, forward only %.1f deg (rms %.2f px), with the reverse term %.1f "
              "deg (rms %.2f px, reverse rms %.2f px, %d matches)\n",
              error_deg(start), error_deg(forward), forward_st.rms_px, error_deg(reverse), reverse_st.rms_px,
              reverse_st.reverse_rms_px, reverse_st.num_reverse_matches);
  EXPECT_GT(error_deg(forward), 60.0);
  EXPECT_LT(error_deg(reverse), 8.0);
  EXPECT_GT(reverse_st.num_reverse_matches, 1000);
  EXPECT_EQ(forward_st.num_reverse_matches, 0);
  EXPECT_LT(reverse_st.reverse_rms_px, 1.0);
}

}  // namespace
}  // namespace conetrack::tracker
