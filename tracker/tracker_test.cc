#include "tracker/tracker.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <random>
#include <string>
#include <vector>

#include "calib/synthetic_rig.h"
#include "tracker/extremal_contour.h"
#include "tracker/motion.h"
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
  o = TrackerOptions();
  o.coverage_lost_fraction = 1.5;
  EXPECT_FALSE(o.IsValid(&err));
  EXPECT_NE(err.find("coverage_lost_fraction"), std::string::npos);
  o = TrackerOptions();
  o.rms_jump_recovery_factor = -1;
  EXPECT_FALSE(o.IsValid(&err));
  EXPECT_NE(err.find("rms_jump_recovery_factor"), std::string::npos);
  o = TrackerOptions();
  o.second_start_rms_factor = -1;
  EXPECT_FALSE(o.IsValid(&err));
  EXPECT_NE(err.find("second_start_rms_factor"), std::string::npos);
  o = TrackerOptions();
  o.coverage_lost_fraction = 1.5;
  EXPECT_THROW(Tracker(BodyModel::DefaultAdult(), calib::MakeRingRig(), o), std::invalid_argument);
}

TEST(Tracker, RejectsMasksThatDoNotMatchTheRig) {
  Tracker t(BodyModel::DefaultAdult(), calib::MakeRingRig());
  EXPECT_THROW(t.Track(std::vector<cv::Mat>(3, cv::Mat::zeros(600, 800, CV_8UC1))), std::invalid_argument);
  EXPECT_THROW(t.Track(std::vector<cv::Mat>(6, cv::Mat::zeros(60, 80, CV_8UC1))), std::invalid_argument);
}

double MpjpeMm(const BodyModel& model, const Pose& a, const Pose& b) {
  KinematicsData fa(model), fb(model);
  ForwardKinematics(model, a, &fa, false);
  ForwardKinematics(model, b, &fb, false);
  double sum = 0;
  for (int p = 0; p < model.num_parts(); ++p)
    sum += (fa.world_from_part[p].translation() - fb.world_from_part[p].translation()).norm();
  return 1000 * sum / model.num_parts();
}

// Tracking recovers a pose perturbed by 5 degrees per DOF (all 54 parameters: every joint angle and the
// root rotation about each axis +-5 deg with random signs, the root 3-4 cm away; 75-110 mm MPJPE at the
// start) on a clean synthetic frame (6-camera ring). The default tracker is asserted: at least 4 of 5 random
// perturbations must be recovered (a silhouette cost has genuine local minima this far out: one sign pattern
// twists the bent right forearm by 40 deg). The two ablations (no sliding term B, no visibility test) are
// printed; without the visibility test points hidden by other parts are pulled to far edges (asserted worse).
// The default tracker has the reverse term (weight 1), re-matched after every step that moves the residuals by
// more than 0.5 px RMS (visibility_update_displacement_px); two more variants: its matches frozen after the 2
// visibility updates (asserted worse: wrong correspondences this far out), and no reverse term (printed).
TEST(Tracker, RecoversPosePerturbedByFiveDegreesPerDof) {
  const BodyModel model = BodyModel::DefaultAdult();
  const calib::Rig rig = calib::MakeRingRig();
  const Pose truth = PlausiblePose(model, 0.7);
  const std::vector<cv::Mat> masks = Render(model, rig, truth);
  double mean_rms[5] = {0, 0, 0, 0, 0};
  int recovered_count[5] = {0, 0, 0, 0, 0};
  for (int variant = 0; variant < 5; ++variant) {
    const bool sliding = variant != 1, visibility = variant != 2;
    const TrackerOptions defaults;
    const double reverse = variant == 4 ? 0.0 : defaults.reverse_weight;
    const double rematch = variant >= 3 ? 0.0 : defaults.visibility_update_displacement_px;
    std::mt19937 rng(7);
    double sum_err = 0, sum_rms = 0, sum_it = 0, sum_mpjpe = 0;
    const int trials = 5;
    int recovered = 0;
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
      o.reverse_weight = reverse;
      o.visibility_update_displacement_px = rematch;
      Tracker tracker(model, rig, o);
      tracker.SetPose(start);
      const FrameResult r = tracker.Track(masks);
      const double err = MeanJointErrorDeg(r.pose, truth), mpjpe = MpjpeMm(model, r.pose, truth);
      const double root_deg = RotationVector(r.pose.root_rotation * truth.root_rotation.transpose()).norm() * 180 / M_PI;
      // The frame-to-frame prior holds the joint angles towards the (perturbed) start, so the weakly observed
      // DOFs keep part of their 5 deg and the root rotation may absorb a few degrees of the spine's.
      const bool ok = r.status == TrackStatus::kTracking && r.rms_px < 0.5 && mpjpe < 6.0 && err < 2.5 &&
                      (r.pose.root_translation_m - truth.root_translation_m).norm() < 0.005 && root_deg < 4.0;
      recovered += ok;
      std::printf("sliding=%d visibility=%d trial %d: start %.2f deg %.1f mm, rms %.2f -> %.3f px, error %.3f deg "
                  "%.2f mm, root %.2f deg, %d iterations, %d points%s\n",
                  sliding, visibility, trial, MeanJointErrorDeg(start, truth), MpjpeMm(model, start, truth),
                  r.initial_rms_px, r.rms_px, err, mpjpe, root_deg, r.iterations, r.num_points, ok ? "" : "  NOT RECOVERED");
      if (!ok && variant == 0)
        for (int d = 0; d < model.num_joint_dofs(); ++d)
          if (std::abs(r.pose.joint_angles_rad[d] - truth.joint_angles_rad[d]) > 3 * M_PI / 180)
            std::printf("   %s: %.1f deg off\n", model.dofs()[d].name.c_str(),
                        (r.pose.joint_angles_rad[d] - truth.joint_angles_rad[d]) * 180 / M_PI);
      sum_err += err, sum_rms += r.rms_px, sum_it += r.iterations, sum_mpjpe += mpjpe;
    }
    mean_rms[variant] = sum_rms / trials;
    std::printf("sliding=%d visibility=%d reverse=%.0f rematch=%.2f: %d of %d recovered, mean error %.3f deg, "
                "%.2f mm, rms %.3f px, %.1f iterations\n",
                sliding, visibility, reverse, rematch, recovered, trials, sum_err / trials, sum_mpjpe / trials, sum_rms / trials,
                sum_it / trials);
    recovered_count[variant] = recovered;
    if (variant == 0) {
      EXPECT_GE(recovered, 4);
    }
  }
  EXPECT_GT(mean_rms[2], 2 * mean_rms[0]);  // the visibility test matters
  // The reverse term's matches, frozen after the 2 updates, are wrong correspondences this far out (measured
  // 1 of 5); re-matched while the steps move the residuals by > 0.5 px RMS they are not (5 of 5).
  EXPECT_GT(recovered_count[0], recovered_count[3]);
}

