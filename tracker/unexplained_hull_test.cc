// The multi-view unexplained volume (unexplained_hull.h): a folded forearm leaves a solid that every camera
// sees and the model does not explain; view-specific blobs and a uniformly grown silhouette (the shape-mismatch
// band) do not, although they leave as large an unexplained fraction.
#include "tracker/unexplained_hull.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>
#include <random>

#include "tracker/ring_scene_test_util.h"

namespace conetrack::tracker {
namespace {

struct Scene : RingScene {
  SilhouetteCoverage coverage;
  UnexplainedHull hull;
  // Coverage and volume of `masks` at `pose` (bounds: joint centres +- 0.45 x height, as the tracker).
  UnexplainedHullStats Measure(const Pose& pose, const std::vector<cv::Mat>& masks, CoverageStats* st) {
    Predict(pose);
    coverage.Compute(sil, masks, st);
    Eigen::AlignedBox3d bounds;
    for (int p = 0; p < model.num_parts(); ++p) bounds.extend(fk.world_from_part[p].translation());
    bounds.min().array() -= 0.45 * model.height_m();
    bounds.max().array() += 0.45 * model.height_m();
    return hull.Measure(rig, masks, coverage, bounds);
  }
};

Pose ArmOut(const BodyModel& m) {
  Pose p = Pose::Zero(m);
  p.joint_angles_rad[m.DofIndex("r_upperarm.abd")] = -1.2;
  p.joint_angles_rad[m.DofIndex("r_forearm.flex")] = 0.1;
  p.joint_angles_rad[m.DofIndex("l_upperarm.flex")] = 0.5;
  p.joint_angles_rad[m.DofIndex("l_forearm.flex")] = 1.2;
  return p;
}

TEST(UnexplainedHull, FoldedForearmIsASolidTheExactPoseIsNot) {
  Scene s;
  const Pose truth = ArmOut(s.model);
  Pose folded = truth;
  folded.joint_angles_rad[s.model.DofIndex("r_forearm.flex")] = 2.1;
  const auto masks = s.Render(truth);
  CoverageStats exact_st, folded_st;
  const UnexplainedHullStats exact = s.Measure(truth, masks, &exact_st);
  const UnexplainedHullStats lost = s.Measure(folded, masks, &folded_st);
  std::printf("exact pose: unexplained %.4f, volume %.3f l (%d rays); folded forearm: unexplained %.4f, volume %.3f l "
              "(%d rays, %d voxels)\n",
              exact_st.unexplained, 1000 * exact.volume_m3, exact.rays, folded_st.unexplained,
              1000 * lost.volume_m3, lost.rays, lost.voxels);
  EXPECT_LT(1000 * exact.volume_m3, 0.05);
  EXPECT_GT(folded_st.unexplained, 0.01);
  // The forearm + hand of the default model: ~1.1 + 0.3 litres; their 6-view hull is that or more.
  EXPECT_GT(1000 * lost.volume_m3, 0.8);
  EXPECT_LT(1000 * lost.volume_m3, 10.0);
  // Fewer cameras required to see it unexplained: never less volume.
  UnexplainedHullOptions two;
  two.min_unexplained_cameras = 2;
  s.hull = UnexplainedHull(two);
  CoverageStats st2;
  EXPECT_GE(s.Measure(folded, masks, &st2).volume_m3, lost.volume_m3);
}

TEST(UnexplainedHull, ViewSpecificBlobsAndAGrownSilhouetteAreNoSolid) {
  Scene s;
  const Pose truth = ArmOut(s.model);
  const auto clean = s.Render(truth);
  // Two 24x24 px blobs per view beside the body, at random places (as SyntheticScene's spurious blobs).
  std::mt19937 rng(3);
  auto blobs = clean;
  for (size_t c = 0; c < blobs.size(); ++c) {
    cv::Rect box = cv::boundingRect(blobs[c]);
    for (int k = 0; k < 2; ++k) {
      const int x = box.x - 40 + static_cast<int>(rng() % (box.width + 80));
      const int y = box.y + static_cast<int>(rng() % std::max(1, box.height - 24));
      cv::rectangle(blobs[c], cv::Rect(x, y, 24, 24), cv::Scalar(255), cv::FILLED);
    }
  }
  CoverageStats blob_st;
  const UnexplainedHullStats b = s.Measure(truth, blobs, &blob_st);
  // Every silhouette grown by 3 px (1 px beyond the coverage tolerance): a shape-mismatch band all around. (Grown by
  // 4 px the band does form a shell, 2.2 litres, at an unexplained fraction of 0.25 that the fraction test flags
  // anyway; the noisy CMU runs with 10 % shape mismatch leave 0.01-0.03 and ~0 litres on good frames.)
  auto grown = clean;
  const cv::Mat k = cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(7, 7));
  for (auto& m : grown) cv::dilate(m, m, k);
  CoverageStats grown_st;
  const UnexplainedHullStats g = s.Measure(truth, grown, &grown_st);
  std::printf("blobs: unexplained %.4f, volume %.3f l (%d rays); grown by 3 px: unexplained %.4f, volume %.3f l (%d "
              "rays)\n",
              blob_st.unexplained, 1000 * b.volume_m3, b.rays, grown_st.unexplained, 1000 * g.volume_m3, g.rays);
  EXPECT_GT(blob_st.unexplained, 0.02);  // as large a fraction as a lost forearm
  EXPECT_GT(grown_st.unexplained, 0.02);
  EXPECT_LT(1000 * b.volume_m3, 0.3);
  EXPECT_LT(1000 * g.volume_m3, 0.5);
}

}  // namespace
}  // namespace conetrack::tracker
