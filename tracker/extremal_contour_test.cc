#include "tracker/extremal_contour.h"

#include <gtest/gtest.h>

#include <opencv2/core.hpp>
#include <random>

#include "calib/synthetic_rig.h"
#include "tracker/kinematics.h"
#include "tracker/render.h"
#include "tracker/visibility.h"

namespace conetrack::tracker {
namespace {

Eigen::Isometry3d RandomIsometry(std::mt19937& rng, double trans) {
  std::uniform_real_distribution<double> u(-1, 1);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = RotationFromVector(Eigen::Vector3d(u(rng), u(rng), u(rng)) * 2.0);
  T.translation() = Eigen::Vector3d(u(rng), u(rng), u(rng)) * trans;
  return T;
}

Cone RandomCone(std::mt19937& rng) {
  std::uniform_real_distribution<double> u(0, 1);
  Cone c;
  c.a = 0.03 + 0.15 * u(rng);
  c.b = 0.03 + 0.15 * u(rng);
  c.z1 = -0.1 * u(rng);
  c.z2 = c.z1 + 0.1 + 0.4 * u(rng);
  c.k = (u(rng) - 0.7) * 1.5;  // tapering both ways, apex outside [z1, z2]
  return c;
}

// Applies a small screw motion about the world origin: X -> exp(e [w]) X + e v.
Eigen::Isometry3d Moved(const Eigen::Isometry3d& T, const Eigen::Matrix<double, 6, 1>& screw, double e) {
  Eigen::Isometry3d M = Eigen::Isometry3d::Identity();
  M.linear() = RotationFromVector(screw.head<3>() * e);
  M.translation() = screw.tail<3>() * e;
  return M * T;
}

double NearestRoot(const ContourGenerator& g, double theta) {
  const double d0 = std::abs(std::remainder(g.theta[0] - theta, 2 * M_PI));
  const double d1 = std::abs(std::remainder(g.theta[1] - theta, 2 * M_PI));
  return theta + std::remainder((d0 <= d1 ? g.theta[0] : g.theta[1]) - theta, 2 * M_PI);
}

TEST(ExtremalContour, ConstraintEq6HoldsAtRulings) {
  std::mt19937 rng(1);
  int tested = 0;
  for (int trial = 0; trial < 2000; ++trial) {
    const Cone cone = RandomCone(rng);
    const Eigen::Isometry3d T = RandomIsometry(rng, 1.0);
    std::uniform_real_distribution<double> u(-6, 6);
    const Eigen::Vector3d C(u(rng), u(rng), u(rng));
    const ContourGenerator g = SolveContourGenerator(cone, T, C);
    if (!g.valid) continue;
    ++tested;
    const Eigen::Vector3d m = T.linear().transpose() * (T.translation() - C);
    for (int r = 0; r < 2; ++r) {
      EXPECT_NEAR(g.F * std::cos(g.theta[r]) + g.G * std::sin(g.theta[r]) + g.H, 0.0, 1e-12);
      for (double z : {cone.z1, 0.5 * (cone.z1 + cone.z2), cone.z2}) {
        // (X + m)^T n relative to |X + m| |n|: the line of sight is tangent to the surface.
        const double sc = 1 + cone.k * z;
        const double scale = (cone.SurfacePoint(g.theta[r], z) + m).norm() * std::abs(sc) * (cone.a + cone.b) * 2;
        EXPECT_LT(std::abs(ContourConstraint(cone, g.theta[r], z, m)), 1e-12 * scale) << "trial " << trial;
      }
    }
    EXPECT_GT(std::abs(std::remainder(g.theta[0] - g.theta[1], 2 * M_PI)), 1e-9);
  }
  EXPECT_GT(tested, 1000);
}

TEST(ExtremalContour, ThetaEqualsPiIsExact) {
  // H = F (leading coefficient of eq. 13 is zero): one root is theta = pi.
  Cone cone;
  cone.a = 0.1, cone.b = 0.07, cone.k = 0.3, cone.z1 = 0, cone.z2 = 0.3;
  const double mz = 0.5;
  const Eigen::Vector3d m(cone.a * (1 - cone.k * mz), 2.0, mz);  // F = b m_x = a b (1 - k m_z) = H
  const ContourGenerator g = SolveContourGenerator(cone, m);
  ASSERT_TRUE(g.valid);
  EXPECT_NEAR(g.H - g.F, 0.0, 1e-15);
  const double d0 = std::abs(std::remainder(g.theta[0] - M_PI, 2 * M_PI));
  const double d1 = std::abs(std::remainder(g.theta[1] - M_PI, 2 * M_PI));
  EXPECT_LT(std::min(d0, d1), 1e-12);
  for (int r = 0; r < 2; ++r) EXPECT_NEAR(ContourConstraint(cone, g.theta[r], 0.1, m), 0.0, 1e-14);
}

TEST(ExtremalContour, CameraInsideConeGivesNoContour) {
  Cone cone;
  cone.a = 0.1, cone.b = 0.08, cone.k = -0.5, cone.z1 = 0, cone.z2 = 0.4;
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(1, 2, 1);
  // Camera on the axis, inside the solid and beyond its end (still inside the infinite cone).
  for (double z : {0.2, 0.9, -0.3}) {
    const Eigen::Vector3d C = T * Eigen::Vector3d(0.01, -0.01, z);
    const ContourGenerator g = SolveContourGenerator(cone, T, C);
    EXPECT_FALSE(g.valid) << z;
  }
  // And outside: valid.
  EXPECT_TRUE(SolveContourGenerator(cone, T, T * Eigen::Vector3d(2, 0, 0.2)).valid);
}

TEST(ExtremalContour, SlidingThetaJacobianMatchesResolving) {
  std::mt19937 rng(2);
  int tested = 0;
  double worst = 0;
  for (int trial = 0; trial < 300; ++trial) {
    const Cone cone = RandomCone(rng);
    const Eigen::Isometry3d T = RandomIsometry(rng, 1.0);
    std::uniform_real_distribution<double> u(-5, 5);
    const Eigen::Vector3d C(u(rng), u(rng), 2 + u(rng) * 0.3);
    const ContourGenerator g = SolveContourGenerator(cone, T, C);
    if (!g.valid) continue;
    // Stay away from the tangency (two roots merging), where d theta blows up.
    if (g.F * g.F + g.G * g.G < 1.05 * g.H * g.H) continue;
    ++tested;
    for (int r = 0; r < 2; ++r) {
      const Eigen::Matrix<double, 1, 6> J = SlidingThetaJacobian(cone, g.theta[r], T, C);
      Eigen::Matrix<double, 1, 6> fd;
      const double e = 1e-6;
      for (int k = 0; k < 6; ++k) {
        Eigen::Matrix<double, 6, 1> s = Eigen::Matrix<double, 6, 1>::Unit(k);
        const double tp = NearestRoot(SolveContourGenerator(cone, Moved(T, s, e), C), g.theta[r]);
        const double tm = NearestRoot(SolveContourGenerator(cone, Moved(T, s, -e), C), g.theta[r]);
        fd[k] = (tp - tm) / (2 * e);
      }
      const double rel = (J - fd).norm() / std::max(fd.norm(), 1e-3);
      worst = std::max(worst, rel);
      EXPECT_LT(rel, 1e-6) << "trial " << trial << " J " << J << " fd " << fd;
    }
  }
  EXPECT_GT(tested, 100);
  RecordProperty("worst_relative_error", std::to_string(worst));
}

// Full point Jacobian d pixel / d Phi = J_I (A + B) J_H against finite differences over the
// 54 parameters (Pose::Plus), re-solving eq. 13 at the perturbed pose (same root, same z).
TEST(ExtremalContour, FullPointJacobianMatchesFiniteDifferences) {
  const BodyModel model = BodyModel::DefaultAdult();
  const calib::Rig rig = calib::MakeRingRig(6, 5.0, 2.5, 800, 600, 70.0, {-0.12, 0.05, 0.001, -0.0005, 0, 0, 0, 0});
  std::mt19937 rng(3);
  KinematicsData fk(model), fkp(model), fkm(model);
  double worst = 0, worst_rigid = 0;
  int tested = 0;
  for (int trial = 0; trial < 4; ++trial) {
    Pose pose = Pose::Zero(model);
    std::uniform_real_distribution<double> u(0, 1);
    for (int d = 0; d < model.num_joint_dofs(); ++d) {
      const Dof& dof = model.dofs()[d];
      pose.joint_angles_rad[d] = dof.lower_rad + (0.2 + 0.6 * u(rng)) * (dof.upper_rad - dof.lower_rad);
    }
    pose.root_rotation = RotationFromVector(Eigen::Vector3d(0.2 * u(rng), 0.2 * u(rng), 6 * u(rng)));
    pose.root_translation_m += Eigen::Vector3d(u(rng) - 0.5, u(rng) - 0.5, 0);
    ForwardKinematics(model, pose, &fk, true);
    const int cam_index = trial % 6;
    const calib::Camera& cam = rig.cameras[cam_index];
    for (int p = 0; p < model.num_parts(); ++p) {
      const Cone& cone = model.parts()[p].cone;
      const Eigen::Isometry3d T = fk.world_from_part[p] * cone.part_from_cone;
      const ContourGenerator g = SolveContourGenerator(cone, T, cam.center_in_world());
      if (!g.valid || g.F * g.F + g.G * g.G < 1.05 * g.H * g.H) continue;
      const auto JH = PartScrewJacobian(model, fk, p);
      for (int r = 0; r < 2; ++r) {
        const double z = RulingSampleZ(cone, 1, 3);
        Eigen::Vector2d px;
        Eigen::Matrix<double, 2, 6> Js, Jr;
        const auto dth = SlidingThetaJacobian(cone, g.theta[r], T, cam.center_in_world());
        ASSERT_TRUE(ContourPointJacobian(cone, T, cam, g.theta[r], z, true, dth, &px, &Js));
        ContourPointJacobian(cone, T, cam, g.theta[r], z, false, dth, &px, &Jr);
        const Eigen::MatrixXd J = Js * JH, J_rigid = Jr * JH;
        Eigen::MatrixXd fd(2, model.num_params());
        const double e = 1e-6;
        for (int j = 0; j < model.num_params(); ++j) {
          Eigen::Vector2d pix[2];
          for (int s = 0; s < 2; ++s) {
            Pose q = pose;
            Eigen::VectorXd delta = Eigen::VectorXd::Zero(model.num_params());
            delta[j] = s == 0 ? e : -e;
            q.Plus(delta);
            ForwardKinematics(model, q, &fkp, false);
            const Eigen::Isometry3d Tq = fkp.world_from_part[p] * cone.part_from_cone;
            const double th = NearestRoot(SolveContourGenerator(cone, Tq, cam.center_in_world()), g.theta[r]);
            ASSERT_TRUE(cam.Project(Tq * cone.SurfacePoint(th, z), &pix[s]));
          }
          fd.col(j) = (pix[0] - pix[1]) / (2 * e);
        }
        const double rel = (J - fd).norm() / fd.norm();
        worst = std::max(worst, rel);
        worst_rigid = std::max(worst_rigid, (J_rigid - fd).norm() / fd.norm());
        EXPECT_LT(rel, 1e-6) << "part " << model.parts()[p].name << " ruling " << r;
        ++tested;
      }
    }
  }
  EXPECT_GT(tested, 40);
  // The sliding term matters: without B the Jacobian is measurably wrong somewhere.
  EXPECT_GT(worst_rigid, 1e-3);
  std::printf("full point Jacobian: worst relative error %.2e (with B), %.2e (rigid only)\n", worst, worst_rigid);
}

// RulingLine (the ruling precomputed once, points by axpy) is eq. 12 at fixed theta: the same world points,
// the same sliding tangent R X_theta, the same pixels as projecting Cone::SurfacePoint.
TEST(ExtremalContour, RulingLineIsTheSurfaceAtFixedTheta) {
  const calib::Rig rig = calib::MakeRingRig(6, 5.0, 2.5, 800, 600, 70.0, {-0.12, 0.05, 0.001, -0.0005, 0, 0, 0, 0});
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(0, 1);
  double worst_point = 0, worst_tangent = 0, worst_pixel = 0;
  int projected = 0;
  for (int trial = 0; trial < 500; ++trial) {
    const Cone cone = RandomCone(rng);
    const Eigen::Isometry3d T = RandomIsometry(rng, 1.0);
    const double theta = 2 * M_PI * u(rng), z = cone.z1 + u(rng) * (cone.z2 - cone.z1);
    const RulingLine line(cone, T, theta);
    const double sc = 1.0 + cone.k * z;
    const Eigen::Vector3d X = T * cone.SurfacePoint(theta, z);
    const Eigen::Vector3d X_theta =
        T.linear() * Eigen::Vector3d(-cone.a * std::sin(theta) * sc, cone.b * std::cos(theta) * sc, 0.0);
    worst_point = std::max(worst_point, (line.Point(z) - X).norm());
    worst_tangent = std::max(worst_tangent, (line.Tangent(z) - X_theta).norm());
    const calib::Camera& cam = rig.cameras[trial % 6];
    Eigen::Vector2d a, b;
    if (!cam.Project(X, &a)) continue;
    ASSERT_TRUE(RulingPointPixel(line, cam, z, &b));
    worst_pixel = std::max(worst_pixel, (a - b).norm());
    ++projected;
  }
  EXPECT_GT(projected, 400);
  EXPECT_LT(worst_point, 1e-12);
  EXPECT_LT(worst_tangent, 1e-12);
  EXPECT_LT(worst_pixel, 1e-9);
}

// The predicted rulings are the outline of the rendered silhouette: every contour point that the
// visibility test keeps lies on the boundary of RenderSilhouette's mask (0 and 255 within 1.5 px).
TEST(ExtremalContour, RulingsProjectOntoRenderedSilhouetteBoundary) {
  const BodyModel model = BodyModel::DefaultAdult();
  const calib::Rig rig = calib::MakeRingRig();
  Pose pose = Pose::Zero(model);
  pose.joint_angles_rad[model.DofIndex("r_upperarm.abd")] = -1.2;
  pose.joint_angles_rad[model.DofIndex("l_forearm.flex")] = 1.0;
  pose.joint_angles_rad[model.DofIndex("l_thigh.flex")] = 0.5;
  pose.root_rotation = RotationFromVector(Eigen::Vector3d(0, 0, 0.4));
  KinematicsData fk(model);
  ForwardKinematics(model, pose, &fk, false);
  PredictedSilhouettes sil;
  sil.Compute(model, fk, rig);
  int on_boundary = 0, total = 0;
  for (size_t c = 0; c < rig.cameras.size(); ++c) {
    const calib::Camera& cam = rig.cameras[c];
    cv::Mat mask;
    RenderSilhouette(model, fk, cam, &mask);
    for (int p = 0; p < model.num_parts(); ++p) {
      const Cone& cone = model.parts()[p].cone;
      const Eigen::Isometry3d T = fk.world_from_part[p] * cone.part_from_cone;
      const ContourGenerator g = SolveContourGenerator(cone, T, cam.center_in_world());
      if (!g.valid) continue;
      for (int r = 0; r < 2; ++r)
        for (int i = 0; i < 6; ++i) {
          Eigen::Vector2d px;
          if (!cam.Project(T * cone.SurfacePoint(g.theta[r], RulingSampleZ(cone, i, 6)), &px)) continue;
          // Only points clear of every other part (overlaps are the visibility test's business).
          if (sil.Hidden(static_cast<int>(c), p, px, -3.0)) continue;
          int lo = 255, hi = 0;
          for (int dy = -2; dy <= 2; ++dy)
            for (int dx = -2; dx <= 2; ++dx) {
              const int x = static_cast<int>(std::lround(px.x())) + dx, y = static_cast<int>(std::lround(px.y())) + dy;
              if (std::hypot(x - px.x(), y - px.y()) > 1.5 || x < 0 || y < 0 || x >= mask.cols || y >= mask.rows) continue;
              lo = std::min<int>(lo, mask.at<unsigned char>(y, x));
              hi = std::max<int>(hi, mask.at<unsigned char>(y, x));
            }
          ++total;
          if (lo == 0 && hi == 255) ++on_boundary;
        }
    }
  }
  ASSERT_GT(total, 200);
  EXPECT_GT(on_boundary, 0.995 * total) << on_boundary << " of " << total;
}

}  // namespace
}  // namespace conetrack::tracker
