// Camera: a calibrated pinhole camera with OpenCV's lens distortion.
//
// Purpose: the one camera model of conetrack, shared by calibration, the
// tracker (which predicts extremal contours through it) and the renderer.
//
// Model (identical to OpenCV's cv::projectPoints, so calibrations import
// without conversion):
//   point_in_cam = cam_from_world * point_in_world             (metres)
//   x = X/Z, y = Y/Z                                           (normalised)
//   r2 = x^2 + y^2
//   radial = (1 + k1 r2 + k2 r2^2 + k3 r2^3) / (1 + k4 r2 + k5 r2^2 + k6 r2^3)
//   xd = x radial + 2 p1 x y + p2 (r2 + 2 x^2)
//   yd = y radial + p1 (r2 + 2 y^2) + 2 p2 x y
//   u = fx xd + skew yd + cx,  v = fy yd + cy                  (pixels)
// Pixel (0,0) is the centre of the top-left pixel, as in OpenCV.
// The paper (eq. 7, 15, 16) assumes an undistorted camera whose frame is the
// world frame; ProjectWithJacobian() gives the general J_I of eq. 16 for this
// model: d pixel / d point_in_world.
//
// Units: metres for extrinsics, pixels for intrinsics.
// Frames: cam_from_world maps world coordinates to camera coordinates
//   (x right, y down, z forward along the optical axis).
// Thread-safety: immutable after construction; all methods are const and may
//   be called concurrently.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <string>
#include <vector>

namespace conetrack::calib {

struct Intrinsics {
  double fx = 0, fy = 0, cx = 0, cy = 0, skew = 0;
  // OpenCV order: k1, k2, p1, p2, k3, k4, k5, k6. Zero means absent.
  std::array<double, 8> distortion{};
  bool HasDistortion() const;
  // true when k4..k6 are used (OpenCV's CALIB_RATIONAL_MODEL, 8 coefficients).
  bool IsRational() const;
};

class Camera {
 public:
  Camera() = default;
  Camera(std::string name, int width, int height, const Intrinsics& intrinsics,
         const Eigen::Isometry3d& cam_from_world);

  const std::string& name() const { return name_; }
  int width() const { return width_; }
  int height() const { return height_; }
  const Intrinsics& intrinsics() const { return intrinsics_; }
  const Eigen::Isometry3d& cam_from_world() const { return cam_from_world_; }
  Eigen::Isometry3d world_from_cam() const { return cam_from_world_.inverse(); }
  // The optical centre C of eq. 3, in world coordinates (metres).
  const Eigen::Vector3d& center_in_world() const { return center_in_world_; }
  // Unit vector of the optical axis (camera +z) in world coordinates.
  Eigen::Vector3d optical_axis_in_world() const;
  Eigen::Matrix3d K() const;  // 3x3 camera matrix (fx, skew, cx; 0, fy, cy; 0, 0, 1)

  void set_name(std::string name) { name_ = std::move(name); }
  void set_cam_from_world(const Eigen::Isometry3d& cam_from_world);

  // Projects a world point to pixels. Returns false (and leaves *pixel
  // unspecified) when the point is behind or on the camera plane (Z <= 1 mm).
  bool Project(const Eigen::Vector3d& point_in_world, Eigen::Vector2d* pixel) const;

  // As Project(), and also d pixel / d point_in_world (2x3): the image
  // Jacobian J_I of eq. 16 generalised to extrinsics and distortion.
  bool ProjectWithJacobian(const Eigen::Vector3d& point_in_world, Eigen::Vector2d* pixel,
                           Eigen::Matrix<double, 2, 3>* d_pixel_d_point) const;

  // Normalised undistorted image point (x, y) -> pixel, with d pixel / d (x,y).
  Eigen::Vector2d NormalizedToPixel(const Eigen::Vector2d& normalized,
                                    Eigen::Matrix2d* d_pixel_d_normalized = nullptr) const;

  // Pixel -> normalised undistorted point (inverse of NormalizedToPixel), by
  // Gauss-Newton on the distortion model. Converges for every pixel inside
  // a sane calibration's image.
  Eigen::Vector2d PixelToNormalized(const Eigen::Vector2d& pixel) const;

  // World-space unit direction of the viewing ray through a pixel.
  Eigen::Vector3d RayDirectionInWorld(const Eigen::Vector2d& pixel) const;

  bool InImage(const Eigen::Vector2d& pixel, double margin_px = 0) const;

 private:
  std::string name_;
  int width_ = 0, height_ = 0;
  Intrinsics intrinsics_;
  Eigen::Isometry3d cam_from_world_ = Eigen::Isometry3d::Identity();
  Eigen::Vector3d center_in_world_ = Eigen::Vector3d::Zero();
};

// The projection, inline: the tracker calls it for every contour point of every LM evaluation.
inline Eigen::Vector2d Camera::NormalizedToPixel(const Eigen::Vector2d& n, Eigen::Matrix2d* J) const {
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

inline bool Camera::Project(const Eigen::Vector3d& point_in_world, Eigen::Vector2d* pixel) const {
  const Eigen::Vector3d p = cam_from_world_ * point_in_world;
  if (p.z() <= 1e-3) return false;
  *pixel = NormalizedToPixel(p.head<2>() / p.z());
  return true;
}

inline bool Camera::ProjectWithJacobian(const Eigen::Vector3d& point_in_world, Eigen::Vector2d* pixel,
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

// A rig: the calibrated cameras of one studio, in one world frame (metres).
// Provenance fields are informational. Thread-safety: a plain value.
struct Rig {
  std::vector<Camera> cameras;
  std::string world_frame = "world";  // a short description of the world frame
  std::string provenance;             // e.g. "calibrated 2026-12-13, board checkerboard:8x6:115, rms 0.21 px"
  // Structured provenance, kept in rig files (see calib/rig_io.h).
  std::string calibration_date;  // ISO 8601 (UTC), "" when unknown
  std::string board;             // board spec, e.g. "checkerboard:8x6:115", "" when unknown
  double rms_px = -1;            // overall reprojection RMS in pixels, < 0 when unknown
  int IndexOf(const std::string& camera_name) const;  // -1 when absent
};

}  // namespace conetrack::calib
