#include "calib/synthetic_rig.h"

#include <gtest/gtest.h>

#include <cmath>

namespace conetrack::calib {
namespace {

// A 1.8 m person (a cylinder of radius 0.3 m, 0..1.9 m high, with margin)
// standing anywhere in the 3 m x 3 m volume must be inside every image.
void ExpectPersonAlwaysVisible(const Rig& rig, double margin_px) {
  int checked = 0;
  for (double px = -1.5; px <= 1.5 + 1e-9; px += 0.25)
    for (double py = -1.5; py <= 1.5 + 1e-9; py += 0.25)
      for (double z = 0.0; z <= 1.9 + 1e-9; z += 0.19)
        for (int a = 0; a < 12; ++a) {
          const double ang = a * M_PI / 6;
          const Eigen::Vector3d p(px + 0.3 * std::cos(ang), py + 0.3 * std::sin(ang), z);
          for (const Camera& cam : rig.cameras) {
            Eigen::Vector2d pix;
            ASSERT_TRUE(cam.Project(p, &pix)) << cam.name();
            ASSERT_TRUE(cam.InImage(pix, margin_px))
                << cam.name() << " does not see " << p.transpose() << " (pixel " << pix.transpose() << ")";
            ++checked;
          }
        }
  EXPECT_GT(checked, 10000);
}

TEST(MakeRingRig, DefaultGeometry) {
  const Rig rig = MakeRingRig();
  ASSERT_EQ(rig.cameras.size(), 6u);
  for (size_t i = 0; i < rig.cameras.size(); ++i) {
    const Camera& cam = rig.cameras[i];
    EXPECT_EQ(cam.width(), 800);
    EXPECT_EQ(cam.height(), 600);
    EXPECT_NEAR(cam.center_in_world().head<2>().norm(), 5.0, 1e-12);
    EXPECT_NEAR(cam.center_in_world().z(), 2.5, 1e-12);
    // Rotation is orthonormal with det +1.
    const Eigen::Matrix3d R = cam.cam_from_world().linear();
    EXPECT_LT((R * R.transpose() - Eigen::Matrix3d::Identity()).norm(), 1e-12);
    EXPECT_NEAR(R.determinant(), 1.0, 1e-12);
    // The look-at point projects to the principal point.
    Eigen::Vector2d pix;
    ASSERT_TRUE(cam.Project(Eigen::Vector3d(0, 0, 0.8), &pix));
    EXPECT_NEAR(pix.x(), cam.intrinsics().cx, 1e-9);
    EXPECT_NEAR(pix.y(), cam.intrinsics().cy, 1e-9);
    // World up points up in the image: a point above the target has smaller v.
    Eigen::Vector2d above;
    ASSERT_TRUE(cam.Project(Eigen::Vector3d(0, 0, 1.5), &above));
    EXPECT_LT(above.y(), pix.y());
    EXPECT_NEAR(above.x(), pix.x(), 1e-6);
  }
  EXPECT_NEAR(rig.cameras[0].center_in_world().y(), 0.0, 1e-12);
  EXPECT_GT(rig.cameras[0].center_in_world().x(), 0.0);
}

TEST(MakeRingRig, PersonAnywhereInVolumeIsInView) {
  ExpectPersonAlwaysVisible(MakeRingRig(), 5.0);
}

TEST(MakeRingRig, PersonInViewWithDistortion) {
  const std::array<double, 8> barrel{-0.12, 0.03, 0.0005, -0.0003, 0, 0, 0, 0};
  const Rig rig = MakeRingRig(6, 5.0, 2.5, 800, 600, 70.0, barrel);
  EXPECT_TRUE(rig.cameras[0].intrinsics().HasDistortion());
  ExpectPersonAlwaysVisible(rig, 5.0);
}

TEST(MakeRingRig, OtherCounts) {
  EXPECT_EQ(MakeRingRig(4).cameras.size(), 4u);
  const Rig rig = MakeRingRig(8, 5.0, 2.0);
  EXPECT_EQ(rig.cameras.size(), 8u);
  EXPECT_NEAR(rig.cameras[2].center_in_world().y(), 5.0, 1e-12);  // 90 degrees
}

}  // namespace
}  // namespace conetrack::calib
