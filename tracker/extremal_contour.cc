#include "tracker/extremal_contour.h"

#include <cmath>

#include "tracker/kinematics.h"

namespace conetrack::tracker {

ContourGenerator SolveContourGenerator(const Cone& cone, const Eigen::Vector3d& m) {
  ContourGenerator g;
  const double a = cone.a, b = cone.b, k = cone.k;
  g.F = b * m.x();
  g.G = a * m.y();
  g.H = a * b * (1.0 - k * m.z());
  const double disc = g.F * g.F + g.G * g.G - g.H * g.H;  // (eq. 13 discriminant) / 4
  // Relative threshold: the camera must be clearly outside the cone.
  if (!(disc > 1e-12 * (g.F * g.F + g.G * g.G + g.H * g.H))) return g;
  const double sq = std::sqrt(disc);
  const double q = -(g.G + (g.G >= 0 ? sq : -sq));
  // Roots of (H - F) t^2 + 2 G t + (F + H) = 0, t = tan(theta / 2):
  // t1 = q / (H - F), t2 = (F + H) / q; atan2 keeps theta = pi (H = F) exact.
  g.theta[0] = 2.0 * std::atan2(q, g.H - g.F);
  g.theta[1] = 2.0 * std::atan2(g.F + g.H, q);
  g.valid = true;
  return g;
}

ContourGenerator SolveContourGenerator(const Cone& cone, const Eigen::Isometry3d& world_from_cone,
                                       const Eigen::Vector3d& camera_center_in_world) {
  const Eigen::Vector3d m = world_from_cone.linear().transpose() * (world_from_cone.translation() - camera_center_in_world);
  return SolveContourGenerator(cone, m);
}

double ContourConstraint(const Cone& cone, double theta, double z, const Eigen::Vector3d& m) {
  const double c = std::cos(theta), s = std::sin(theta), sc = 1.0 + cone.k * z;
  const Eigen::Vector3d X = cone.SurfacePoint(theta, z);
  const Eigen::Vector3d X_theta(-cone.a * s * sc, cone.b * c * sc, 0.0);
  const Eigen::Vector3d X_z(cone.a * cone.k * c, cone.b * cone.k * s, 1.0);
  return (X + m).dot(X_z.cross(X_theta));
}

Eigen::Matrix<double, 1, 6> SlidingThetaJacobian(const Cone& cone, double theta, const Eigen::Isometry3d& world_from_cone,
                                                 const Eigen::Vector3d& C) {
  const Eigen::Matrix3d& R = world_from_cone.linear();
  const double ct = std::cos(theta), st = std::sin(theta);
  const Eigen::Vector3d N(cone.b * ct, cone.a * st, -cone.a * cone.b * cone.k);
  const Eigen::Vector3d N_theta(-cone.b * st, cone.a * ct, 0.0);
  const Eigen::Vector3d c = R.transpose() * (C - world_from_cone.translation());
  const double den = c.dot(N_theta);
  Eigen::Matrix<double, 1, 6> J;
  const Eigen::Vector3d RN = R * N;
  // (R N)^T [-[C]x, I] / den ; (R N)^T (-[C]x) = (C x RN)^T... : -RN^T [C]x w = -RN.(C x w) = (C x RN) . w
  J.head<3>() = C.cross(RN).transpose() / den;
  J.tail<3>() = RN.transpose() / den;
  return J;
}

RulingLine::RulingLine(const Cone& cone, const Eigen::Isometry3d& world_from_cone, double theta) {
  const double c = std::cos(theta), s = std::sin(theta);
  const Eigen::Matrix3d& R = world_from_cone.linear();
  origin = world_from_cone * Eigen::Vector3d(cone.a * c, cone.b * s, 0.0);
  direction = R * Eigen::Vector3d(cone.a * cone.k * c, cone.b * cone.k * s, 1.0);
  tangent0 = R * Eigen::Vector3d(-cone.a * s, cone.b * c, 0.0);
  tangent1 = cone.k * tangent0;
}

bool RulingPointPixel(const RulingLine& line, const calib::Camera& camera, double z, Eigen::Vector2d* pixel) {
  return camera.Project(line.Point(z), pixel);
}

bool RulingPointJacobian(const RulingLine& line, const calib::Camera& camera, double z, bool use_sliding,
                         const Eigen::Matrix<double, 1, 6>& d_theta_d_screw, Eigen::Vector2d* pixel,
                         Eigen::Matrix<double, 2, 6>* d_pixel_d_screw) {
  const Eigen::Vector3d X = line.Point(z);
  Eigen::Matrix<double, 2, 3> J_I;
  if (!camera.ProjectWithJacobian(X, pixel, &J_I)) return false;
  // A = [-[X]x, I] (velocity of a point attached to the part, screw about the origin).
  d_pixel_d_screw->leftCols<3>() = -J_I * Skew(X);
  d_pixel_d_screw->rightCols<3>() = J_I;
  if (use_sliding) {
    const Eigen::Vector2d J_I_Xtheta = J_I * line.Tangent(z);
    d_pixel_d_screw->noalias() += J_I_Xtheta * d_theta_d_screw;  // J_I B
  }
  return true;
}

bool ContourPointJacobian(const Cone& cone, const Eigen::Isometry3d& world_from_cone, const calib::Camera& camera,
                          double theta, double z, bool use_sliding, const Eigen::Matrix<double, 1, 6>& d_theta_d_screw,
                          Eigen::Vector2d* pixel, Eigen::Matrix<double, 2, 6>* d_pixel_d_screw) {
  return RulingPointJacobian(RulingLine(cone, world_from_cone, theta), camera, z, use_sliding, d_theta_d_screw, pixel,
                             d_pixel_d_screw);
}

}  // namespace conetrack::tracker
