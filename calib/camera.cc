#include "camera.h"

#include <cmath>
#include <stdexcept>

namespace conetrack::calib {

bool Intrinsics::HasDistortion() const {
  for (double d : distortion)
    if (d != 0.0) return true;
  return false;
}

bool Intrinsics::IsRational() const {
  return distortion[5] != 0.0 || distortion[6] != 0.0 || distortion[7] != 0.0;
}

Camera::Camera(std::string name, int width, int height, const Intrinsics& intrinsics,
               const Eigen::Isometry3d& cam_from_world)
    : name_(std::move(name)), width_(width), height_(height), intrinsics_(intrinsics) {
  set_cam_from_world(cam_from_world);
}

void Camera::set_cam_from_world(const Eigen::Isometry3d& cam_from_world) {
  cam_from_world_ = cam_from_world;
  center_in_world_ = -cam_from_world.linear().transpose() * cam_from_world.translation();
}

Eigen::Vector3d Camera::optical_axis_in_world() const {
  return cam_from_world_.linear().transpose().col(2);
}

Eigen::Matrix3d Camera::K() const {
  Eigen::Matrix3d k;
  k << intrinsics_.fx, intrinsics_.skew, intrinsics_.cx, 0, intrinsics_.fy, intrinsics_.cy, 0, 0, 1;
  return k;
}

Eigen::Vector2d Camera::NormalizedToPixel(const Eigen::Vector2d& n, Eigen::Matrix2d* J) const {
  const auto& d = intrinsics_.distortion;
  const double k1 = d[0], k2 = d[1], p1 = d[2], p2 = d[3], k3 = d[4], k4 = d[5], k5 = d[6], k6 = d[7];
  const double x = n.x(), y = n.y();
  const double r2 = x * x + y * y;
  const double num = 1 + r2 * (k1 + r2 * (k2 + r2 * k3));
  const double den = 1 + r2 * (k4 + r2 * (k5 + r2 * k6));
  const double radial = num / den;
  const double xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x);
  const double yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y;
  const auto& in = intrinsics_;
  if (J) {
    const double dnum = k1 + r2 * (2 * k2 + 3 * k3 * r2);  // d num / d r2
    const double dden = k4 + r2 * (2 * k5 + 3 * k6 * r2);  // d den / d r2
    const double dradial = (dnum * den - num * dden) / (den * den);
    // d r2 / dx = 2x, d r2 / dy = 2y
    const double dxd_dx = radial + x * dradial * 2 * x + 2 * p1 * y + p2 * (2 * x + 4 * x);
    const double dxd_dy = x * dradial * 2 * y + 2 * p1 * x + p2 * (2 * y);
    const double dyd_dx = y * dradial * 2 * x + p1 * (2 * x) + 2 * p2 * y;
    const double dyd_dy = radial + y * dradial * 2 * y + p1 * (2 * y + 4 * y) + 2 * p2 * x;
    (*J)(0, 0) = in.fx * dxd_dx + in.skew * dyd_dx;
    (*J)(0, 1) = in.fx * dxd_dy + in.skew * dyd_dy;
    (*J)(1, 0) = in.fy * dyd_dx;
    (*J)(1, 1) = in.fy * dyd_dy;
  }
  return {in.fx * xd + in.skew * yd + in.cx, in.fy * yd + in.cy};
}

bool Camera::Project(const Eigen::Vector3d& point_in_world, Eigen::Vector2d* pixel) const {
  const Eigen::Vector3d p = cam_from_world_ * point_in_world;
  if (p.z() <= 1e-3) return false;
  *pixel = NormalizedToPixel(p.head<2>() / p.z());
  return true;
}

bool Camera::ProjectWithJacobian(const Eigen::Vector3d& point_in_world, Eigen::Vector2d* pixel,
                                 Eigen::Matrix<double, 2, 3>* d_pixel_d_point) const {
  const Eigen::Vector3d p = cam_from_world_ * point_in_world;
  if (p.z() <= 1e-3) return false;
  const double iz = 1.0 / p.z();
  Eigen::Matrix2d d_pixel_d_n;
  *pixel = NormalizedToPixel(p.head<2>() * iz, &d_pixel_d_n);
  // eq. 16: d (X/Z, Y/Z) / d (X, Y, Z)
  Eigen::Matrix<double, 2, 3> d_n_d_p;
  d_n_d_p << iz, 0, -p.x() * iz * iz, 0, iz, -p.y() * iz * iz;
  *d_pixel_d_point = d_pixel_d_n * d_n_d_p * cam_from_world_.linear();
  return true;
}

Eigen::Vector2d Camera::PixelToNormalized(const Eigen::Vector2d& pixel) const {
  const auto& in = intrinsics_;
  // Undistorted initial guess from the inverse camera matrix.
  const double yn0 = (pixel.y() - in.cy) / in.fy;
  Eigen::Vector2d n((pixel.x() - in.cx - in.skew * yn0) / in.fx, yn0);
  if (!in.HasDistortion()) return n;
  for (int it = 0; it < 30; ++it) {
    Eigen::Matrix2d J;
    const Eigen::Vector2d r = NormalizedToPixel(n, &J) - pixel;
    if (r.squaredNorm() < 1e-20) break;
    const Eigen::Vector2d step = J.fullPivLu().solve(r);
    n -= step;
    if (step.squaredNorm() < 1e-24) break;
  }
  return n;
}

Eigen::Vector3d Camera::RayDirectionInWorld(const Eigen::Vector2d& pixel) const {
  const Eigen::Vector2d n = PixelToNormalized(pixel);
  return (cam_from_world_.linear().transpose() * Eigen::Vector3d(n.x(), n.y(), 1.0)).normalized();
}

bool Camera::InImage(const Eigen::Vector2d& pixel, double margin_px) const {
  return pixel.x() >= -0.5 + margin_px && pixel.y() >= -0.5 + margin_px &&
         pixel.x() <= width_ - 0.5 - margin_px && pixel.y() <= height_ - 0.5 - margin_px;
}

int Rig::IndexOf(const std::string& camera_name) const {
  for (size_t i = 0; i < cameras.size(); ++i)
    if (cameras[i].name() == camera_name) return static_cast<int>(i);
  return -1;
}

}  // namespace conetrack::calib
