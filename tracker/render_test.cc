#include "tracker/render.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>
#include <random>

#include "calib/synthetic_rig.h"

namespace conetrack::tracker {
namespace {

using Eigen::Vector2d;
using Eigen::Vector3d;

// A model with a single part (the root) carrying one cone from z_from to z_to
// on its z axis, half-axes a, b at the start, end/start radius ratio `scale`.
BodyModel SingleConeModel(double a, double b, double scale, double z_from, double z_to) {
  char buf[512];
  std::snprintf(buf, sizeof buf,
                "conetrack-body 1\nname one\nheight 1\npart root - joint 0 0 0\n"
                "cone root from 0 0 %.17g to 0 0 %.17g radii %.17g %.17g scale %.17g xaxis 1 0 0\n",
                z_from, z_to, a, b, scale);
  return BodyModel::Parse(buf, "one");
}

// Reference: does the viewing ray through pixel centre (u, v) meet the solid
// cone (exact quadratic test along the ray, restricted to z_cam >= near)?
bool RayHitsCone(const calib::Camera& cam, const Cone& cone, const Eigen::Isometry3d& cam_from_cone, double u,
                 double v) {
  const Vector2d n = cam.PixelToNormalized({u, v});
  const Eigen::Isometry3d cone_from_cam = cam_from_cone.inverse();
  const Vector3d o = cone_from_cam.translation();
  const Vector3d d = cone_from_cam.linear() * Vector3d(n.x(), n.y(), 1.0);  // t = z_cam
  double t0 = kNearPlaneM, t1 = 1e9;
  // Slab z in [z1, z2] in cone coordinates.
  if (std::abs(d.z()) < 1e-15) {
    if (o.z() < cone.z1 || o.z() > cone.z2) return false;
  } else {
    double ta = (cone.z1 - o.z()) / d.z(), tb = (cone.z2 - o.z()) / d.z();
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
  }
  if (t0 > t1) return false;
  // q(t) = (x/a)^2 + (y/b)^2 - (1 + k z)^2 <= 0
  const double ax = d.x() / cone.a, bx = o.x() / cone.a;
  const double ay = d.y() / cone.b, by = o.y() / cone.b;
  const double az = cone.k * d.z(), bz = 1 + cone.k * o.z();
  const double A = ax * ax + ay * ay - az * az;
  const double B = 2 * (ax * bx + ay * by - az * bz);
  const double C = bx * bx + by * by - bz * bz;
  auto q = [&](double t) { return (A * t + B) * t + C; };
  double qmin = std::min(q(t0), q(t1));
  if (A > 0) {
    const double tv = -B / (2 * A);
    if (tv > t0 && tv < t1) qmin = std::min(qmin, q(tv));
  }
  return qmin <= 0;
}

calib::Camera MakeCamera(double k1, double k2, double p1, double p2) {
  calib::Intrinsics in;
  in.fx = in.fy = 600;
  in.cx = 319.5;
  in.cy = 239.5;
  in.distortion = {k1, k2, p1, p2, 0, 0, 0, 0};
  // Camera at (0, -3, 1) looking at (0, 0, 1).
  return calib::Camera("c", 640, 480, in, calib::LookAt({0, -3, 1}, {0, 0, 1}));
}

struct Compare {
  int mismatches = 0;
  int area_render = 0;
  int area_reference = 0;
  int perimeter = 0;
};

Compare CompareWithRayCast(const BodyModel& m, const Pose& pose, const calib::Camera& cam) {
  KinematicsData fk(m);
  ForwardKinematics(m, pose, &fk);
  cv::Mat mask;
  RenderSilhouette(m, fk, cam, &mask);
  EXPECT_EQ(mask.type(), CV_8UC1);
  EXPECT_EQ(mask.cols, cam.width());
  EXPECT_EQ(mask.rows, cam.height());
  const Cone& cone = m.parts()[0].cone;
  const Eigen::Isometry3d cam_from_cone = cam.cam_from_world() * fk.world_from_part[0] * cone.part_from_cone;
  Compare c;
  cv::Mat ref(mask.size(), CV_8UC1, cv::Scalar(0));
  for (int v = 0; v < mask.rows; ++v)
    for (int u = 0; u < mask.cols; ++u) {
      const bool hit = RayHitsCone(cam, cone, cam_from_cone, u, v);
      ref.at<uchar>(v, u) = hit ? 255 : 0;
      const bool r = mask.at<uchar>(v, u) == 255;
      EXPECT_TRUE(mask.at<uchar>(v, u) == 0 || r);
      c.area_render += r;
      c.area_reference += hit;
      c.mismatches += (r != hit);
    }
  cv::Mat eroded;
  cv::erode(ref, eroded, cv::Mat());
  c.perimeter = cv::countNonZero(ref) - cv::countNonZero(eroded);
  return c;
}

TEST(RenderTest, CylinderSideOnMatchesAnalyticArea) {
  // A cylinder of radius 0.1 m and length 0.8 m, axis along world x, 3 m in
  // front of an undistorted camera: its image is (to first order) a
  // 2 r f / D by L f / D rectangle with thin elliptical caps.
  BodyModel m = SingleConeModel(0.1, 0.1, 1.0, -0.4, 0.4);
  Pose pose = Pose::Zero(m);
  pose.root_rotation = Eigen::AngleAxisd(M_PI / 2, Vector3d::UnitY()).toRotationMatrix();  // cone z -> world x
  pose.root_translation_m = Vector3d(0, 0, 1);
  const calib::Camera cam = MakeCamera(0, 0, 0, 0);
  const Compare c = CompareWithRayCast(m, pose, cam);
  // The silhouette of the side is bounded by the tangent rays: half-width
  // f * r / sqrt(D^2 - r^2); length spans the nearer cap edge projection.
  const double f = 600, D = 3, r = 0.1, L = 0.8;
  const double width = 2 * f * r / std::sqrt(D * D - r * r);
  const double length = f * L / (D - r);  // the ends' outermost points are at depth D - r
  EXPECT_NEAR(c.area_render, width * length, 0.03 * width * length);
  EXPECT_LE(c.mismatches, 2 + c.perimeter / 50) << "area " << c.area_render << " perimeter " << c.perimeter;
}

TEST(RenderTest, RandomConesMatchRayCastingWithDistortion) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> U(-1, 1);
  const calib::Camera cams[] = {MakeCamera(0, 0, 0, 0), MakeCamera(-0.25, 0.08, 0.001, -0.0015),
                                MakeCamera(0.15, -0.05, -0.002, 0.001)};
  for (int trial = 0; trial < 9; ++trial) {
    const double a = 0.05 + 0.1 * (U(rng) + 1), b = 0.05 + 0.1 * (U(rng) + 1);
    const double z1 = -0.3 + 0.1 * U(rng), z2 = 0.3 + 0.1 * U(rng);
    const double scale = 1.0 + 0.5 * U(rng);
    BodyModel m = SingleConeModel(a, b, scale, z1, z2);
    Pose pose = Pose::Zero(m);
    pose.root_rotation = RotationFromVector(Vector3d(U(rng), U(rng), U(rng)) * 2.0);
    pose.root_translation_m = Vector3d(0.6 * U(rng), 0.5 * U(rng), 1 + 0.4 * U(rng));
    const calib::Camera& cam = cams[trial % 3];
    const Compare c = CompareWithRayCast(m, pose, cam);
    EXPECT_GT(c.area_reference, 500) << "trial " << trial;
    // Only pixel centres within ~0.02 px of the outline may differ.
    EXPECT_LE(c.mismatches, 2 + c.perimeter / 50)
        << "trial " << trial << " area " << c.area_reference << " perimeter " << c.perimeter;
  }
}

TEST(RenderTest, ConeCrossingTheCameraPlaneIsClipped) {
  // A long cone along the optical axis that starts behind the camera.
  BodyModel m = SingleConeModel(0.15, 0.1, 0.5, -1.0, 2.0);
  const calib::Camera cam = MakeCamera(0, 0, 0, 0);
  Pose pose = Pose::Zero(m);
  // cone z along world +y (the camera's viewing direction), offset sideways.
  pose.root_rotation = Eigen::AngleAxisd(-M_PI / 2, Vector3d::UnitX()).toRotationMatrix();
  pose.root_translation_m = Vector3d(0.25, -3.0, 1.1);
  const Compare c = CompareWithRayCast(m, pose, cam);
  EXPECT_GT(c.area_reference, 1000);
  EXPECT_LE(c.mismatches, 2 + c.perimeter / 50) << "area " << c.area_reference << " perimeter " << c.perimeter;

  // Entirely behind: nothing drawn.
  pose.root_translation_m = Vector3d(0, -6.5, 1.0);
  KinematicsData fk(m);
  ForwardKinematics(m, pose, &fk);
  cv::Mat mask;
  RenderSilhouette(m, fk, cam, &mask);
  EXPECT_EQ(cv::countNonZero(mask), 0);
}

TEST(RenderTest, BodySilhouetteIsUnionOfPartsAndLabelsAgree) {
  const BodyModel m = BodyModel::DefaultAdult();
  const calib::Rig rig = calib::MakeRingRig(6, 5.0, 2.5, 800, 600, 70.0, {-0.12, 0.03, 0, 0, 0, 0, 0, 0});
  Pose pose = Pose::Zero(m);
  pose.joint_angles_rad[m.DofIndex("l_upperarm.abd")] = 1.2;
  pose.joint_angles_rad[m.DofIndex("r_thigh.flex")] = 0.6;
  KinematicsData fk(m);
  ForwardKinematics(m, pose, &fk);
  for (const auto& cam : rig.cameras) {
    cv::Mat mask, labels;
    RenderSilhouette(m, fk, cam, &mask);
    RenderPartLabels(m, fk, cam, &labels);
    cv::Mat manual(mask.size(), CV_8UC1, cv::Scalar(0));
    std::vector<Vector2d> outline;
    int parts_seen = 0;
    for (int p = 0; p < m.num_parts(); ++p)
      if (PartOutlineInImage(m, fk, p, cam, &outline)) {
        FillPolygon(outline, 255, &manual);
        ++parts_seen;
      }
    EXPECT_EQ(parts_seen, m.num_parts());
    EXPECT_EQ(cv::countNonZero(mask != manual), 0);
    EXPECT_EQ(cv::countNonZero(mask != (labels > 0)), 0);
    // A 1.75 m person 5 m away with f ~ 571 px is ~200 px tall: some thousands of pixels.
    const int area = cv::countNonZero(mask);
    EXPECT_GT(area, 4000) << cam.name();
    EXPECT_LT(area, 40000) << cam.name();
    // The body's bounding box height matches the projected height.
    const cv::Rect box = cv::boundingRect(mask);
    EXPECT_GT(box.height, 170) << cam.name();
    EXPECT_LT(box.height, 260) << cam.name();
  }
}

TEST(RenderTest, FillPolygonUsesPixelCentres) {
  cv::Mat img(10, 10, CV_8UC1, cv::Scalar(0));
  // Square from 1.5 to 4.5: pixel centres 2, 3, 4 inside in both axes.
  FillPolygon({{1.5, 1.5}, {4.5, 1.5}, {4.5, 4.5}, {1.5, 4.5}}, 255, &img);
  EXPECT_EQ(cv::countNonZero(img), 9);
  EXPECT_EQ(img.at<uchar>(2, 2), 255);
  EXPECT_EQ(img.at<uchar>(4, 4), 255);
  EXPECT_EQ(img.at<uchar>(1, 1), 0);
  EXPECT_EQ(img.at<uchar>(5, 5), 0);
  // Vertices outside the image are fine.
  img.setTo(0);
  FillPolygon({{-100, -100}, {100, -100}, {100, 100}, {-100, 100}}, 7, &img);
  EXPECT_EQ(cv::countNonZero(img == 7), 100);
}

}  // namespace
}  // namespace conetrack::tracker
