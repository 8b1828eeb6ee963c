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
