// PredictedSilhouettes::Hidden against the plain definition: inside another (occluding) part's polygon by more
// than the margin, or inside one of the part's own caps. Hidden looks up its candidate occluders in a per-camera
// grid of part boxes; these tests check that it gives the same answer as testing every part, and that
// HiddenAtTwoMargins gives Hidden's answers at both of its margins.
#include "tracker/visibility.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>

#include "ring_scene_test_util.h"

namespace conetrack::tracker {
namespace {

bool HiddenByDefinition(const PredictedSilhouettes& sil, int cam, int part, const Eigen::Vector2d& px, double margin,
                        const std::vector<bool>* occluders, double cap_margin) {
  // ConvexPolygon::InsideBy is the definition of "inside by a margin".
  for (int q = 0; q < sil.num_parts(); ++q) {
    if (q == part || (occluders && !(*occluders)[q])) continue;
    if (sil.PartPolygon(cam, q).InsideBy(px, margin)) return true;
  }
  return sil.CapPolygon(cam, part, 0).InsideBy(px, cap_margin) || sil.CapPolygon(cam, part, 1).InsideBy(px, cap_margin);
}

Pose RandomPose(const BodyModel& model, std::mt19937& rng) {
  std::uniform_real_distribution<double> u(0, 1);
  Pose pose = Pose::Zero(model);
  for (int d = 0; d < model.num_joint_dofs(); ++d) {
    const Dof& dof = model.dofs()[d];
    pose.joint_angles_rad[d] = dof.lower_rad + u(rng) * (dof.upper_rad - dof.lower_rad);
  }
  pose.root_rotation = RotationFromVector(Eigen::Vector3d(0.3 * (u(rng) - 0.5), 0.3 * (u(rng) - 0.5), 6 * u(rng)));
  pose.root_translation_m = Eigen::Vector3d(u(rng) - 0.5, u(rng) - 0.5, 0.0) + pose.root_translation_m;
  return pose;
}

TEST(PredictedSilhouettes, HiddenIsTheTestOfEveryPart) {
  RingScene scene;
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(0, 1);
  const int P = scene.model.num_parts(), C = static_cast<int>(scene.rig.cameras.size());
  // Margins the tracker uses (-visibility_margin_px, kReverseMarginPx, the caps' 1 px), the grid's slack edge
  // (-4) and beyond it (-6: Hidden tests every part).
  const double margins[] = {-6.0, -4.0, -2.0, 0.0, 0.5, 1.0};
  long hidden = 0, tested = 0;
  for (int trial = 0; trial < 20; ++trial) {
    scene.Predict(RandomPose(scene.model, rng));
    std::vector<bool> occluders(P);
    for (int q = 0; q < P; ++q) occluders[q] = u(rng) < 0.7;
    for (int c = 0; c < C; ++c) {
      const cv::Rect box = scene.sil.BoundingBox(c);
      if (box.area() == 0) continue;
      for (int k = 0; k < 400; ++k) {
        // Pixels over the body's box and 20 px around it, and the parts' own polygon vertices (on edges).
        Eigen::Vector2d px(box.x - 20 + u(rng) * (box.width + 40), box.y - 20 + u(rng) * (box.height + 40));
        const int part = static_cast<int>(u(rng) * P) % P;
        if (k % 4 == 0) {
          const ConvexPolygon& h = scene.sil.PartPolygon(c, static_cast<int>(u(rng) * P) % P);
          if (h.valid()) px = h.vertices[static_cast<int>(u(rng) * h.num_vertices) % h.num_vertices];
        }
        for (double m : margins)
          for (const std::vector<bool>* occ : {static_cast<const std::vector<bool>*>(nullptr),
                                               static_cast<const std::vector<bool>*>(&occluders)}) {
            const bool expected = HiddenByDefinition(scene.sil, c, part, px, m, occ, 1.0);
            ASSERT_EQ(scene.sil.Hidden(c, part, px, m, occ, 1.0), expected)
                << "trial " << trial << " camera " << c << " part " << part << " pixel " << px.transpose()
                << " margin " << m;
            hidden += expected;
            ++tested;
            // The one-pass test at two margins, against the definition at each (every pair lo <= hi).
            for (double hi : margins) {
              if (hi < m) continue;
              bool hidden_hi = !expected;  // overwritten
              ASSERT_EQ(scene.sil.HiddenAtTwoMargins(c, part, px, m, hi, occ, &hidden_hi, 1.0), expected)
                  << "trial " << trial << " camera " << c << " part " << part << " margins " << m << ", " << hi;
              ASSERT_EQ(hidden_hi, HiddenByDefinition(scene.sil, c, part, px, hi, occ, 1.0))
                  << "trial " << trial << " camera " << c << " part " << part << " margins " << m << ", " << hi;
            }
          }
      }
    }
  }
  // The sample must exercise both answers.
  EXPECT_GT(hidden, tested / 20);
  EXPECT_LT(hidden, tested - tested / 20);
}

TEST(PredictedSilhouettes, HiddenOfANanPixelIsTheTestOfEveryPart) {
  RingScene scene;
  scene.Predict(Pose::Zero(scene.model));
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (const Eigen::Vector2d& px : {Eigen::Vector2d(nan, 300), Eigen::Vector2d(400, nan)})
    for (int part = 0; part < scene.model.num_parts(); ++part) {
      EXPECT_EQ(scene.sil.Hidden(0, part, px, -2.0), HiddenByDefinition(scene.sil, 0, part, px, -2.0, nullptr, 1.0));
      bool hidden_hi = false;
      EXPECT_EQ(scene.sil.HiddenAtTwoMargins(0, part, px, -2.0, 0.5, nullptr, &hidden_hi),
                HiddenByDefinition(scene.sil, 0, part, px, -2.0, nullptr, 1.0));
      EXPECT_EQ(hidden_hi, HiddenByDefinition(scene.sil, 0, part, px, 0.5, nullptr, 1.0));
    }
}

// Rasterise against its definition: a grid pixel is set exactly when its centre (offset + step * (i, j)) lies in
// (or on) a used part's polygon, i.e. Depth >= 0. The whole body's box, on grids of step 1, 2 and 3, with and
// without a part subset; and the silhouette of the exact rendering, for scale. kCentresAndEdges adds pixels
// within a grid pixel of the polygons, and never drops one.
TEST(PredictedSilhouettes, RasteriseFillsThePixelsWhoseCentresAreInside) {
  RingScene scene;
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(0, 1);
  const int P = scene.model.num_parts(), C = static_cast<int>(scene.rig.cameras.size());
  long set = 0, cells = 0, edge_extra = 0, edge_base = 0;
  for (int trial = 0; trial < 6; ++trial) {
    const Pose pose = RandomPose(scene.model, rng);
    const std::vector<cv::Mat> rendered = scene.Render(pose);
    scene.Predict(pose);
    std::vector<bool> use(P);
    for (int q = 0; q < P; ++q) use[q] = u(rng) < 0.6;
    for (int c = 0; c < C; ++c) {
      const cv::Rect box = scene.sil.BoundingBox(c);
      if (box.area() == 0) continue;
      for (int step : {1, 2, 3})
        for (const std::vector<bool>* subset : {static_cast<const std::vector<bool>*>(nullptr),
                                                static_cast<const std::vector<bool>*>(&use)}) {
          const cv::Point offset(box.x - 5, box.y - 5);
          const cv::Size size((box.width + 10) / step, (box.height + 10) / step);
          cv::Mat mask;
          scene.sil.Rasterise(c, subset, offset, step, size, &mask);
          ASSERT_EQ(mask.size(), size);
          long wrong = 0, rendered_diff = 0;
          for (int j = 0; j < size.height; ++j)
            for (int i = 0; i < size.width; ++i) {
              const Eigen::Vector2d centre(offset.x + step * i, offset.y + step * j);
              bool inside = false;
              for (int q = 0; q < P && !inside; ++q)
                inside = (!subset || (*subset)[q]) && scene.sil.PartPolygon(c, q).Depth(centre) >= 0;
              const bool got = mask.at<unsigned char>(j, i) != 0;
              wrong += got != inside;
              set += got;
              ++cells;
              if (!subset && centre.x() < rendered[c].cols && centre.y() < rendered[c].rows)
                rendered_diff += got != (rendered[c].at<unsigned char>(static_cast<int>(centre.y()),
                                                                      static_cast<int>(centre.x())) != 0);
            }
          EXPECT_EQ(wrong, 0) << "trial " << trial << " camera " << c << " step " << step
                              << (subset ? " (subset)" : "");
          // kCentresAndEdges: those pixels and the ones the polygons' edges cross, within a grid pixel of them.
          cv::Mat with_edges;
          scene.sil.Rasterise(c, subset, offset, step, size, &with_edges,
                              PredictedSilhouettes::RasterMode::kCentresAndEdges);
          long missing = 0, far = 0, extra = 0;
          for (int j = 0; j < size.height; ++j)
            for (int i = 0; i < size.width; ++i) {
              const bool exact = mask.at<unsigned char>(j, i) != 0, edged = with_edges.at<unsigned char>(j, i) != 0;
              missing += exact && !edged;
              if (!edged || exact) continue;
              ++extra;
              const Eigen::Vector2d centre(offset.x + step * i, offset.y + step * j);
              double depth = -1e30;
              for (int q = 0; q < P; ++q)
                if (!subset || (*subset)[q]) depth = std::max(depth, scene.sil.PartPolygon(c, q).Depth(centre));
              far += depth < -step;
            }
          EXPECT_EQ(missing, 0) << "trial " << trial << " camera " << c << " step " << step;
          EXPECT_EQ(far, 0) << "trial " << trial << " camera " << c << " step " << step;
          if (!subset) edge_extra += extra, edge_base += cv::countNonZero(mask);
          if (!subset && step == 1) {
            // The hulls of 12 samples per end ellipse lie inside the exact cones: nearly the rendered mask.
            const long area = cv::countNonZero(mask);
            EXPECT_LT(rendered_diff, 0.08 * area) << "trial " << trial << " camera " << c;
          }
        }
    }
  }
  EXPECT_GT(set, cells / 20);
  std::printf("the polygon edges' pixels add %.1f %% to the silhouettes' area (steps 1-3)\n",
              100.0 * edge_extra / std::max(1L, edge_base));
  EXPECT_GT(edge_extra, 0);
}

}  // namespace
}  // namespace conetrack::tracker
