#include "tracker/tracker.h"

#include <gtest/gtest.h>

#include <random>

#include "calib/synthetic_rig.h"
#include "tracker/render.h"

namespace conetrack::tracker {
namespace {

Pose PlausiblePose(const BodyModel& model, double heading) {
  Pose p = Pose::Zero(model);
  auto set = [&](const char* n, double deg) {
    const int d = model.DofIndex(n);
    ASSERT_GE(d, 0) << n;
    p.joint_angles_rad[d] = deg * M_PI / 180;
  };
  set("r_upperarm.flex", 40), set("r_upperarm.abd", -30), set("r_forearm.flex", 50);
  set("l_upperarm.flex", -20), set("l_upperarm.abd", 20), set("l_forearm.flex", 20);
  set("r_thigh.flex", 25), set("r_shin.flex", -30), set("l_thigh.flex", -10), set("l_shin.flex", -10);
  set("abdomen.flex", 8), set("neck.flex", 10), set("head.twist", 10);
  p.root_rotation = RotationFromVector(Eigen::Vector3d(0, 0, heading));
  p.root_translation_m += Eigen::Vector3d(0.2, -0.3, 0);
  return p;
}

std::vector<cv::Mat> Render(const BodyModel& model, const calib::Rig& rig, const Pose& pose) {
  KinematicsData fk(model);
  ForwardKinematics(model, pose, &fk, false);
  std::vector<cv::Mat> masks(rig.cameras.size());
  for (size_t c = 0; c < rig.cameras.size(); ++c) RenderSilhouette(model, fk, rig.cameras[c], &masks[c]);
  return masks;
}

double MeanJointErrorDeg(const Pose& a, const Pose& b) {
  return (a.joint_angles_rad - b.joint_angles_rad).cwiseAbs().mean() * 180 / M_PI;
}

TEST(TrackerOptions, Validation) {
  TrackerOptions o;
  std::string err;
  EXPECT_TRUE(o.IsValid(&err)) << err;
  o.robust_cap_px = -1;
  EXPECT_FALSE(o.IsValid(&err));
  EXPECT_NE(err.find("robust_cap_px"), std::string::npos);
  o = TrackerOptions();
  o.samples_per_ruling = 0;
  EXPECT_FALSE(o.IsValid(&err));
  EXPECT_THROW(Tracker(BodyModel::DefaultAdult(), calib::MakeRingRig(), o), std::invalid_argument);
}

TEST(Tracker, RejectsMasksThatDoNotMatchTheRig) {
  Tracker t(BodyModel::DefaultAdult(), calib::MakeRingRig());
  EXPECT_THROW(t.Track(std::vector<cv::Mat>(3, cv::Mat::zeros(600, 800, CV_8UC1))), std::invalid_argument);
  EXPECT_THROW(t.Track(std::vector<cv::Mat>(6, cv::Mat::zeros(60, 80, CV_8UC1))), std::invalid_argument);
}

// Tracking recovers a pose perturbed by 5 degrees per DOF on a clean synthetic frame (6-camera ring).
TEST(Tracker, RecoversPosePerturbedByFiveDegreesPerDof) {
  const BodyModel model = BodyModel::DefaultAdult();
  const calib::Rig rig = calib::MakeRingRig();
  const Pose truth = PlausiblePose(model, 0.7);
  const std::vector<cv::Mat> masks = Render(model, rig, truth);
  std::mt19937 rng(7);
  for (int variant = 0; variant < 3; ++variant) {
    const bool sliding = variant != 1, visibility = variant != 2;
    double sum_err = 0, sum_rms = 0, sum_it = 0;
    const int trials = 3;
    for (int trial = 0; trial < trials; ++trial) {
      Pose start = truth;
      Eigen::VectorXd delta(model.num_params());
      for (int j = 0; j < model.num_params(); ++j) delta[j] = (rng() % 2 ? 1 : -1) * 5 * M_PI / 180;
      delta.segment<3>(3) = Eigen::Vector3d(0.03, -0.03, 0.02);
      start.Plus(delta);
      start.ClampToLimits(model);
      TrackerOptions o;
      o.use_sliding = sliding;
      o.visibility = visibility;
      o.max_iterations = 40;
      o.auto_reinitialise = false;
      Tracker tracker(model, rig, o);
      tracker.SetPose(start);
      const FrameResult r = tracker.Track(masks);
      const double err = MeanJointErrorDeg(r.pose, truth);
      std::printf("sliding=%d visibility=%d trial %d: start error %.2f deg, rms %.2f -> %.3f px, error %.3f deg, %d iterations, %d points\n",
                  sliding, visibility, trial, MeanJointErrorDeg(start, truth), r.initial_rms_px, r.rms_px, err, r.iterations,
                  r.num_points);
      if (err > 1.0)
        for (int d = 0; d < model.num_joint_dofs(); ++d)
          if (std::abs(r.pose.joint_angles_rad[d] - truth.joint_angles_rad[d]) > 2 * M_PI / 180)
            std::printf("   %s: %.1f deg off\n", model.dofs()[d].name.c_str(),
                        (r.pose.joint_angles_rad[d] - truth.joint_angles_rad[d]) * 180 / M_PI);
      EXPECT_EQ(r.status, TrackStatus::kTracking);
      EXPECT_LT(r.rms_px, 0.6);
      EXPECT_LT(err, 1.0);
      EXPECT_LT((r.pose.root_translation_m - truth.root_translation_m).norm(), 0.01);
      sum_err += err, sum_rms += r.rms_px, sum_it += r.iterations;
    }
    std::printf("sliding=%d visibility=%d: mean error %.3f deg, rms %.3f px, %.1f iterations\n", sliding, visibility,
                sum_err / trials,
                sum_rms / trials, sum_it / trials);
  }
}

TEST(Tracker, DetectsALostTrack) {
  const BodyModel model = BodyModel::DefaultAdult();
  const calib::Rig rig = calib::MakeRingRig();
  const Pose truth = PlausiblePose(model, 0.0);
  TrackerOptions o;
  o.auto_reinitialise = false;
  Tracker tracker(model, rig, o);
  Pose far = truth;
  far.root_translation_m += Eigen::Vector3d(0.9, 0.5, 0);
  tracker.SetPose(far);
  const FrameResult r = tracker.Track(Render(model, rig, truth));
  EXPECT_EQ(r.status, TrackStatus::kLost) << r.rms_px;
}

}  // namespace
}  // namespace conetrack::tracker
