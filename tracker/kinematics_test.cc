// Kinematics: finite-difference checks of J_H (eq. 54) at random poses,
// the tangent-space Plus/Minus, gimbal-lock freedom of the root, and the
// joint-angle fit used by retargeting.
#include "tracker/kinematics.h"

#include <gtest/gtest.h>

#include <random>

namespace conetrack::tracker {
namespace {

Pose RandomPose(const BodyModel& m, std::mt19937& rng) {
  std::uniform_real_distribution<double> u(0.0, 1.0), s(-1.0, 1.0);
  Pose p = Pose::Zero(m);
  p.root_rotation = RotationFromVector(Eigen::Vector3d(s(rng), s(rng), s(rng)) * 1.5);
  p.root_translation_m += Eigen::Vector3d(s(rng), s(rng), 0.2 * s(rng));
  for (int i = 0; i < m.num_joint_dofs(); ++i) {
    const Dof& d = m.dofs()[i];
    p.joint_angles_rad[i] = d.lower_rad + (d.upper_rad - d.lower_rad) * u(rng);
  }
  return p;
}

TEST(Kinematics, ZeroPosePutsJointsWhereTheFileSays) {
  const BodyModel m = BodyModel::DefaultAdult();
  KinematicsData data(m);
  ForwardKinematics(m, Pose::Zero(m), &data);
  for (int i = 0; i < m.num_parts(); ++i) {
    EXPECT_TRUE(data.world_from_part[i].translation().isApprox(m.parts()[i].joint_in_world_zero, 1e-12))
        << m.parts()[i].name;
    EXPECT_TRUE(data.world_from_part[i].linear().isIdentity(1e-12));
  }
}

// For a point rigidly attached to a part, d X / d phi_j (central differences
// through Pose::Plus) must equal Omega_j x X + V_j from J_H.
TEST(Kinematics, ScrewJacobianMatchesFiniteDifferences) {
  const BodyModel m = BodyModel::DefaultAdult();
  std::mt19937 rng(42);
  KinematicsData data(m), plus(m), minus(m);
  double worst = 0;
  for (int trial = 0; trial < 20; ++trial) {
    const Pose pose = RandomPose(m, rng);
    ForwardKinematics(m, pose, &data, /*with_screws=*/true);
    for (int part = 0; part < m.num_parts(); ++part) {
      const Eigen::Vector3d x_in_part(0.03, -0.02, 0.1);
      const Eigen::Vector3d X = data.world_from_part[part] * x_in_part;
      const auto J = PartScrewJacobian(m, data, part);
      for (int j = 0; j < m.num_params(); ++j) {
        const double h = 1e-6;
        Eigen::VectorXd d = Eigen::VectorXd::Zero(m.num_params());
        d[j] = h;
        Pose pp = pose, pm = pose;
        pp.Plus(d);
        pm.Plus(-d);
        ForwardKinematics(m, pp, &plus);
        ForwardKinematics(m, pm, &minus);
        const Eigen::Vector3d fd = (plus.world_from_part[part] * x_in_part - minus.world_from_part[part] * x_in_part) / (2 * h);
        const Eigen::Vector3d an = J.col(j).head<3>().cross(X) + J.col(j).tail<3>();
        const double err = (fd - an).norm() / std::max(1.0, fd.norm());
        worst = std::max(worst, err);
        ASSERT_LT(err, 1e-6) << "part " << m.parts()[part].name << " param " << m.ParamNames()[j];
        // Rotational velocity: dR/dphi_j R^T = [Omega_j]x
        const Eigen::Matrix3d dR = (plus.world_from_part[part].linear() - minus.world_from_part[part].linear()) / (2 * h);
        const Eigen::Matrix3d W = dR * data.world_from_part[part].linear().transpose();
        ASSERT_LT((W - Skew(J.col(j).head<3>())).norm(), 1e-6);
      }
    }
  }
  RecordProperty("worst_relative_error", std::to_string(worst));
}

TEST(Kinematics, PlusMinusRoundTrip) {
  const BodyModel m = BodyModel::DefaultAdult();
  std::mt19937 rng(3);
  for (int t = 0; t < 20; ++t) {
    const Pose a = RandomPose(m, rng), b = RandomPose(m, rng);
    Pose c = b;
    c.Plus(a.Minus(b));
    EXPECT_TRUE(c.root_rotation.isApprox(a.root_rotation, 1e-9));
    EXPECT_TRUE(c.root_translation_m.isApprox(a.root_translation_m, 1e-12));
    EXPECT_TRUE(c.joint_angles_rad.isApprox(a.joint_angles_rad, 1e-12));
    const Pose v = Pose::FromVector(a.ToVector());
    EXPECT_TRUE(v.root_rotation.isApprox(a.root_rotation, 1e-9));
  }
}

// The paper's Rz Ry Rx locks at a middle angle of 90 degrees: there the three
// rotation columns of J_H span only 2 dimensions. Ours must keep rank 3 at
// every orientation, including that one.
TEST(Kinematics, RootRotationHasNoGimbalLock) {
  const BodyModel m = BodyModel::DefaultAdult();
  KinematicsData data(m);
  for (double pitch : {0.0, M_PI / 2, -M_PI / 2, M_PI / 2 - 1e-9}) {
    Pose p = Pose::Zero(m);
    p.root_rotation = (Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitY()) *
                       Eigen::AngleAxisd(-0.4, Eigen::Vector3d::UnitX())).toRotationMatrix();
    ForwardKinematics(m, p, &data, true);
    Eigen::JacobiSVD<Eigen::MatrixXd> svd(data.screws.leftCols(6));
    EXPECT_GT(svd.singularValues().minCoeff(), 0.5) << "pitch " << pitch;
    // and a full turn of increments keeps R a rotation
    for (int i = 0; i < 1000; ++i) {
      Eigen::VectorXd d = Eigen::VectorXd::Zero(m.num_params());
      d.head<3>() << 0.01, 0.02, -0.015;
      p.Plus(d);
    }
    EXPECT_NEAR((p.root_rotation.transpose() * p.root_rotation - Eigen::Matrix3d::Identity()).norm(), 0, 1e-12);
    EXPECT_NEAR(p.root_rotation.determinant(), 1.0, 1e-12);
  }
}

TEST(Kinematics, FitJointAnglesInvertsJointRotation) {
  const BodyModel m = BodyModel::DefaultAdult();
  std::mt19937 rng(9);
  for (int t = 0; t < 10; ++t) {
    const Pose truth = RandomPose(m, rng);
    for (int part = 1; part < m.num_parts(); ++part) {
      const Eigen::Matrix3d R = JointRotation(m, part, truth.joint_angles_rad);
      Eigen::VectorXd q = Eigen::VectorXd::Zero(m.num_joint_dofs());
      FitJointAngles(m, part, R, false, &q);
      EXPECT_TRUE(JointRotation(m, part, q).isApprox(R, 1e-8)) << m.parts()[part].name;
      if (m.parts()[part].dofs.size() == 3) {
        for (int d : m.parts()[part].dofs) EXPECT_NEAR(q[d], truth.joint_angles_rad[d], 1e-8) << m.dofs()[d].name;
      }
    }
  }
}

TEST(Kinematics, LimitsAreEnforcedByClamp) {
  const BodyModel m = BodyModel::DefaultAdult();
  Pose p = Pose::Zero(m);
  const int knee = m.DofIndex("l_shin.flex");
  ASSERT_GE(knee, 0);
  p.joint_angles_rad[knee] = 1.0;  // hyperextended by 57 degrees
  EXPECT_EQ(p.ClampToLimits(m), 1);
  EXPECT_NEAR(p.joint_angles_rad[knee], m.dofs()[knee].upper_rad, 1e-15);
}

}  // namespace
}  // namespace conetrack::tracker