// The half-turn ambiguity of a flat hand: rolled by 180 deg with its flexion and deviation negated it has nearly
// the same silhouettes. A frame started in that mirrored basin (forearm twist -60 deg, truth +30; clean CMU 16_07
// showed it: -90 for 60 frames) slides to the hard limit without the soft limits; with them alone it is held at
// the soft zone's edge (-54 deg), and the twist reset (re-fit from a neutral forearm twist and hand) brings it
// to the true basin, where the forearm / hand split stays weakly observed but their sum, the hand's roll, is right.
TEST(Tracker, TwistSoftLimitsAndResetLeaveTheMirroredHandBasin) {
  const BodyModel model = BodyModel::DefaultAdult();
  const calib::Rig rig = calib::MakeRingRig();
  const int fa_twist = model.DofIndex("r_forearm.twist"), hand_twist = model.DofIndex("r_hand.twist");
  auto set = [&](Pose* p, const char* n, double deg) { p->joint_angles_rad[model.DofIndex(n)] = deg * M_PI / 180; };
  Pose truth = PlausiblePose(model, 0.7);
  set(&truth, "r_forearm.flex", 25), set(&truth, "r_forearm.twist", 30), set(&truth, "r_hand.flex", 6);
  set(&truth, "r_hand.twist", 17), set(&truth, "r_hand.dev", -8);
  const std::vector<cv::Mat> masks = Render(model, rig, truth);
  Pose start = truth;  // the mirrored basin
  set(&start, "r_forearm.flex", 29), set(&start, "r_forearm.twist", -60), set(&start, "r_hand.flex", -7);
  set(&start, "r_hand.twist", -18), set(&start, "r_hand.dev", 20);
  double end_twist_deg[3], end_roll_deg[3], end_rms[3];
  int resets_kept = 0;
  for (int variant = 0; variant < 3; ++variant) {  // 0: no soft limits, 1: soft limits only, 2: defaults (+ reset)
    TrackerOptions o;
    o.auto_reinitialise = false;
    if (variant == 0) o.twist_soft_limit_weight = 0;
    if (variant == 1) o.twist_reset_interval = 0;
    Tracker tracker(model, rig, o);
    tracker.SetPose(start);
    FrameResult r;
    for (int f = 0; f < 20; ++f) {
      r = tracker.Track(masks);
      if (variant == 2) resets_kept += r.twist_reset_kept;
      EXPECT_TRUE(variant == 2 || !r.twist_reset);
    }
    end_twist_deg[variant] = r.pose.joint_angles_rad[fa_twist] * 180 / M_PI;
    end_roll_deg[variant] = (r.pose.joint_angles_rad[fa_twist] + r.pose.joint_angles_rad[hand_twist]) * 180 / M_PI;
    end_rms[variant] = r.rms_px;
    std::printf("variant %d: forearm twist %.1f deg, forearm + hand twist %.1f deg (truth 30 / 47), rms %.3f px\n",
                variant, end_twist_deg[variant], end_roll_deg[variant], end_rms[variant]);
  }
  EXPECT_LT(end_twist_deg[0], -85);                   // slid to the hard limit (-90)
  EXPECT_NEAR(end_twist_deg[1], -54, 8);              // held near the soft zone's edge
  EXPECT_NEAR(end_twist_deg[2], 30, 15);              // back in the true basin
  EXPECT_NEAR(end_roll_deg[2], 47, 6);
  EXPECT_EQ(resets_kept, 1);
  EXPECT_LT(end_rms[2], end_rms[1]);
}

