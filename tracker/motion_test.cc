#include "tracker/motion.h"

#include <gtest/gtest.h>

#include <cmath>

namespace conetrack::tracker {
namespace {

TEST(MotionTest, BuiltinMotionIsWithinLimitsSmoothAndMovesEverything) {
  for (const double height : {1.75, 1.55, 1.95}) {
    const BodyModel m = BodyModel::DefaultAdult().Scaled(height);
    const double fps = 30;
    const int frames = static_cast<int>(BuiltinMotionCycleSeconds() * fps);
    const Motion motion = BuiltinMotion(m, fps, frames);
    ASSERT_EQ(motion.num_frames(), frames);
    EXPECT_EQ(motion.fps, fps);
    Eigen::VectorXd lo = motion.poses[0].joint_angles_rad, hi = lo;
    double max_speed_deg_s = 0, max_root_speed = 0, min_yaw = 0, max_yaw = 0, min_root_z = 10;
    KinematicsData fk(m);
    const int l_foot = m.PartIndex("l_foot"), r_foot = m.PartIndex("r_foot");
    const double ankle_z0 = m.parts()[l_foot].joint_in_world_zero.z();
    for (int f = 0; f < frames; ++f) {
      const Pose& p = motion.poses[f];
      ASSERT_EQ(p.joint_angles_rad.size(), m.num_joint_dofs());
      for (int d = 0; d < m.num_joint_dofs(); ++d) {
        EXPECT_GE(p.joint_angles_rad[d], m.dofs()[d].lower_rad - 1e-12) << m.dofs()[d].name << " frame " << f;
        EXPECT_LE(p.joint_angles_rad[d], m.dofs()[d].upper_rad + 1e-12) << m.dofs()[d].name << " frame " << f;
      }
      lo = lo.cwiseMin(p.joint_angles_rad);
      hi = hi.cwiseMax(p.joint_angles_rad);
      if (f > 0) {
        const Eigen::VectorXd d = p.Minus(motion.poses[f - 1]);
        max_speed_deg_s = std::max(max_speed_deg_s, d.tail(m.num_joint_dofs()).cwiseAbs().maxCoeff() * fps * 180 / M_PI);
        max_root_speed = std::max(max_root_speed, d.segment<3>(3).norm() * fps);
      }
      const double yaw = std::atan2(p.root_rotation(1, 1), p.root_rotation(0, 1)) - M_PI / 2;
      min_yaw = std::min(min_yaw, yaw);
      max_yaw = std::max(max_yaw, yaw);
      min_root_z = std::min(min_root_z, p.root_translation_m.z());
      // Feet on the floor: the lower ankle stays at its zero-pose height.
      ForwardKinematics(m, p, &fk);
      const double zmin = std::min(fk.world_from_part[l_foot].translation().z(), fk.world_from_part[r_foot].translation().z());
      EXPECT_NEAR(zmin, ankle_z0, 1e-9);
    }
    // Realistic speeds: no joint faster than 300 deg/s (normal gait reaches ~350 at the knee), the root slower than 1.5 m/s.
    EXPECT_LT(max_speed_deg_s, 300);
    EXPECT_GT(max_speed_deg_s, 60);
    EXPECT_LT(max_root_speed, 1.5);
    // The motion contains the announced parts.
    const auto range_deg = [&](const char* dof) {
      const int d = m.DofIndex(dof);
      return (hi[d] - lo[d]) * 180 / M_PI;
    };
    EXPECT_GT(range_deg("l_upperarm.abd"), 140);   // arms raised overhead
    EXPECT_GT(range_deg("r_upperarm.abd"), 140);
    EXPECT_GT(range_deg("abdomen.flex"), 25);      // lean forward
    EXPECT_GT(range_deg("l_shin.flex"), 100);      // squat
    EXPECT_GT(range_deg("r_thigh.flex"), 100);
    EXPECT_GT(max_yaw - min_yaw, 80 * M_PI / 180);  // turn
    EXPECT_LT(min_root_z, m.parts()[0].joint_in_world_zero.z() - 0.3);  // squat lowers the pelvis
    int moving = 0;
    for (int d = 0; d < m.num_joint_dofs(); ++d) moving += (hi[d] - lo[d]) > 2 * M_PI / 180;
    EXPECT_GE(moving, 30);
  }
}

TEST(MotionTest, BuiltinMotionRepeatsItsCycle) {
  const BodyModel m = BodyModel::DefaultAdult();
  const Motion a = BuiltinMotion(m, 10, 215);
  const int period = static_cast<int>(BuiltinMotionCycleSeconds() * 10);
  EXPECT_LT((a.poses[3].ToVector() - a.poses[3 + period].ToVector()).norm(), 1e-9);
}

TEST(MotionTest, ResampleInterpolatesLinearlyAndSlerpsTheRoot) {
  const BodyModel m = BodyModel::DefaultAdult();
  Motion src;
  src.fps = 120;
  const int n = 121;  // 1 s
  for (int i = 0; i < n; ++i) {
    Pose p = Pose::Zero(m);
    const double t = i / 120.0;
    p.joint_angles_rad.setConstant(0.3 * t);
    p.root_translation_m = Eigen::Vector3d(t, -2 * t, 0.9);
    p.root_rotation = Eigen::AngleAxisd(1.2 * t, Eigen::Vector3d(0, 0.6, 0.8)).toRotationMatrix();
    src.poses.push_back(p);
  }
  const Motion dst = ResampleMotion(src, 30);
  ASSERT_EQ(dst.num_frames(), 31);
  EXPECT_EQ(dst.fps, 30);
  for (int i = 0; i < dst.num_frames(); ++i) {
    const double t = i / 30.0;
    EXPECT_NEAR(dst.poses[i].joint_angles_rad[5], 0.3 * t, 1e-12);
    EXPECT_NEAR((dst.poses[i].root_translation_m - Eigen::Vector3d(t, -2 * t, 0.9)).norm(), 0, 1e-12);
    const Eigen::Matrix3d R = Eigen::AngleAxisd(1.2 * t, Eigen::Vector3d(0, 0.6, 0.8)).toRotationMatrix();
    EXPECT_LT((dst.poses[i].root_rotation - R).norm(), 1e-9);
  }
  // Between samples (a 25 fps target does not hit the source grid).
  const Motion odd = ResampleMotion(src, 25);
  ASSERT_EQ(odd.num_frames(), 26);
  EXPECT_NEAR(odd.poses[7].joint_angles_rad[0], 0.3 * 7 / 25.0, 1e-12);
  const Eigen::Matrix3d R = Eigen::AngleAxisd(1.2 * 7 / 25.0, Eigen::Vector3d(0, 0.6, 0.8)).toRotationMatrix();
  EXPECT_LT((odd.poses[7].root_rotation - R).norm(), 1e-9);
}

}  // namespace
}  // namespace conetrack::tracker
