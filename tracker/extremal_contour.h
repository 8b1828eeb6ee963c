// Extremal contours of a truncated elliptical cone (paper, section 2).
//
// Purpose: the contour generators (eq. 11, 13) of one cone seen from one
// camera centre, the contour points sampled along them and projected through
// the real camera model, and the point Jacobian
//   d pixel / d screw = J_I (A + B)                      (eq. 16, 24, 31)
// with respect to the kinematic screw (Omega, V) of the cone's rigid motion,
// expressed ABOUT THE WORLD ORIGIN as in kinematics.h (dX = Omega x X + V).
// Multiplying by the part's screw Jacobian J_H (kinematics.h) gives eq. 55.
//
// Derivation (cone frame, eq. 12): X(theta, z) = s (a cos, b sin, 0) + (0,0,z),
// s = 1 + k z. The normal of eq. 4 is n = X_z x X_theta = -s N(theta) with
//   N(theta) = (b cos theta, a sin theta, -a b k)
// and X . N = a b for every (theta, z). With c = R^T (C - t) = -m the camera
// centre in the cone frame, the constraint (eq. 6) (X + m)^T n = 0 becomes
//   F cos theta + G sin theta + H = 0,  F = b m_x, G = a m_y, H = a b (1 - k m_z)
// independent of z (eq. 11). Two real roots exist iff F^2 + G^2 > H^2, i.e.
// the camera centre is outside the (infinite) cone; otherwise no contour.
// Eq. 13 is solved in the form theta = 2 atan2(q, H - F), 2 atan2(F + H, q)
// with q = -(G + sign(G) sqrt(F^2 + G^2 - H^2)), which is exact at
// theta = pi (H - F = 0) and free of cancellation.
//
// Sliding (eq. 25-31, z held fixed, eq. 26): under a screw (Omega, V) about
// the world origin, dc = R^T (C x Omega - V); differentiating
// g(theta, c) = a b - c . N(theta) = 0 implicitly gives
//   d theta / d(Omega, V) = (R N)^T [ -[C]x , I ] / (c . N_theta(theta))
// (the paper's eq. 29 uses a screw about t and other signs), and
//   B = R X_theta(theta, z) d theta / d(Omega, V).
//
// Units: metres, radians, pixels. Thread-safety: pure functions.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "calib/camera.h"
#include "tracker/body_model.h"

namespace conetrack::tracker {

struct ContourGenerator {
  bool valid = false;       // false: camera centre inside the cone (or on it): no contour
  double theta[2] = {0, 0};  // the two rulings X(theta_i, z), z in [z1, z2]
  double F = 0, G = 0, H = 0;  // coefficients of F cos + G sin + H = 0
};

// Solves eq. 11/13 for m = R^T (t - C) (cone frame; R, t = world_from_cone, C = camera centre in world).
ContourGenerator SolveContourGenerator(const Cone& cone, const Eigen::Vector3d& m);
// Convenience: the same from world_from_cone and the camera centre in world coordinates.
ContourGenerator SolveContourGenerator(const Cone& cone, const Eigen::Isometry3d& world_from_cone,
                                       const Eigen::Vector3d& camera_center_in_world);

// Left-hand side of eq. 6, (X + m)^T n with n = X_z x X_theta (eq. 4), in cone coordinates (m^3).
double ContourConstraint(const Cone& cone, double theta, double z, const Eigen::Vector3d& m);

// d theta / d (Omega, V) of the ruling theta (sliding, eq. 29 corrected), screw about the world origin.
Eigen::Matrix<double, 1, 6> SlidingThetaJacobian(const Cone& cone, double theta, const Eigen::Isometry3d& world_from_cone,
                                                 const Eigen::Vector3d& camera_center_in_world);

// The world point X(theta, z) of a ruling, its pixel, and d pixel / d (Omega, V) = J_I (A + B)
// (B only when use_sliding). Returns false when the point does not project (behind the camera).
// d_theta_d_screw is SlidingThetaJacobian() of this ruling (shared by all its points).
bool ContourPointJacobian(const Cone& cone, const Eigen::Isometry3d& world_from_cone, const calib::Camera& camera,
                          double theta, double z, bool use_sliding, const Eigen::Matrix<double, 1, 6>& d_theta_d_screw,
                          Eigen::Vector2d* pixel, Eigen::Matrix<double, 2, 6>* d_pixel_d_screw);

// One ruling theta of a cone, in world coordinates. At fixed theta eq. 12 is linear in z:
//   X(theta, z) = (a cos, b sin, 0) + z (a k cos, b k sin, 1)          (cone frame)
// and so is the sliding tangent X_theta(theta, z) = (-a sin, b cos, 0) + z (-a k sin, b k cos, 0). Both are
// mapped to the world once per ruling, so that each of its contour points costs an axpy and a projection
// instead of a rigid transform, a sine and a cosine (ContourPointJacobian gives the same numbers).
// Units: metres. Thread-safety: a value.
struct RulingLine {
  RulingLine(const Cone& cone, const Eigen::Isometry3d& world_from_cone, double theta);
  Eigen::Vector3d Point(double z) const { return origin + z * direction; }          // world X(theta, z)
  Eigen::Vector3d Tangent(double z) const { return tangent0 + z * tangent1; }       // world R X_theta(theta, z)
  Eigen::Vector3d origin, direction, tangent0, tangent1;
};

// The pixel of the ruling's point at z (false: behind the camera).
bool RulingPointPixel(const RulingLine& line, const calib::Camera& camera, double z, Eigen::Vector2d* pixel);
// The pixel and d pixel / d (Omega, V) = J_I (A + B) of the ruling's point at z, as ContourPointJacobian.
bool RulingPointJacobian(const RulingLine& line, const calib::Camera& camera, double z, bool use_sliding,
                         const Eigen::Matrix<double, 1, 6>& d_theta_d_screw, Eigen::Vector2d* pixel,
                         Eigen::Matrix<double, 2, 6>* d_pixel_d_screw);

// The z of sample i of n along a ruling: uniform, away from the end caps.
inline double RulingSampleZ(const Cone& cone, int i, int n) { return cone.z1 + (i + 0.5) / n * (cone.z2 - cone.z1); }

}  // namespace conetrack::tracker
