// Camera model: agreement with OpenCV's projectPoints and finite-difference
// checks of the analytic projection Jacobian (J_I of eq. 16 with distortion).
#include "camera.h"

#include <gtest/gtest.h>

#include <opencv2/calib3d.hpp>
#include <random>

namespace conetrack::calib {
namespace {

Camera MakeCamera(bool rational) {
  Intrinsics in;
  in.fx = 812.3; in.fy = 805.9; in.cx = 401.2; in.cy = 297.7; in.skew = 0.0;
  in.distortion = {-0.31, 0.12, 0.0012, -0.0008, -0.02, 0, 0, 0};
  if (rational) { in.distortion[5] = 0.05; in.distortion[6] = -0.01; in.distortion[7] = 0.003; }
  Eigen::Isometry3d cam_from_world = Eigen::Isometry3d::Identity();
  cam_from_world.linear() = (Eigen::AngleAxisd(0.3, Eigen::Vector3d(0.2, 1, 0.1).normalized()) *
                             Eigen::AngleAxisd(-1.9, Eigen::Vector3d::UnitX())).toRotationMatrix();
  cam_from_world.translation() = Eigen::Vector3d(0.1, 0.9, 3.2);
  return Camera("cam", 800, 600, in, cam_from_world);
}

std::vector<Eigen::Vector3d> PointsInFront(const Camera& cam, int n) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-0.45, 0.45), depth(1.5, 5.0);
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < n; ++i) {
    const double z = depth(rng);
    pts.push_back(cam.world_from_cam() * Eigen::Vector3d(u(rng) * z, u(rng) * z, z));
  }
  return pts;
}

TEST(Camera, MatchesOpenCvProjectPoints) {
  for (bool rational : {false, true}) {
    const Camera cam = MakeCamera(rational);
    const auto pts = PointsInFront(cam, 200);
    std::vector<cv::Point3d> obj;
    for (const auto& p : pts) obj.emplace_back(p.x(), p.y(), p.z());
    cv::Mat K(3, 3, CV_64F), dist(1, 8, CV_64F), R(3, 3, CV_64F), rvec, tvec(3, 1, CV_64F);
    const Eigen::Matrix3d k = cam.K();
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) {
        K.at<double>(r, c) = k(r, c);
        R.at<double>(r, c) = cam.cam_from_world().linear()(r, c);
      }
    for (int i = 0; i < 8; ++i) dist.at<double>(i) = cam.intrinsics().distortion[i];
    for (int i = 0; i < 3; ++i) tvec.at<double>(i) = cam.cam_from_world().translation()(i);
    cv::Rodrigues(R, rvec);
    std::vector<cv::Point2d> img;
    cv::projectPoints(obj, rvec, tvec, K, dist, img);
    for (size_t i = 0; i < pts.size(); ++i) {
      Eigen::Vector2d px;
      ASSERT_TRUE(cam.Project(pts[i], &px));
      EXPECT_NEAR(px.x(), img[i].x, 1e-7);
      EXPECT_NEAR(px.y(), img[i].y, 1e-7);
    }
  }
}

TEST(Camera, ProjectionJacobianMatchesFiniteDifferences) {
  for (bool rational : {false, true}) {
    const Camera cam = MakeCamera(rational);
    for (const auto& p : PointsInFront(cam, 100)) {
      Eigen::Vector2d px;
      Eigen::Matrix<double, 2, 3> J;
      ASSERT_TRUE(cam.ProjectWithJacobian(p, &px, &J));
      const double h = 1e-6;
      for (int k = 0; k < 3; ++k) {
        Eigen::Vector3d dp = Eigen::Vector3d::Zero();
        dp(k) = h;
        Eigen::Vector2d a, b;
        ASSERT_TRUE(cam.Project(p + dp, &a));
        ASSERT_TRUE(cam.Project(p - dp, &b));
        const Eigen::Vector2d fd = (a - b) / (2 * h);
        EXPECT_LT((fd - J.col(k)).norm(), 1e-6 * std::max(1.0, fd.norm())) << "column " << k;
      }
    }
  }
}

TEST(Camera, UndistortInvertsDistort) {
  const Camera cam = MakeCamera(false);
  for (double u = 0; u < 800; u += 57)
    for (double v = 0; v < 600; v += 43) {
      const Eigen::Vector2d n = cam.PixelToNormalized({u, v});
      const Eigen::Vector2d back = cam.NormalizedToPixel(n);
      EXPECT_NEAR(back.x(), u, 1e-8);
      EXPECT_NEAR(back.y(), v, 1e-8);
    }
}

TEST(Camera, BehindCameraIsRejected) {
  const Camera cam = MakeCamera(false);
  Eigen::Vector2d px;
  EXPECT_FALSE(cam.Project(cam.world_from_cam() * Eigen::Vector3d(0, 0, -1), &px));
  EXPECT_FALSE(cam.Project(cam.center_in_world(), &px));
}

TEST(Camera, CenterIsOnEveryRay) {
  const Camera cam = MakeCamera(true);
  const Eigen::Vector3d d = cam.RayDirectionInWorld({123.0, 456.0});
  Eigen::Vector2d px;
  ASSERT_TRUE(cam.Project(cam.center_in_world() + 2.5 * d, &px));
  EXPECT_NEAR(px.x(), 123.0, 1e-6);
  EXPECT_NEAR(px.y(), 456.0, 1e-6);
}

}  // namespace
}  // namespace conetrack::calib
