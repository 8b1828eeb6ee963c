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

// Compute's counts and unexplained grids against a plain per-sample count over the same boxes and rasters, on
// masks with speckle (blocks of the background skip that are not empty) and a body near the image's right edge
// (boxes clipped there, blocks that would read past the row), for several steps and bands.
TEST(SilhouetteCoverage, CountsEqualAPlainCountOfEverySample) {
  Scene s;
  Pose truth = ArmRaised(s.model);
  truth.root_translation_m.x() += 2.2;  // towards the edge of some views
  auto masks = s.Render(truth);
  cv::RNG rng(7);
  for (auto& m : masks)
    for (int k = 0; k < 400; ++k) m.at<unsigned char>(rng.uniform(0, m.rows), rng.uniform(0, m.cols)) = 255;
  Pose predicted = truth;
  predicted.joint_angles_rad[s.model.DofIndex("l_thigh.flex")] = 0.4;
  s.Predict(predicted);
  int clipped_right = 0;
  for (int step : {1, 2, 3}) {
    for (double band : {0.0, 2.0}) {
      CoverageOptions o;
      o.step = step;
      o.dilate_px = band;
      SilhouetteCoverage cov(o);
      CoverageStats st;
      cov.Compute(s.sil, masks, &st);
      const int r = static_cast<int>(std::lround(band / step));
      for (size_t c = 0; c < masks.size(); ++c) {
        const cv::Rect box = cov.UnexplainedBox(static_cast<int>(c));
        ASSERT_GT(box.area(), 0);
        clipped_right += box.x + box.width == masks[c].cols;
        const cv::Size size((box.width + step - 1) / step, (box.height + step - 1) / step);
        cv::Mat edges, exact, tolerant;
        s.sil.Rasterise(static_cast<int>(c), nullptr, box.tl(), step, size, &edges,
                        PredictedSilhouettes::RasterMode::kCentresAndEdges);
        s.sil.Rasterise(static_cast<int>(c), nullptr, box.tl(), step, size, &exact,
                        PredictedSilhouettes::RasterMode::kCentres);
        tolerant = edges;
        if (r > 0)
          cv::dilate(edges, tolerant, cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(2 * r + 1, 2 * r + 1)));
        long observed = 0, unexplained = 0, inter = 0, uni = 0, grid_mismatch = 0;
        for (int j = 0; j < size.height; ++j)
          for (int i = 0; i < size.width; ++i) {
            const bool ob = masks[c].at<unsigned char>(box.y + j * step, box.x + i * step) != 0;
            const bool pr = exact.at<unsigned char>(j, i) != 0, tol = tolerant.at<unsigned char>(j, i) != 0;
            observed += ob;
            unexplained += ob && !tol;
            inter += ob && pr;
            uni += ob || pr;
            grid_mismatch += (cov.UnexplainedGrid(static_cast<int>(c)).at<unsigned char>(j, i) != 0) != (ob && !tol);
          }
        SCOPED_TRACE("step " + std::to_string(step) + " band " + std::to_string(band) + " camera " +
                     std::to_string(c));
        EXPECT_EQ(grid_mismatch, 0);
        EXPECT_EQ(st.observed_px_per_camera[c], observed * step * step);
        EXPECT_EQ(st.iou_per_camera[c], static_cast<double>(inter) / uni);
        EXPECT_EQ(st.unexplained_per_camera[c], static_cast<double>(unexplained) / observed);
      }
    }
  }
  EXPECT_GT(clipped_right, 0);  // the edge case was exercised
}

}  // namespace
}  // namespace conetrack::tracker
