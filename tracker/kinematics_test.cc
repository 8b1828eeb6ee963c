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

// HalfTurnLimb (the tracker's roll flip): a nearly straight right arm turned by half a turn about its upper arm's
// bone, the forearm and hand about their own axes. The upper arm's new orientation is exactly the old one turned
// about the bone (3 DOFs inside their limits), so the elbow does not move; the elbow's bend changes sign; the
// forearm's 2 DOFs represent their half turn only approximately (its axis is 7 deg off the flexion's plane), so the
// wrist moves a little. A thigh cannot turn (twist +-60 deg): the residual says so.
TEST(Kinematics, HalfTurnLimbFlipsAStraightArmAboutItsBone) {
  const BodyModel m = BodyModel::DefaultAdult();
  auto set = [&](Pose* p, const char* n, double deg) { p->joint_angles_rad[m.DofIndex(n)] = deg * M_PI / 180; };
  auto get = [&](const Pose& p, const char* n) { return p.joint_angles_rad[m.DofIndex(n)] * 180 / M_PI; };
  Pose pose = Pose::Zero(m);
  pose.root_rotation = RotationFromVector(Eigen::Vector3d(0.1, -0.2, 0.8));
  set(&pose, "r_upperarm.flex", -30), set(&pose, "r_upperarm.twist", -50), set(&pose, "r_upperarm.abd", -5);
  set(&pose, "r_forearm.flex", 4), set(&pose, "r_forearm.twist", -10), set(&pose, "r_hand.flex", 10);
  KinematicsData fk(m), flipped_fk(m);
  ForwardKinematics(m, pose, &fk);
  const int upper = m.PartIndex("r_upperarm"), fore = m.PartIndex("r_forearm"), hand = m.PartIndex("r_hand");
  Pose flipped = pose;
  const double residual = HalfTurnLimb(m, fk, upper, &flipped);
  ForwardKinematics(m, flipped, &flipped_fk);
  EXPECT_LT(residual * 180 / M_PI, 10.0);
  EXPECT_GT(residual * 180 / M_PI, 0.1);  // the forearm's two DOFs cannot turn it exactly
  const Eigen::Vector3d bone = fk.world_from_part[fore].translation() - fk.world_from_part[upper].translation();
  const Eigen::Matrix3d turned =
      Eigen::AngleAxisd(M_PI, bone.normalized()).toRotationMatrix() * fk.world_from_part[upper].linear();
  EXPECT_LT(Eigen::AngleAxisd(turned.transpose() * flipped_fk.world_from_part[upper].linear()).angle(), 1e-9);
  EXPECT_LT((flipped_fk.world_from_part[fore].translation() - fk.world_from_part[fore].translation()).norm(), 1e-9);
  const Eigen::Vector3d forearm = fk.world_from_part[hand].translation() - fk.world_from_part[fore].translation();
  const Eigen::Vector3d flipped_forearm =
      flipped_fk.world_from_part[hand].translation() - flipped_fk.world_from_part[fore].translation();
  const double forearm_deg = std::acos(std::min(1.0, forearm.normalized().dot(flipped_forearm.normalized()))) * 180 / M_PI;
  std::printf("residual %.2f deg, forearm direction moved %.2f deg, elbow flexion %.2f -> %.2f deg\n",
              residual * 180 / M_PI, forearm_deg, get(pose, "r_forearm.flex"), get(flipped, "r_forearm.flex"));
  EXPECT_LT(forearm_deg, 3.0);
  EXPECT_LT(get(flipped, "r_forearm.flex"), 0);  // bent the other way, on the other roll
  EXPECT_GT(std::abs(get(flipped, "r_upperarm.flex") - get(pose, "r_upperarm.flex")), 90);
  // Only the limb's DOFs change.
  for (int d = 0; d < m.num_joint_dofs(); ++d) {
    const int part = m.dofs()[d].part;
    if (part != upper && part != fore && part != hand) {
      EXPECT_EQ(flipped.joint_angles_rad[d], pose.joint_angles_rad[d]) << m.dofs()[d].name;
    }
  }
  Pose leg = pose;
  EXPECT_GT(HalfTurnLimb(m, fk, m.PartIndex("r_thigh"), &leg) * 180 / M_PI, 60);
  EXPECT_THROW(HalfTurnLimb(m, fk, 0, &leg), std::invalid_argument);
}

// RollAboutBone (the tracker's partial roll): the upper arm turned about its bone by 45 deg, the forearm and hand
// carried along (their joint angles unchanged): the elbow stays where it was, the wrist turns about the bone.
TEST(Kinematics, RollAboutBoneTurnsTheLimbRigidly) {
  const BodyModel m = BodyModel::DefaultAdult();
  auto set = [&](Pose* p, const char* n, double deg) { p->joint_angles_rad[m.DofIndex(n)] = deg * M_PI / 180; };
  Pose pose = Pose::Zero(m);
  set(&pose, "r_upperarm.flex", 30), set(&pose, "r_upperarm.twist", -20), set(&pose, "r_upperarm.abd", -40);
  set(&pose, "r_forearm.flex", 15);
  KinematicsData fk(m), turned_fk(m);
  ForwardKinematics(m, pose, &fk);
  const int upper = m.PartIndex("r_upperarm"), fore = m.PartIndex("r_forearm"), hand = m.PartIndex("r_hand");
  Pose turned = pose;
  EXPECT_LT(RollAboutBone(m, fk, upper, M_PI / 4, &turned), 1e-9);
  ForwardKinematics(m, turned, &turned_fk);
  const Eigen::Vector3d shoulder = fk.world_from_part[upper].translation();
  const Eigen::Vector3d bone = (fk.world_from_part[fore].translation() - shoulder).normalized();
  EXPECT_LT((turned_fk.world_from_part[fore].translation() - fk.world_from_part[fore].translation()).norm(), 1e-9);
  const Eigen::Vector3d wrist = Eigen::AngleAxisd(M_PI / 4, bone) * (fk.world_from_part[hand].translation() - shoulder);
  EXPECT_LT((turned_fk.world_from_part[hand].translation() - shoulder - wrist).norm(), 1e-9);
  for (int d : m.parts()[fore].dofs) EXPECT_EQ(turned.joint_angles_rad[d], pose.joint_angles_rad[d]);
  // A thigh cannot take half a turn (its twist stops at +-60 deg): the residual says so.
  Pose far = pose;
  EXPECT_GT(RollAboutBone(m, fk, m.PartIndex("r_thigh"), M_PI, &far), 1.0);
}

}  // namespace
}  // namespace conetrack::tracker
