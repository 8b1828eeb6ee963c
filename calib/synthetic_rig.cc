#include "calib/synthetic_rig.h"

#include <cassert>
#include <cmath>
#include <string>

namespace conetrack::calib {

Eigen::Isometry3d LookAt(const Eigen::Vector3d& center_in_world, const Eigen::Vector3d& target_in_world,
                         const Eigen::Vector3d& up_in_world) {
  const Eigen::Vector3d z = (target_in_world - center_in_world).normalized();  // forward
  Eigen::Vector3d x = z.cross(up_in_world);  // right = forward x up (y points down)
  assert(x.norm() > 1e-9 && "LookAt: viewing direction parallel to up");
  x.normalize();
  const Eigen::Vector3d y = z.cross(x);  // down
  Eigen::Matrix3d cam_from_world_rotation;
  cam_from_world_rotation.row(0) = x.transpose();
  cam_from_world_rotation.row(1) = y.transpose();
  cam_from_world_rotation.row(2) = z.transpose();
  Eigen::Isometry3d cam_from_world = Eigen::Isometry3d::Identity();
  cam_from_world.linear() = cam_from_world_rotation;
  cam_from_world.translation() = -cam_from_world_rotation * center_in_world;
  return cam_from_world;
}

Rig MakeRingRig(int num_cameras, double radius_m, double height_m, int width, int height,
                double horizontal_fov_deg, const std::array<double, 8>& distortion,
                double look_at_height_m) {
  assert(num_cameras > 0 && width > 0 && height > 0);
  assert(horizontal_fov_deg > 0 && horizontal_fov_deg < 179);
  Intrinsics intrinsics;
  intrinsics.fx = intrinsics.fy = 0.5 * width / std::tan(0.5 * horizontal_fov_deg * M_PI / 180.0);
  intrinsics.cx = 0.5 * (width - 1);
  intrinsics.cy = 0.5 * (height - 1);
  intrinsics.distortion = distortion;
  Rig rig;
  rig.world_frame = "ring rig: Z up, metres, origin on the floor at the centre of the capture volume";
  rig.provenance = "synthetic (MakeRingRig)";
  const Eigen::Vector3d target(0, 0, look_at_height_m);
  for (int i = 0; i < num_cameras; ++i) {
    const double azimuth = 2.0 * M_PI * i / num_cameras;
    const Eigen::Vector3d center(radius_m * std::cos(azimuth), radius_m * std::sin(azimuth), height_m);
    rig.cameras.emplace_back("cam" + std::to_string(i), width, height, intrinsics, LookAt(center, target));
  }
  return rig;
}

}  // namespace conetrack::calib
