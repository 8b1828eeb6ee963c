// Kinematics of the body model: pose parameters, forward kinematics and the
// kinematic-screw Jacobian J_H (paper, sections 3 and 4).
//
// Pose: the 54 parameters Phi = (Psi, Lambda) of the paper. The root rotation
// is kept as a rotation matrix and perturbed on the left in the world frame,
//   R <- exp([delta]x) R,
// instead of the paper's R = Rz Ry Rx (eq. 51), which locks at +-90 degrees of
// its middle angle; exported parameters use the rotation vector of R. Joint
// angles are the paper's lambda_i, zero in the model's zero pose (the
// zero-reference chain of section 3.2, eq. 41: every Q_i is the identity at 0).
//
// Forward kinematics composes H = F(Psi) Q_1(lambda_1) ... Q_p(lambda_p)
// (eq. 42) as world_from_part = world_from_parent * T(joint_in_parent) *
// R(axis_1, lambda_1) * ... for every part, parents first.
//
// J_H (eq. 54): every parameter moves the parts below it by a rigid motion
// whose kinematic screw (Omega, V) we express about the WORLD ORIGIN, so that
// the velocity of any world point X moved by parameter j is
//   dX/dphi_j = Omega_j x X + V_j          (eq. 23/24 with A = [-[X]x  I])
// A revolute DOF with world axis w through joint p has (Omega, V) = (w, p x w);
// the root rotation increment has (e_k, t_root x e_k), the root translation (0, e_k).
// A parameter's screw is the same for every part it moves, so J_H of part p is
// the 6 x 54 matrix `screws` with the columns of parameters that do not move p
// set to zero (BodyModel::ParamMovesPart).
//
// Units: metres, radians. Frames: world (z up), part frames (origin at joint).
// Thread-safety: functions are pure; KinematicsData is a per-thread workspace.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <vector>

#include "tracker/body_model.h"

namespace conetrack::tracker {

struct Pose {
  Eigen::Matrix3d root_rotation = Eigen::Matrix3d::Identity();  // world_from_root rotation
  Eigen::Vector3d root_translation_m = Eigen::Vector3d::Zero();  // world position of the root joint
  Eigen::VectorXd joint_angles_rad;                               // one per BodyModel DOF

  // The zero pose: joint angles 0, root at its zero-pose position.
  static Pose Zero(const BodyModel& model);
  // Parameter vector: [rotation vector (3), translation (3), joint angles].
  Eigen::VectorXd ToVector() const;
  static Pose FromVector(const Eigen::VectorXd& params);
  // Applies an increment in the tangent space used by J_H: the root rotation
  // is left-multiplied by exp(delta[0..2]) (world frame), the rest is added.
  void Plus(const Eigen::VectorXd& delta);
  // The increment d such that other.Plus(d) == *this.
  Eigen::VectorXd Minus(const Pose& other) const;
  // Clamps the joint angles into the model's limits. Returns how many were clamped.
  int ClampToLimits(const BodyModel& model);
  int num_params() const { return 6 + static_cast<int>(joint_angles_rad.size()); }
};

// Per-thread workspace of forward kinematics (Pinocchio's `Data`).
struct KinematicsData {
  explicit KinematicsData(const BodyModel& model);
  std::vector<Eigen::Isometry3d> world_from_part;
  // 6 x num_params: column j = (Omega_j, V_j), the screw of parameter j about
  // the world origin (filled when ForwardKinematics is asked for it).
  Eigen::Matrix<double, 6, Eigen::Dynamic> screws;
};

// Rotation of one joint: R(axis_1, l_1) R(axis_2, l_2) ... for the part's DOFs.
Eigen::Matrix3d JointRotation(const BodyModel& model, int part, const Eigen::VectorXd& joint_angles_rad);

// Fills data.world_from_part, and data.screws when with_screws is true.
void ForwardKinematics(const BodyModel& model, const Pose& pose, KinematicsData* data, bool with_screws = false);

// J_H of eq. 54 for one part: 6 x num_params, (Omega; V) about the world origin.
Eigen::Matrix<double, 6, Eigen::Dynamic> PartScrewJacobian(const BodyModel& model, const KinematicsData& data,
                                                           int part);

// World positions of the joint centres (the origin of every part frame), metres.
std::vector<Eigen::Vector3d> JointCentres(const KinematicsData& data);

// Joint angles of one part that best reproduce a desired joint rotation
// parent_from_part (the rotation R(axis_1, l_1)... of JointRotation). Exact
// for three distinct coordinate axes (closed-form Tait-Bryan), least squares
// on the rotation's log otherwise (1- and 2-DOF joints). The result is
// clamped to the limits when clamp is true. Writes the part's entries of joint_angles_rad.
void FitJointAngles(const BodyModel& model, int part, const Eigen::Matrix3d& parent_from_part, bool clamp,
                    Eigen::VectorXd* joint_angles_rad);

// The half-turn flip of a limb (the tracker's roll flip, TrackerOptions::roll_flip_interval): `part` turned by
// half a turn about its own cone axis (for a limb, its bone: the joint and the next joint stay put), and every
// part it carries likewise about its own cone axis, each re-expressed as joint angles of its joint relative to
// its already flipped parent (FitJointAngles, clamped to the limits). A truncated elliptical cone turned by half
// a turn about its axis has the same surface, so where the joints can represent the flipped chain the
// silhouettes are those of *pose; the joint angles are not: a nearly straight elbow bent by +f becomes one bent
// by -f, on the upper arm's other roll. `fk` holds the forward kinematics of *pose; the parts' entries of
// pose->joint_angles_rad are replaced. Returns the largest angle (rad) between a part's flipped world orientation
// and the one its new joint angles give (0 when the limits and the joints' DOFs represent the flip exactly).
double HalfTurnLimb(const BodyModel& model, const KinematicsData& fk, int part, Pose* pose);

// `part` turned by `angle_rad` about its own cone axis (for a limb, its bone), the parts it carries with it (their
// joint angles unchanged), re-expressed as joint angles of `part` (FitJointAngles, clamped to the limits): the
// tracker's partial roll of a nearly straight limb (TrackerOptions::roll_flip_partial_deg). `fk` holds the forward
// kinematics of *pose; the part's entries of pose->joint_angles_rad are replaced. Returns the angle (rad) between
// the turned orientation and the one the new joint angles give (0 when the limits allow the turn).
double RollAboutBone(const BodyModel& model, const KinematicsData& fk, int part, double angle_rad, Pose* pose);

// Rotation vector (axis * angle) of a rotation matrix, and its inverse.
Eigen::Vector3d RotationVector(const Eigen::Matrix3d& R);
Eigen::Matrix3d RotationFromVector(const Eigen::Vector3d& v);
Eigen::Matrix3d Skew(const Eigen::Vector3d& v);

}  // namespace conetrack::tracker
