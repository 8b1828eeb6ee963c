#include "tracker/synthetic_scene.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include "calib/synthetic_rig.h"
#include "tracker/motion.h"
#include "tracker/render.h"

namespace conetrack::tracker {
namespace {

Pose TestPose(const BodyModel& m) {
  const Motion motion = BuiltinMotion(m, 30, 100);
  return motion.poses[60];  // arms overhead
}

TEST(SyntheticSceneTest, CleanCaseRendersTheTrackingModelExactly) {
  const BodyModel m = BodyModel::DefaultAdult();
  const calib::Rig rig = calib::MakeRingRig();
  SyntheticScene scene(m, rig, {});
  const Pose pose = TestPose(m);
  SyntheticScene::Frame frame;
  scene.Render(pose, 0, &frame);
  ASSERT_EQ(frame.masks.size(), 6u);
  ASSERT_EQ(frame.images.size(), 6u);
  KinematicsData fk(m);
  ForwardKinematics(m, pose, &fk);
  for (int c = 0; c < 6; ++c) {
    cv::Mat expected;
    RenderSilhouette(m, fk, rig.cameras[c], &expected);
    EXPECT_EQ(cv::countNonZero(frame.masks[c] != expected), 0);
    EXPECT_EQ(cv::countNonZero(frame.clean_masks[c] != expected), 0);
    EXPECT_EQ(frame.images[c].type(), CV_8UC1);
    EXPECT_EQ(frame.images[c].size(), expected.size());
    // The body is visible in the grey image: its mean differs from the background's there.
    const double body = cv::mean(frame.images[c], expected)[0];
    const double bg_there = cv::mean(scene.Background(c), expected)[0];
    EXPECT_GT(std::abs(body - bg_there), 15) << c;
    // Outside the body the image is the background plus sensor noise.
    cv::Mat diff;
    cv::absdiff(frame.images[c], scene.EmptyFrame(c, 0), diff);
    cv::Mat outside;
    cv::erode(expected == 0, outside, cv::Mat(), cv::Point(-1, -1), 3);
    EXPECT_LT(cv::mean(diff, outside)[0], 4.0);
  }
  // Textured and distinct per camera.
  cv::Scalar mean, stddev;
  cv::meanStdDev(scene.Background(0), mean, stddev);
  EXPECT_GT(stddev[0], 15);
  EXPECT_GT(cv::norm(scene.Background(0), scene.Background(1), cv::NORM_L1), 1e6);
  // No calibration error: the tracker's rig is the true rig.
  for (int c = 0; c < 6; ++c)
    EXPECT_LT((scene.tracker_rig().cameras[c].cam_from_world().matrix() - rig.cameras[c].cam_from_world().matrix()).norm(), 1e-15);
}

TEST(SyntheticSceneTest, IsDeterministicFromTheSeed) {
  const BodyModel m = BodyModel::DefaultAdult();
  const calib::Rig rig = calib::MakeRingRig(3);
  SyntheticSceneOptions o;
  o.shape_mismatch = 0.1;
  o.noise.boundary_jitter_px = 1.5;
  o.noise.holes_per_view = 2;
  o.noise.blobs_per_view = 2;
  o.seed = 42;
  SyntheticScene a(m, rig, o), b(m, rig, o);
  SyntheticScene::Frame fa, fb, fc;
  a.Render(TestPose(m), 5, &fa);
  b.Render(TestPose(m), 5, &fb);
  b.Render(TestPose(m), 6, &fc);
  for (int c = 0; c < 3; ++c) {
    EXPECT_EQ(cv::countNonZero(fa.masks[c] != fb.masks[c]), 0);
    EXPECT_EQ(cv::countNonZero(fa.images[c] != fb.images[c]), 0);
    EXPECT_GT(cv::countNonZero(fa.masks[c] != fc.masks[c]), 0);  // noise differs per frame
  }
  o.seed = 43;
  SyntheticScene d(m, rig, o);
  EXPECT_NE(d.part_scales()[3].first, a.part_scales()[3].first);
}

TEST(SyntheticSceneTest, ShapeMismatchScalesPartsWithinTheBound) {
  const BodyModel m = BodyModel::DefaultAdult();
  SyntheticSceneOptions o;
  o.shape_mismatch = 0.1;
  SyntheticScene scene(m, calib::MakeRingRig(2), o);
  double max_dev = 0;
  for (const auto& [ls, rs] : scene.part_scales()) {
    EXPECT_GE(ls, 0.9);
    EXPECT_LE(ls, 1.1);
    EXPECT_GE(rs, 0.9);
    EXPECT_LE(rs, 1.1);
    max_dev = std::max({max_dev, std::abs(ls - 1), std::abs(rs - 1)});
  }
  EXPECT_GT(max_dev, 0.05);
  // The rendered radii differ from the tracking model's by the drawn factors.
  for (int p = 0; p < m.num_parts(); ++p)
    EXPECT_NEAR(scene.render_model().parts()[p].cone.a, m.parts()[p].cone.a * scene.part_scales()[p].second, 1e-12);
  const int shin = m.PartIndex("l_shin"), foot = m.PartIndex("l_foot");
  const double len_t = (m.parts()[foot].joint_in_world_zero - m.parts()[shin].joint_in_world_zero).norm();
  const double len_r = (scene.render_model().parts()[foot].joint_in_world_zero -
                        scene.render_model().parts()[shin].joint_in_world_zero).norm();
  EXPECT_NEAR(len_r / len_t, scene.part_scales()[shin].first, 1e-9);
}

// shape_mismatch_symmetric: each left part takes its right mirror's factors (the right side's draws are those of
// the per-part mismatch), so the body stays symmetric; the per-part mismatch is not.
TEST(SyntheticSceneTest, SymmetricShapeMismatchGivesBothSidesTheSameFactors) {
  const BodyModel m = BodyModel::DefaultAdult();
  SyntheticSceneOptions o;
  o.shape_mismatch = 0.1;
  const SyntheticScene per_part(m, calib::MakeRingRig(2), o);
  o.shape_mismatch_symmetric = true;
  const SyntheticScene symmetric(m, calib::MakeRingRig(2), o);
  int pairs = 0, asymmetric_pairs = 0;
  for (int p = 0; p < m.num_parts(); ++p) {
    const std::string& name = m.parts()[p].name;
    if (name.rfind("r_", 0) == 0) {
      EXPECT_EQ(symmetric.part_scales()[p], per_part.part_scales()[p]) << name;
      continue;
    }
    if (name.rfind("l_", 0) != 0) {
      EXPECT_EQ(symmetric.part_scales()[p], per_part.part_scales()[p]) << name;
      continue;
    }
    const int mirror = m.PartIndex("r_" + name.substr(2));
    ASSERT_GE(mirror, 0) << name;
    ++pairs;
    EXPECT_EQ(symmetric.part_scales()[p], symmetric.part_scales()[mirror]) << name;
    asymmetric_pairs += per_part.part_scales()[p] != per_part.part_scales()[mirror];
    EXPECT_NEAR(symmetric.render_model().parts()[p].cone.a, m.parts()[p].cone.a * symmetric.part_scales()[p].second,
                1e-12)
        << name;
  }
  EXPECT_EQ(pairs, 7);  // clavicle, upper arm, forearm, hand, thigh, shin, foot
  EXPECT_EQ(asymmetric_pairs, pairs);
}

TEST(SyntheticSceneTest, SilhouetteNoiseKnobs) {
  const BodyModel m = BodyModel::DefaultAdult();
  const calib::Rig rig = calib::MakeRingRig(2);
  const Pose pose = TestPose(m);
  SyntheticScene::Frame f;
  {  // Boundary jitter moves the outline by at most its amplitude.
    SyntheticSceneOptions o;
    o.noise.boundary_jitter_px = 2.0;
    SyntheticScene scene(m, rig, o);
    scene.Render(pose, 3, &f, false);
    for (int c = 0; c < 2; ++c) {
      const cv::Mat changed = f.masks[c] != f.clean_masks[c];
      EXPECT_GT(cv::countNonZero(changed), 100);
      cv::Mat inside, outside, inv;
      cv::distanceTransform(f.clean_masks[c], inside, cv::DIST_L2, cv::DIST_MASK_PRECISE);
      cv::bitwise_not(f.clean_masks[c], inv);
      cv::distanceTransform(inv, outside, cv::DIST_L2, cv::DIST_MASK_PRECISE);
      cv::Mat dist = inside + outside;
      double max_dist = 0;
      cv::minMaxLoc(dist, nullptr, &max_dist, nullptr, nullptr, changed);
      EXPECT_LE(max_dist, 2.0 + 0.5 + 1e-3);
    }
  }
  {  // Holes only remove body pixels; blobs only add.
    SyntheticSceneOptions o;
    o.noise.holes_per_view = 4;
    SyntheticScene holes(m, rig, o);
    holes.Render(pose, 1, &f, false);
    EXPECT_EQ(cv::countNonZero(f.masks[0] & ~f.clean_masks[0]), 0);
    EXPECT_GT(cv::countNonZero(f.clean_masks[0] & ~f.masks[0]), 4);
    o.noise.holes_per_view = 0;
    o.noise.blobs_per_view = 4;
    SyntheticScene blobs(m, rig, o);
    blobs.Render(pose, 1, &f, false);
    EXPECT_EQ(cv::countNonZero(f.clean_masks[0] & ~f.masks[0]), 0);
    EXPECT_GT(cv::countNonZero(f.masks[0] & ~f.clean_masks[0]), 4);
  }
}

TEST(SyntheticSceneTest, CalibrationErrorPerturbsOnlyTheTrackersRig) {
  const BodyModel m = BodyModel::DefaultAdult();
  const calib::Rig rig = calib::MakeRingRig();
  SyntheticSceneOptions o;
  o.calibration_error.rotation_deg = 0.2;
  o.calibration_error.translation_mm = 5;
  o.calibration_error.focal_percent = 0.5;
  SyntheticScene scene(m, rig, o);
  double sum_t2 = 0, sum_f = 0;
  for (int c = 0; c < 6; ++c) {
    const auto& t = scene.tracker_rig().cameras[c];
    const auto& r = rig.cameras[c];
    EXPECT_LT((scene.true_rig().cameras[c].center_in_world() - r.center_in_world()).norm(), 1e-15);
    sum_t2 += (t.center_in_world() - r.center_in_world()).squaredNorm() / 3;
    sum_f += std::abs(t.intrinsics().fx / r.intrinsics().fx - 1);
    EXPECT_EQ(t.name(), r.name());
  }
  const double rms_mm = 1000 * std::sqrt(sum_t2 / 6);
  EXPECT_GT(rms_mm, 1.0);
  EXPECT_LT(rms_mm, 15.0);
  EXPECT_GT(sum_f, 0);
  SyntheticSceneOptions bad;
  bad.shape_mismatch = -0.1;
  EXPECT_THROW(SyntheticScene(m, rig, bad), std::invalid_argument);
}

}  // namespace
}  // namespace conetrack::tracker
