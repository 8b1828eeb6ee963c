// Tests of the visual-hull carving and of the hull cross-section estimate (hull_carve.h, hull_shape.h):
// masks of a known model rendered by an 8-camera ring, carved, and the half-axes of head, neck, trunk and
// thighs estimated with the (different) default model at the true pose.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "calib/synthetic_rig.h"
#include "tracker/hull_carve.h"
#include "tracker/hull_shape.h"
#include "tracker/render.h"
#include "tracker/silhouette.h"

namespace conetrack::tracker {
namespace {

TEST(HullShape, EllipseMarginalQuantileMatchesSampling) {
  // Uniform points in the unit disc: the q-quantile of |x| is t_q.
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<double> ax;
  while (ax.size() < 200000) {
    const double x = u(rng), y = u(rng);
    if (x * x + y * y <= 1) ax.push_back(std::abs(x));
  }
  std::sort(ax.begin(), ax.end());
  for (double q : {0.5, 0.8, 0.9, 0.95}) {
    EXPECT_NEAR(EllipseMarginalQuantile(q), ax[static_cast<size_t>(q * (ax.size() - 1))], 0.005) << "q " << q;
  }
  EXPECT_NEAR(EllipseMarginalQuantile(0.5), 0.4040, 0.001);
}

struct Scene {
  BodyModel truth, tracking;
  Pose pose;
  calib::Rig rig;
  std::vector<cv::Mat> masks;
};

Scene MakeScene(int width = 1280, int height = 960) {
  Scene s;
  s.tracking = BodyModel::DefaultAdult();
  BodyModel m = s.tracking;
  m = m.WithPartScale(m.PartIndex("head"), 1.0, 0.7, 1.25);     // narrow and long front to back (a horse mask)
  m = m.WithPartScale(m.PartIndex("neck"), 1.0, 1.3, 1.3);
  // Trunk: no part wider at its top than the next one at its bottom (see below: phantom volume above a step).
  m = m.WithPartScale(m.PartIndex("thorax"), 1.0, 1.2, 0.85);
  m = m.WithPartScale(m.PartIndex("abdomen"), 1.0, 1.15, 0.85);
  m = m.WithPartScale(m.PartIndex("pelvis"), 1.0, 0.9, 0.85);
  for (const char* t : {"l_thigh", "r_thigh"}) m = m.WithPartScale(m.PartIndex(t), 1.0, 0.85, 1.15);
  s.truth = m;
  s.pose = Pose::Zero(m);
  s.pose.root_rotation = RotationFromVector(Eigen::Vector3d(0, 0, 0.6));  // heading: not axis-aligned
  // Arms and thighs abducted (away from the trunk and from each other): with the limbs touching the trunk
  // the hull has phantom volumes between them (voxels inside every silhouette but outside the body), which
  // the estimate takes for the trunk. Likewise above a step (a part wider at its top than the next part at
  // its bottom: abdomen b x1.2 under thorax b x0.85 made the thorax's b 21 % large): cameras looking down
  // (here 13 deg) see the step's edge above it, so the hull is not carved there.
  auto set_apart = [&](const std::string& dof, double rad) {
    // The sign that moves the left and right parts apart (the joints' axes are not mirrored).
    const int l = m.DofIndex("l_" + dof), r = m.DofIndex("r_" + dof);
    const int lp = m.PartIndex("l_" + dof.substr(0, dof.find('.'))), rp = m.PartIndex("r_" + dof.substr(0, dof.find('.')));
    double best = -1, best_sl = 1, best_sr = 1;
    for (double sl : {-1.0, 1.0})
      for (double sr : {-1.0, 1.0}) {
        Pose q = s.pose;
        q.joint_angles_rad[l] = sl * rad;
        q.joint_angles_rad[r] = sr * rad;
        KinematicsData fk(m);
        ForwardKinematics(m, q, &fk);
        const Eigen::Vector3d el = fk.world_from_part[lp] * Eigen::Vector3d(0, 0, -0.3);
        const Eigen::Vector3d er = fk.world_from_part[rp] * Eigen::Vector3d(0, 0, -0.3);
        if ((el - er).norm() > best) best = (el - er).norm(), best_sl = sl, best_sr = sr;
      }
    s.pose.joint_angles_rad[l] = best_sl * rad;
    s.pose.joint_angles_rad[r] = best_sr * rad;
  };
  set_apart("upperarm.abd", 1.4);
  set_apart("thigh.abd", 0.3);
  s.rig = calib::MakeRingRig(8, 3.0, 1.6, width, height, 60.0, {}, 0.9);
  KinematicsData fk(m);
  ForwardKinematics(m, s.pose, &fk);
  s.masks.resize(s.rig.cameras.size());
  for (size_t c = 0; c < s.rig.cameras.size(); ++c) RenderSilhouette(m, fk, s.rig.cameras[c], &s.masks[c]);
  return s;
}

TEST(HullShape, CarvedHullReprojectsOntoTheMasks) {
  const Scene s = MakeScene(320, 240);  // pixels (~11 mm at 3 m) larger than the voxels (8 mm)
  const VoxelHull hull = CarveVisualHullAround(s.rig, s.masks, s.pose.root_translation_m, 1.5, 0.008, 0.016);
  ASSERT_GT(hull.Occupied(), 1000u);
  Eigen::Vector3d lo, hi;
  ASSERT_TRUE(hull.Bounds(&lo, &hi));
  EXPECT_NEAR(hi.z() - lo.z(), s.truth.height_m(), 0.06);  // standing: the hull is as tall as the body
  for (size_t c = 0; c < s.rig.cameras.size(); ++c)
    EXPECT_GT(MaskIoU(ReprojectVisualHull(hull, s.rig.cameras[c]), s.masks[c]), 0.9) << "camera " << c;
  // Nothing survives empty masks.
  std::vector<cv::Mat> empty;
  for (const cv::Mat& m : s.masks) empty.push_back(cv::Mat::zeros(m.size(), CV_8UC1));
  EXPECT_EQ(CarveVisualHullAround(s.rig, empty, s.pose.root_translation_m, 1.5, 0.008, 0.016).nx, 0);
}

TEST(HullShape, EstimatesKnownHalfAxes) {
  const Scene s = MakeScene();
  HullShapeOptions o;
  o.parts = {"head", "neck", "pelvis", "abdomen", "thorax", "l_thigh", "r_thigh"};
  o.voxel_m = 0.006;
  const VoxelHull hull = CarveVisualHullAround(s.rig, s.masks, s.pose.root_translation_m, 1.5, o.voxel_m, 0.02);
  const std::vector<PartSection> sec = EstimatePartSections(s.tracking, s.pose, hull.OccupiedCentres(), &s.rig, o);
  ASSERT_EQ(sec.size(), o.parts.size());
  for (const PartSection& p : sec) {
    const Cone& truth = s.truth.parts()[p.part].cone;
    ASSERT_TRUE(p.ok) << p.name << ": " << p.voxels << " voxels";
    // The hull of 8 views circumscribes the section (an octagon around the ellipse) and the voxels add
    // ~ half a voxel: the estimate is slightly large; 12 % covers both, while the model's own half-axes are
    // 10-30 % off (15-30 % for every b).
    EXPECT_NEAR(p.a / truth.a, 1.0, 0.12) << p.name << " a " << p.a << " true " << truth.a;
    EXPECT_NEAR(p.b / truth.b, 1.0, 0.12) << p.name << " b " << p.b << " true " << truth.b;
  }
  // Applied: the tracking model's cones take the estimates (the head's a moves from 0.075 to ~0.053).
  std::string log;
  const BodyModel fitted = ApplyPartSections(s.tracking, sec, o, &log);
  for (const char* n : {"head", "thorax", "l_thigh", "r_thigh"}) {
    const int p = fitted.PartIndex(n);
    EXPECT_NEAR(fitted.parts()[p].cone.a / s.truth.parts()[p].cone.a, 1.0, 0.12) << n << "\n" << log;
    EXPECT_NEAR(fitted.parts()[p].cone.b / s.truth.parts()[p].cone.b, 1.0, 0.12) << n << "\n" << log;
  }
  // Lengths and the other parts are untouched.
  const int arm = fitted.PartIndex("l_forearm");
  EXPECT_DOUBLE_EQ(fitted.parts()[arm].cone.a, s.tracking.parts()[arm].cone.a);
  EXPECT_DOUBLE_EQ(fitted.parts()[fitted.PartIndex("head")].cone.z2,
                   s.tracking.parts()[s.tracking.PartIndex("head")].cone.z2);
  // A change beyond max_change is clamped.
  HullShapeOptions tight = o;
  tight.max_change = 0.1;
  const BodyModel clamped = ApplyPartSections(s.tracking, sec, tight);
  const int head = clamped.PartIndex("head");
  EXPECT_NEAR(clamped.parts()[head].cone.a, 0.9 * s.tracking.parts()[head].cone.a, 1e-12);
}

}  // namespace
}  // namespace conetrack::tracker