// The limit reset (TrackerOptions::limit_reset): an upper arm that a fit left at two hard limits (flexion 180,
// abduction -170: the other Euler branch of a hanging arm; clean CMU 05_04 frame 160) stays there for good
// without it; with it the first frame's re-fit from 0 is kept (lower RMS) and the arm leaves the limits. It does
// not reach the truth here: the forearm stays straight (a local minimum of its own, ~30 mm), which is why the
// test asserts only the mechanism.
TEST(Tracker, LimitResetLeavesAnUpperArmStuckAtItsLimits) {
  const BodyModel model = BodyModel::DefaultAdult();
  const calib::Rig rig = calib::MakeRingRig();
  auto set = [&](Pose* p, const char* n, double deg) { p->joint_angles_rad[model.DofIndex(n)] = deg * M_PI / 180; };
  auto get = [&](const Pose& p, const char* n) { return p.joint_angles_rad[model.DofIndex(n)] * 180 / M_PI; };
  Pose truth = PlausiblePose(model, 0.7);
  set(&truth, "r_upperarm.flex", 26), set(&truth, "r_upperarm.abd", 24), set(&truth, "r_upperarm.twist", 42);
  set(&truth, "r_forearm.flex", 44), set(&truth, "r_forearm.twist", 32);
  const std::vector<cv::Mat> masks = Render(model, rig, truth);
  Pose start = truth;
  set(&start, "r_upperarm.flex", 180), set(&start, "r_upperarm.abd", -170), set(&start, "r_upperarm.twist", -58);
  set(&start, "r_forearm.flex", -5), set(&start, "r_forearm.twist", -56);
  double first_mpjpe[2], first_rms[2], end_flex[2], end_abd[2];
  int kept[2] = {0, 0};
  for (int with = 0; with < 2; ++with) {
    TrackerOptions o;
    o.auto_reinitialise = false;
    o.limit_reset = with;
    Tracker tracker(model, rig, o);
    tracker.SetPose(start);
    for (int f = 0; f < 10; ++f) {
      const FrameResult r = tracker.Track(masks);
      if (f == 0) first_mpjpe[with] = MpjpeMm(model, r.pose, truth), first_rms[with] = r.rms_px;
      kept[with] += r.twist_reset_kept;
      end_flex[with] = get(r.pose, "r_upperarm.flex"), end_abd[with] = get(r.pose, "r_upperarm.abd");
    }
    std::printf("limit_reset %d: frame 0 %.1f mm %.3f px; after 10 frames flexion %.0f abduction %.0f deg (truth 26 / "
                "24), %d re-fits kept\n",
                with, first_mpjpe[with], first_rms[with], end_flex[with], end_abd[with], kept[with]);
  }
  EXPECT_GT(end_flex[0], 175);
  EXPECT_LT(end_abd[0], -165);
  EXPECT_LT(end_flex[1], 90);
  EXPECT_GT(end_abd[1], -90);
  EXPECT_LT(first_rms[1], first_rms[0]);
  EXPECT_LT(first_mpjpe[1], first_mpjpe[0]);
}

// The roll tests' run: a static scene tracked for `frames` frames from `start` (no re-initialisation; the roll
// alternatives' RMS trigger off, since a stuck fit's RMS never rises above the running RMS of a static scene; the
// first alternative still needs a running RMS, so it comes on the second frame). Returns the last frame's result;
// counts the frames with a roll alternative and with one kept. Every frame must be tracking.
FrameResult TrackStaticRolls(const BodyModel& model, const calib::Rig& rig, TrackerOptions o, const Pose& start,
                             const std::vector<cv::Mat>& masks, int frames, int* tried, int* kept) {
  o.auto_reinitialise = false;
  o.roll_flip_rms_factor = 0;
  Tracker tracker(model, rig, o);
  tracker.SetPose(start);
  FrameResult r;
  *tried = *kept = 0;
  for (int f = 0; f < frames; ++f) {
    r = tracker.Track(masks);
    EXPECT_EQ(r.status, TrackStatus::kTracking) << "frame " << f;
    *tried += r.roll_flip, *kept += r.roll_flip_kept;
  }
  return r;
}

// Roll flip (TrackerOptions::roll_flip_interval): a nearly straight right arm (elbow bent by 15 deg) whose fit
// started on the other roll of the upper arm, half a turn about its bone (HalfTurnLimb of the truth, as in clean
// CMU 05_04 frames 201-216). There the silhouettes want the elbow bent by -15 deg and the fit holds it at the
// hyperextension limit (-5). Without the flip it stays there; with it the second frame is re-fitted from the
// flip of that fit (elbow +5), which wins, and the arm is found. (With the elbow bent by only 8 deg the two rolls
// fit equally well, 0.232 / 0.242 px: the -5 deg limit and the upper arm's pose absorb the difference.)
TEST(Tracker, RollFlipFindsTheRollOfAStraightArm) {
  const BodyModel model = BodyModel::DefaultAdult();
  const calib::Rig rig = calib::MakeRingRig();
  auto set = [&](Pose* p, const char* n, double deg) { p->joint_angles_rad[model.DofIndex(n)] = deg * M_PI / 180; };
  auto get = [&](const Pose& p, const char* n) { return p.joint_angles_rad[model.DofIndex(n)] * 180 / M_PI; };
  Pose truth = PlausiblePose(model, 0.7);
  set(&truth, "r_upperarm.flex", -30), set(&truth, "r_upperarm.twist", -50), set(&truth, "r_upperarm.abd", -20);
  set(&truth, "r_forearm.flex", 15), set(&truth, "r_forearm.twist", -10);
  const std::vector<cv::Mat> masks = Render(model, rig, truth);
  KinematicsData fk(model);
  ForwardKinematics(model, truth, &fk, false);
  Pose start = truth;
  HalfTurnLimb(model, fk, model.PartIndex("r_upperarm"), &start);
  set(&start, "r_forearm.flex", -5);  // where the fit on that roll stops
  double mpjpe[2], rms[2], elbow[2], upper_flex[2];
  int flips[2] = {0, 0}, kept[2] = {0, 0};
  for (int with = 0; with < 2; ++with) {
    TrackerOptions o;
    o.roll_flip_interval = with ? 5 : 0;
    const FrameResult r = TrackStaticRolls(model, rig, o, start, masks, 6, &flips[with], &kept[with]);
    mpjpe[with] = MpjpeMm(model, r.pose, truth), rms[with] = r.rms_px, elbow[with] = get(r.pose, "r_forearm.flex");
    upper_flex[with] = get(r.pose, "r_upperarm.flex");
    std::printf("roll flip %d: elbow %.1f deg (truth 15), upper arm flex %.1f twist %.1f abd %.1f (truth -30 -50 -20), "
                "%.1f mm, %.3f px, %d flips, %d kept\n",
                with, elbow[with], get(r.pose, "r_upperarm.flex"), get(r.pose, "r_upperarm.twist"),
                get(r.pose, "r_upperarm.abd"), mpjpe[with], rms[with], flips[with], kept[with]);
  }
  EXPECT_EQ(flips[0], 0);
  EXPECT_LT(elbow[0], 0);  // held on the wrong roll
  EXPECT_GT(std::abs(upper_flex[0] + 30), 90);
  EXPECT_GE(kept[1], 1);
  EXPECT_NEAR(elbow[1], 15, 3);
  EXPECT_NEAR(upper_flex[1], -30, 20);  // the roll of a slightly bent arm stays loosely seen
  EXPECT_LT(mpjpe[1], mpjpe[0]);
  EXPECT_LT(rms[1], rms[0]);
}

