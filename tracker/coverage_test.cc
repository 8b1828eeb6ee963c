#include "tracker/coverage.h"

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "tracker/ring_scene_test_util.h"

namespace conetrack::tracker {
namespace {

using Scene = RingScene;

Pose ArmRaised(const BodyModel& m) {
  Pose p = Pose::Zero(m);
  p.joint_angles_rad[m.DofIndex("r_upperarm.abd")] = -80 * M_PI / 180;
  return p;
}

// The predicted union of the true pose explains its own rendering: nothing unexplained, IoU near 1.
TEST(SilhouetteCoverage, ExactPoseExplainsItsSilhouette) {
  Scene s;
  const Pose truth = ArmRaised(s.model);
  const auto masks = s.Render(truth);
  s.Predict(truth);
  SilhouetteCoverage cov;
  CoverageStats st;
  cov.Compute(s.sil, masks, &st);
  ASSERT_EQ(st.unexplained_per_camera.size(), s.rig.cameras.size());
  EXPECT_LT(st.unexplained, 0.005);
  EXPECT_LT(st.max_unexplained, 0.01);
  EXPECT_GT(st.iou, 0.95);  // the hulls of 12 samples per end ellipse, inside the rendered cones by < 0.5 px
  for (int px : st.observed_px_per_camera) EXPECT_GT(px, 3000);
}

// The lost-track case the chamfer misses: the raised arm observed, the model's arm hanging inside the torso's
// outline. The unexplained fraction is the raised arm's share of the silhouette (several %), in most cameras.
TEST(SilhouetteCoverage, MissingLimbIsUnexplained) {
  Scene s;
  const auto masks = s.Render(ArmRaised(s.model));
  s.Predict(Pose::Zero(s.model));
  SilhouetteCoverage cov;
  CoverageStats st;
  cov.Compute(s.sil, masks, &st);
  EXPECT_GT(st.unexplained, 0.05);
  int cams = 0;
  for (double u : st.unexplained_per_camera) cams += u > 0.03;
  EXPECT_GE(cams, 4);
  // Only the parts that count: without the right arm's parts, the raised arm is unexplained even at the truth.
  s.Predict(ArmRaised(s.model));
  std::vector<bool> use(s.model.num_parts(), true);
  for (const char* n : {"r_upperarm", "r_forearm", "r_hand"}) use[s.model.PartIndex(n)] = false;
  CoverageStats partial;
  cov.Compute(s.sil, masks, &partial, &use);
  EXPECT_GT(partial.unexplained, 0.05);
}

// The tolerance band: a silhouette grown by 1 px (the jitter / shape mismatch scale) stays explained with the
// default 2 px band, and is not without it.
TEST(SilhouetteCoverage, ToleranceBandAbsorbsBoundaryNoise) {
  Scene s;
  const Pose truth = ArmRaised(s.model);
  auto masks = s.Render(truth);
  const cv::Mat k = cv::getStructuringElement(cv::MORPH_RECT, cv::Size(3, 3));
  for (auto& m : masks) cv::dilate(m, m, k);
  s.Predict(truth);
  CoverageStats with_band, without;
  SilhouetteCoverage(CoverageOptions{}).Compute(s.sil, masks, &with_band);
  CoverageOptions strict;
  strict.dilate_px = 0;
  strict.step = 1;
  SilhouetteCoverage(strict).Compute(s.sil, masks, &without);
  EXPECT_LT(with_band.unexplained, 0.01);
  EXPECT_GT(without.unexplained, 2 * with_band.unexplained);
  EXPECT_GT(without.unexplained, 0.02);
}

}  // namespace
}  // namespace conetrack::tracker
