// PredictedSilhouettes::Hidden against the plain definition: inside another (occluding) part's polygon by more
// than the margin, or inside one of the part's own caps. Hidden looks up its candidate occluders in a per-camera
// grid of part boxes; these tests check that it gives the same answer as testing every part.
#include "tracker/visibility.h"

#include <gtest/gtest.h>

#include <cmath>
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
    for (int part = 0; part < scene.model.num_parts(); ++part)
      EXPECT_EQ(scene.sil.Hidden(0, part, px, -2.0), HiddenByDefinition(scene.sil, 0, part, px, -2.0, nullptr, 1.0));
}

}  // namespace
}  // namespace conetrack::tracker