// Partial rolls (TrackerOptions::roll_flip_partial_deg): the right arm of clean CMU 05_04 frame 250 (upper arm
// flexion 130.5, twist -70.6, abduction -143.2 deg, elbow bent by 8.6) started from that arm rolled by -50 deg about
// its bone. Without the partial rolls the fit stays ~50 deg off (0.280 px); with them a re-fit from the arm turned
// back by 45 deg wins (17 deg, 0.249 px). Rolled by +50 deg the fit turns it back by itself (14 deg, both ways);
// by +70 deg a partial roll that won on its frame ended worse after 6 frames (52 against 14 deg): the lower RMS of
// one frame is not always the better basin, which is one reason the tracker tries them only on a raised residual.
TEST(Tracker, PartialRollTurnsBackAStraightArmRolledBy50Degrees) {
  const BodyModel model = BodyModel::DefaultAdult();
  const calib::Rig rig = calib::MakeRingRig();
  auto set = [&](Pose* p, const char* n, double deg) { p->joint_angles_rad[model.DofIndex(n)] = deg * M_PI / 180; };
  Pose truth = PlausiblePose(model, 0.7);
  set(&truth, "r_upperarm.flex", 130.5), set(&truth, "r_upperarm.twist", -70.6), set(&truth, "r_upperarm.abd", -143.2);
  set(&truth, "r_forearm.flex", 8.6), set(&truth, "r_forearm.twist", 57.7);
  const std::vector<cv::Mat> masks = Render(model, rig, truth);
  KinematicsData fk(model);
  ForwardKinematics(model, truth, &fk, false);
  const int upper = model.PartIndex("r_upperarm");
  Pose start = truth;
  ASSERT_LT(RollAboutBone(model, fk, upper, -50 * M_PI / 180, &start), 1e-6);
  auto roll_error_deg = [&](const Pose& p) {
    KinematicsData k(model);
    ForwardKinematics(model, p, &k, false);
    return Eigen::AngleAxisd(fk.world_from_part[upper].linear().transpose() * k.world_from_part[upper].linear())
               .angle() * 180 / M_PI;
  };
  double roll_err[2], mpjpe[2], rms[2];
  int tried[2] = {0, 0}, kept[2] = {0, 0};
  for (int with = 0; with < 2; ++with) {
    TrackerOptions o;
    o.roll_flip_partial_deg = with ? 45 : 0;
    const FrameResult r = TrackStaticRolls(model, rig, o, start, masks, 6, &tried[with], &kept[with]);
    roll_err[with] = roll_error_deg(r.pose), mpjpe[with] = MpjpeMm(model, r.pose, truth), rms[with] = r.rms_px;
    std::printf("partial roll %d: upper arm %.1f deg from the truth's, %.1f mm, %.3f px, %d kept\n", with,
                roll_err[with], mpjpe[with], rms[with], kept[with]);
  }
  EXPECT_GT(roll_err[0], 40);
  EXPECT_EQ(kept[0], 0);
  EXPECT_GE(kept[1], 1);
  EXPECT_LT(roll_err[1], 25);
  EXPECT_LT(mpjpe[1], mpjpe[0]);
  EXPECT_LT(rms[1], rms[0]);
}