namespace conetrack::tracker {
namespace {

TEST(HullShape, CompareWithHullSeparatesRightFromWrongPose) {
  const Scene s = MakeScene(320, 240);
  const VoxelHull hull = CarveVisualHullAround(s.rig, s.masks, s.pose.root_translation_m, 1.5, 0.02, 0.04);
  const HullAgreement right = CompareWithHull(s.truth, s.pose, hull);
  // The true pose: its volume is inside its own hull up to the voxel edges (2 cm voxels on 3-10 cm radii: ~7 %),
  // and it explains most of the hull
  // (the rest: phantom volume and voxels straddling the surface).
  EXPECT_LT(right.outside, 0.1);
  EXPECT_LT(right.unexplained, 0.35);
  // The same body turned by 90 degrees about its vertical axis and bent forward: clearly worse in both terms.
  Pose wrong = s.pose;
  wrong.root_rotation = RotationFromVector(Eigen::Vector3d(0, 0, 0.6 + M_PI / 2));
  wrong.joint_angles_rad[s.truth.DofIndex("abdomen.flex")] = 0.6;
  const HullAgreement bad = CompareWithHull(s.truth, wrong, hull);
  EXPECT_GT(bad.outside, right.outside + 0.15);
  EXPECT_GT(bad.unexplained, right.unexplained + 0.1);
}

}  // namespace
}  // namespace conetrack::tracker