// Second start (TrackerOptions::second_start_rms_factor): the right arm swings forward by 40 deg per frame for two
// frames and then back (a fast limb that turns, as in CMU 05_04 frames 225-230). The constant-velocity prediction
// overshoots by 80 deg; without the second start the fit from there ends in a wrong minimum, with it the frame is
// fitted again from the previous pose (40 deg away) and that fit wins. The coverage test and the jump recovery are
// off, so only the second start acts.
TEST(Tracker, SecondStartCatchesALimbThatTurned) {
  const BodyModel model = BodyModel::DefaultAdult();
  const calib::Rig rig = calib::MakeRingRig();
  auto with_flex = [&](double deg) {
    Pose p = PlausiblePose(model, 0.7);
    p.joint_angles_rad[model.DofIndex("r_upperarm.flex")] = deg * M_PI / 180;
    p.joint_angles_rad[model.DofIndex("r_forearm.flex")] = 30 * M_PI / 180;
    return p;
  };
  const std::vector<double> flex = {20, 20, 60, 100, 60};  // the last frame: the arm came back
  std::vector<std::vector<cv::Mat>> masks;
  for (double f : flex) masks.push_back(Render(model, rig, with_flex(f)));
  double mpjpe[2], rms[2];
  int second[2];
  for (int with = 0; with < 2; ++with) {
    TrackerOptions o;
    o.auto_reinitialise = false;
    o.coverage_lost_fraction = 0;
    o.rms_jump_recovery_factor = 0;
    o.second_start_rms_factor = with ? 1.1 : 0;
    // With the second start, also its line of the alternative-fit trace (read when the tracker is made).
    if (with) setenv("CONETRACK_ALT_TRACE", "1", 1);
    Tracker tracker(model, rig, o);
    unsetenv("CONETRACK_ALT_TRACE");
    tracker.SetPose(with_flex(flex[0]));
    std::vector<FrameResult> results;
    testing::internal::CaptureStderr();
    for (size_t f = 0; f < masks.size(); ++f) results.push_back(tracker.Track(masks[f]));
    const std::string trace = testing::internal::GetCapturedStderr();
    const FrameResult& r = results.back();
    for (size_t f = 0; f + 1 < masks.size(); ++f) {
      ASSERT_EQ(results[f].status, TrackStatus::kTracking) << "frame " << f;
      EXPECT_LT(MpjpeMm(model, results[f].pose, with_flex(flex[f])), 10.0) << "frame " << f << " with " << with;
    }
    if (with) {
      EXPECT_NE(trace.find("alt: frame 4 second start: rms "), std::string::npos) << trace;
      EXPECT_NE(trace.find("px (kept)"), std::string::npos) << trace;
    } else {
      EXPECT_EQ(trace.find("alt: "), std::string::npos) << "no trace without CONETRACK_ALT_TRACE: " << trace;
    }
    mpjpe[with] = MpjpeMm(model, r.pose, with_flex(flex.back())), rms[with] = r.rms_px, second[with] = r.second_start;
    std::printf("second start %d: %s, %.3f px, %.1f mm, second_start %d, %d iterations in %d solves\n", with,
                TrackStatusName(r.status), r.rms_px, mpjpe[with], r.second_start, r.iterations, r.lm_solves);
  }
  EXPECT_EQ(second[0], 0);
  EXPECT_GT(mpjpe[0], 20.0);
  EXPECT_EQ(second[1], 2);  // ran and won
  EXPECT_LT(mpjpe[1], 10.0);
  EXPECT_LT(rms[1], rms[0]);
}

// Recovery on a residual jump (TrackerOptions::rms_jump_recovery_factor): a static pose tracked for 3 frames, then
// the right arm swung up by 100 deg in one frame (the fast stretch of CMU 05_04 frames 156-172, which the
// prediction misses). The coverage test is off, so only the jump sees it: without the recovery the fit stays in a
// wrong minimum above 2.5 x the running RMS but below the loss (1.5 px); with it the chains are re-fitted and the
// arm is found.
TEST(Tracker, ResidualJumpRecoveryFindsAnArmThatMovedTooFast) {
  const BodyModel model = BodyModel::DefaultAdult();
  const calib::Rig rig = calib::MakeRingRig();
  auto set = [&](Pose* p, const char* n, double deg) { p->joint_angles_rad[model.DofIndex(n)] = deg * M_PI / 180; };
  const Pose before = PlausiblePose(model, 0.7);
  Pose after = before;
  set(&after, "r_upperarm.flex", 140), set(&after, "r_upperarm.abd", -60), set(&after, "r_forearm.flex", 20);
  const auto masks_before = Render(model, rig, before), masks_after = Render(model, rig, after);
  double mpjpe[2], rms[2];
  bool jump[2], recovered[2];
  for (int with = 0; with < 2; ++with) {
    TrackerOptions o;
    o.auto_reinitialise = false;
    o.coverage_lost_fraction = 0;
    o.rms_jump_recovery_factor = with ? 2.5 : 0;
    Tracker tracker(model, rig, o);
    tracker.SetPose(before);
    for (int f = 0; f < 3; ++f) ASSERT_EQ(tracker.Track(masks_before).status, TrackStatus::kTracking);
    const FrameResult r = tracker.Track(masks_after);
    mpjpe[with] = MpjpeMm(model, r.pose, after), rms[with] = r.rms_px;
    jump[with] = r.rms_jump, recovered[with] = r.recovered;
    std::printf("jump recovery %d: %s, %.3f px, %.1f mm, rms_jump %d, recovered %d, %d iterations in %d solves\n", with,
                TrackStatusName(r.status), r.rms_px, mpjpe[with], r.rms_jump, r.recovered, r.iterations, r.lm_solves);
  }
  EXPECT_FALSE(jump[0]);
  EXPECT_GT(mpjpe[0], 30.0);
  EXPECT_TRUE(jump[1]);
  EXPECT_TRUE(recovered[1]);
  EXPECT_LT(mpjpe[1], 10.0);
  EXPECT_LT(rms[1], rms[0]);
}

// A camera on the axis of a part (inside its infinite cone: eq. 13 has no real root) sees no contour from
// that part; the tracker uses the other parts and cameras and does not fail.
TEST(Tracker, CameraInsideAConeDoesNotFail) {
  const BodyModel model = BodyModel::DefaultAdult();
  calib::Rig rig = calib::MakeRingRig();
  const Pose truth = PlausiblePose(model, 0.3);
  KinematicsData fk(model);
  ForwardKinematics(model, truth, &fk, false);
  // Overhead camera on the thorax axis, looking straight down.
  const int thorax = model.PartIndex("thorax");
  const Eigen::Isometry3d world_from_cone = fk.world_from_part[thorax] * model.parts()[thorax].cone.part_from_cone;
  const Eigen::Vector3d centre = world_from_cone * Eigen::Vector3d(0, 0, 2.2);
  Eigen::Isometry3d cam_from_world = Eigen::Isometry3d::Identity();
  Eigen::Matrix3d R;
  R << 1, 0, 0, 0, -1, 0, 0, 0, -1;
  cam_from_world.linear() = R;
  cam_from_world.translation() = -R * centre;
  calib::Camera top("top", 800, 600, rig.cameras[0].intrinsics(), cam_from_world);
  rig.cameras.push_back(top);
  ASSERT_FALSE(SolveContourGenerator(model.parts()[thorax].cone, world_from_cone, top.center_in_world()).valid);
  const std::vector<cv::Mat> masks = Render(model, rig, truth);
  TrackerOptions o;
  o.auto_reinitialise = false;
  Tracker tracker(model, rig, o);
  Pose start = truth;
  Eigen::VectorXd delta = Eigen::VectorXd::Constant(model.num_params(), 2 * M_PI / 180);
  delta.segment<3>(3).setConstant(0.01);
  start.Plus(delta);
  tracker.SetPose(start);
  const FrameResult r = tracker.Track(masks);
  EXPECT_EQ(r.status, TrackStatus::kTracking);
  ASSERT_EQ(r.rms_px_per_camera.size(), 7u);
  EXPECT_LT(r.rms_px, 0.5);
  EXPECT_LT(MpjpeMm(model, r.pose, truth), 5.0);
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

// The blind spot of the model-to-image chamfer: the right arm folded inside the torso while the silhouettes
// show it raised sideways. The fit's RMS stays low (the folded arm's points are hidden), but the raised arm is
// observed foreground no predicted part explains: the coverage test flags it, and the chain re-fit recovers it.
TEST(Tracker, CoverageTestFlagsAndRecoversAFoldedArm) {
  const BodyModel model = BodyModel::DefaultAdult();
  const calib::Rig rig = calib::MakeRingRig();
  Pose truth = PlausiblePose(model, 0.4);
  truth.joint_angles_rad[model.DofIndex("r_upperarm.abd")] = -80 * M_PI / 180;
  truth.joint_angles_rad[model.DofIndex("r_upperarm.flex")] = 0;
  truth.joint_angles_rad[model.DofIndex("r_forearm.flex")] = 15 * M_PI / 180;
  Pose folded = truth;
  folded.joint_angles_rad[model.DofIndex("r_upperarm.abd")] = 10 * M_PI / 180;
  folded.joint_angles_rad[model.DofIndex("r_upperarm.flex")] = -30 * M_PI / 180;
  folded.joint_angles_rad[model.DofIndex("r_forearm.flex")] = 140 * M_PI / 180;
  const auto masks = Render(model, rig, truth);
  for (const bool recovery : {false, true}) {
    TrackerOptions o;
    o.coverage_recovery = recovery;
    o.auto_reinitialise = false;
    // The coverage test alone, forward term only. (With the reverse term at weight 1, the daemon's default, the
    // fit ends at 0.0511 unexplained and is flagged and recovered the same way; with the reverse term plus the
    // extrapolating line search of tracker/BENCHMARKS.md S1 at 0.0495, 49 mm off: just under the threshold.)
    o.reverse_weight = 0;
    Tracker tracker(model, rig, o);
    tracker.SetPose(folded);
    const FrameResult r = tracker.Track(masks);
    const double mpjpe = MpjpeMm(model, r.pose, truth);
    std::printf("recovery=%d: rms %.3f px, unexplained %.4f, iou %.3f, flagged %d, recovered %d, mpjpe %.1f mm, "
                "%d iterations in %d LM solves\n",
                recovery, r.rms_px, r.unexplained_fraction, r.iou, r.coverage_lost, r.recovered, mpjpe, r.iterations,
                r.lm_solves);
    EXPECT_TRUE(r.coverage_lost);  // flagged in both cases (the test runs on the fit, before any recovery)
    if (!recovery) {
      EXPECT_LT(r.rms_px, o.lost_rms_px);  // the residual alone would not have seen it
      EXPECT_GT(r.unexplained_fraction, o.coverage_lost_fraction);
      EXPECT_FALSE(r.recovered);
      EXPECT_GT(mpjpe, 30.0);
    } else {
      EXPECT_TRUE(r.recovered);
      EXPECT_EQ(r.status, TrackStatus::kTracking);
      EXPECT_LT(r.unexplained_fraction, o.coverage_lost_fraction);
      EXPECT_LT(mpjpe, 10.0);
    }
  }
}

// The reverse term (TrackerOptions::reverse_weight) through the Tracker: a right forearm started folded onto its
// upper arm (flexion +115 deg off, the arm raised sideways) with the coverage recovery off. Forward only, the fit
// stays folded (the observed forearm outline is explained by nothing); with the reverse term the same single
// Track() call unfolds it, given visibility updates (re-matching) after every step: with the default 2 per frame
// the matches freeze long before a 115 deg fold is undone (the default is tuned for frame-to-frame motion), and a
// region of interest that holds the true forearm (the samples are taken in the distance transform's box, 20 px
// around the predicted body by default: with it the fit stops at the box's edge, ~75 deg off). FrameResult carries the reverse statistics; rms_px stays the forward RMS.
TEST(Tracker, ReverseTermUnfoldsAFoldedForearmWithoutRecovery) {
  const BodyModel model = BodyModel::DefaultAdult();
  const calib::Rig rig = calib::MakeRingRig();
  Pose truth = Pose::Zero(model);
  truth.joint_angles_rad[model.DofIndex("r_upperarm.abd")] = -1.2;
  truth.joint_angles_rad[model.DofIndex("r_forearm.flex")] = 0.1;
  truth.joint_angles_rad[model.DofIndex("l_upperarm.flex")] = 0.5;
  truth.joint_angles_rad[model.DofIndex("l_forearm.flex")] = 1.2;
  Pose folded = truth;
  folded.joint_angles_rad[model.DofIndex("r_forearm.flex")] = 2.1;
  const auto masks = Render(model, rig, truth);
  const int d = model.DofIndex("r_forearm.flex");
  for (const double w : {0.0, 2.0}) {
    TrackerOptions o;
    o.coverage_lost_fraction = 0;  // no coverage test / recovery: the fit alone
    o.auto_reinitialise = false;
    o.reverse_weight = w;
    o.max_visibility_updates = -1;  // re-match after every accepted step (ICP), as many steps as it takes
    o.max_iterations = 40;
    o.roi_margin_px = 60;  // the outline samples come from the distance transform's box: it must hold the forearm
    Tracker tracker(model, rig, o);
    tracker.SetPose(folded);
    const FrameResult r = tracker.Track(masks);
    const double err = std::abs(r.pose.joint_angles_rad[d] - truth.joint_angles_rad[d]) * 180 / M_PI;
    std::printf("reverse weight %.1f: r_forearm.flex error %.1f deg, mpjpe %.1f mm, rms %.3f px, reverse rms %.3f px "
                "(%d matches), %d iterations\n",
                w, err, MpjpeMm(model, r.pose, truth), r.rms_px, r.reverse_rms_px, r.num_reverse_matches, r.iterations);
    if (w == 0) {
      EXPECT_EQ(r.num_reverse_matches, 0);
      EXPECT_GT(err, 60.0);
      EXPECT_GT(MpjpeMm(model, r.pose, truth), 20.0);
    } else {
      EXPECT_GT(r.num_reverse_matches, 500);
      EXPECT_LT(err, 25.0);  // 1.3 deg measured (14.5 with the uniform rest prior: the hand's flexion takes part)
      EXPECT_LT(MpjpeMm(model, r.pose, truth), 6.0);
    }
  }
  TrackerOptions bad;
  bad.reverse_weight = -1;
  std::string err;
  EXPECT_FALSE(bad.IsValid(&err));
  EXPECT_NE(err.find("reverse_weight"), std::string::npos);
  bad = TrackerOptions();
  bad.reverse_sample_step_px = 0;
  EXPECT_FALSE(bad.IsValid(&err));
}

// One Track() from the truth with a strong rest prior (weight 300, 10x the default) and a tight LM: the two
// rest-prior tests below; `model_scales`: TrackerOptions::rest_prior_model_scales.
FrameResult TrackWithStrongRestPrior(const BodyModel& model, const calib::Rig& rig, const Pose& truth,
                                     const std::vector<cv::Mat>& masks, bool model_scales, double observed_px2) {
  TrackerOptions o;
  o.rest_prior_weight = 300;
  o.rest_prior_model_scales = model_scales;
  o.rest_prior_observed_px2 = observed_px2;
  o.max_iterations = 40;
  o.function_tolerance = 1e-6;
  o.auto_reinitialise = false;
  Tracker tracker(model, rig, o);
  tracker.SetPose(truth);
  return tracker.Track(masks);
}

// The rest prior scaled by observability (rest_prior_observed_px2): a strong uniform rest prior biases an
// observed DOF (the abdomen's 8 deg flexion, the right elbow's 50 deg) towards 0; scaled by s / (s + H_jj), it
// leaves them where the silhouettes put them, while an unobserved DOF (a forearm twist) keeps the full pull.
TEST(Tracker, ObservabilityScaledRestPriorSparesObservedDofs) {
  const BodyModel model = BodyModel::DefaultAdult();
  const calib::Rig rig = calib::MakeRingRig();
  const Pose truth = PlausiblePose(model, 0.9);
  const auto masks = Render(model, rig, truth);
  double err[2][2];
  for (int scaled = 0; scaled < 2; ++scaled) {
    const FrameResult r = TrackWithStrongRestPrior(model, rig, truth, masks, false, scaled ? 1000 : 0);
    int k = 0;
    for (const char* n : {"abdomen.flex", "r_forearm.flex"}) {
      const int d = model.DofIndex(n);
      err[scaled][k++] = std::abs(r.pose.joint_angles_rad[d] - truth.joint_angles_rad[d]) * 180 / M_PI;
    }
    std::printf("rest prior %s: abdomen.flex off by %.3f deg, r_forearm.flex by %.3f deg, rms %.3f px\n",
                scaled ? "scaled" : "uniform", err[scaled][0], err[scaled][1], r.rms_px);
  }
  for (int k = 0; k < 2; ++k) {
    EXPECT_LT(err[1][k], 0.5 * err[0][k]) << k;
    EXPECT_LT(err[1][k], 1.0) << k;  // the abdomen flexion shares its effect with the thorax: 0.6 deg seen
  }
}

// The model's per-DOF rest factors (rest_prior_model_scales): the default model eases the hands' flexion and
// deviation and the spine's bending (factor 0.1), which a strong uniform rest prior pulls towards 0 although the
// silhouettes see them (at weight 300 the hand's deviation 18.4 deg off, 4.8 with the factors; the thorax's side
// bend 2.76 / 0.02). The hand's flexion turns about the same axis as the elbow's, which keeps factor 1: with the
// elbow pulled (3.0 deg), the eased hand flexion takes part of that error (3.3 deg against 1.3), so it is printed,
// not asserted.
TEST(Tracker, ModelRestScalesEaseThePullOnTheirDofs) {
  const BodyModel model = BodyModel::DefaultAdult();
  const calib::Rig rig = calib::MakeRingRig();
  Pose truth = PlausiblePose(model, 0.9);
  truth.joint_angles_rad[model.DofIndex("r_hand.flex")] = 35 * M_PI / 180;
  truth.joint_angles_rad[model.DofIndex("r_hand.dev")] = 25 * M_PI / 180;
  truth.joint_angles_rad[model.DofIndex("thorax.side")] = 12 * M_PI / 180;
  const auto masks = Render(model, rig, truth);
  const char* names[] = {"r_hand.flex", "r_hand.dev", "thorax.side", "r_forearm.flex"};
  double err[2][4];
  for (int scaled = 0; scaled < 2; ++scaled) {
    const FrameResult r = TrackWithStrongRestPrior(model, rig, truth, masks, scaled == 1, 0);
    for (int k = 0; k < 4; ++k) {
      const int d = model.DofIndex(names[k]);
      err[scaled][k] = std::abs(r.pose.joint_angles_rad[d] - truth.joint_angles_rad[d]) * 180 / M_PI;
    }
    std::printf("rest prior %s: off by r_hand.flex %.3f, r_hand.dev %.3f, thorax.side %.3f, r_forearm.flex %.3f deg, "
                "rms %.3f px\n", scaled ? "model scales" : "uniform", err[scaled][0], err[scaled][1], err[scaled][2],
                err[scaled][3], r.rms_px);
  }
  for (int k = 1; k < 3; ++k) EXPECT_LT(err[1][k], 0.4 * err[0][k]) << names[k];
  EXPECT_GT(err[1][3], 0.5 * err[0][3]);  // factor 1: still pulled
}

// A clean, well-tracked frame is not flagged.
TEST(Tracker, CoverageTestDoesNotFlagAGoodFit) {
  const BodyModel model = BodyModel::DefaultAdult();
  const calib::Rig rig = calib::MakeRingRig();
  const Pose truth = PlausiblePose(model, 1.1);
  Tracker tracker(model, rig);
  tracker.SetPose(truth);
  const FrameResult r = tracker.Track(Render(model, rig, truth));
  EXPECT_FALSE(r.coverage_lost);
  EXPECT_GE(r.unexplained_fraction, 0);
  EXPECT_LT(r.unexplained_fraction, 0.01);
  EXPECT_EQ(r.lm_solves, 1);
  ASSERT_EQ(r.unexplained_per_camera.size(), rig.cameras.size());
}

// A lost track (the subject jumps away between two frames) is detected by the residual jump and the tracker
// re-initialises from the silhouettes alone in the same call.
TEST(Tracker, ReinitialisesAfterALostTrack) {
  const BodyModel model = BodyModel::DefaultAdult();
  const calib::Rig rig = calib::MakeRingRig();
  const Motion motion = BuiltinMotion(model, 30, 100);
  TrackerOptions o;
  Tracker tracker(model, rig, o);
  tracker.SetPose(motion.poses[90]);
  FrameResult r = tracker.Track(Render(model, rig, motion.poses[90]));
  ASSERT_EQ(r.status, TrackStatus::kTracking);
  EXPECT_FALSE(r.initialised);
  // The subject reappears 0.8 m away, turned by 100 degrees, in another pose.
  Pose jumped = motion.poses[40];
  jumped.root_translation_m += Eigen::Vector3d(0.8, -0.4, 0);
  jumped.root_rotation = RotationFromVector(Eigen::Vector3d(0, 0, 100 * M_PI / 180)) * jumped.root_rotation;
  r = tracker.Track(Render(model, rig, jumped));
  EXPECT_TRUE(r.initialised);
  EXPECT_EQ(r.status, TrackStatus::kTracking) << TrackStatusName(r.status) << " rms " << r.rms_px;
  EXPECT_LT(MpjpeMm(model, r.pose, jumped), 30.0);
  // And it keeps tracking from there.
  r = tracker.Track(Render(model, rig, jumped));
  EXPECT_FALSE(r.initialised);
  EXPECT_EQ(r.status, TrackStatus::kTracking);
  EXPECT_LT(MpjpeMm(model, r.pose, jumped), 30.0);
}

}  // namespace
}  // namespace conetrack::tracker
