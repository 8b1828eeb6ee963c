#include "tracker/kinematics.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace conetrack::tracker {

Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return m;
}

Eigen::Vector3d RotationVector(const Eigen::Matrix3d& R) {
  const Eigen::AngleAxisd aa(R);
  return aa.axis() * aa.angle();
}

Eigen::Matrix3d RotationFromVector(const Eigen::Vector3d& v) {
  const double angle = v.norm();
  if (angle < 1e-12) return Eigen::Matrix3d::Identity() + Skew(v);
  return Eigen::AngleAxisd(angle, v / angle).toRotationMatrix();
}

Pose Pose::Zero(const BodyModel& model) {
  Pose p;
  p.root_translation_m = model.parts()[model.root()].joint_in_world_zero;
  p.joint_angles_rad = Eigen::VectorXd::Zero(model.num_joint_dofs());
  return p;
}

Eigen::VectorXd Pose::ToVector() const {
  Eigen::VectorXd v(num_params());
  v.head<3>() = RotationVector(root_rotation);
  v.segment<3>(3) = root_translation_m;
  v.tail(joint_angles_rad.size()) = joint_angles_rad;
  return v;
}

Pose Pose::FromVector(const Eigen::VectorXd& params) {
  Pose p;
  p.root_rotation = RotationFromVector(params.head<3>());
  p.root_translation_m = params.segment<3>(3);
  p.joint_angles_rad = params.tail(params.size() - 6);
  return p;
}

void Pose::Plus(const Eigen::VectorXd& delta) {
  root_rotation = RotationFromVector(delta.head<3>()) * root_rotation;
  // Keep R orthonormal over hours of tracking.
  const Eigen::Quaterniond q(root_rotation);
  root_rotation = q.normalized().toRotationMatrix();
  root_translation_m += delta.segment<3>(3);
  joint_angles_rad += delta.tail(joint_angles_rad.size());
}

Eigen::VectorXd Pose::Minus(const Pose& other) const {
  Eigen::VectorXd d(num_params());
  d.head<3>() = RotationVector(root_rotation * other.root_rotation.transpose());
  d.segment<3>(3) = root_translation_m - other.root_translation_m;
  d.tail(joint_angles_rad.size()) = joint_angles_rad - other.joint_angles_rad;
  return d;
}

int Pose::ClampToLimits(const BodyModel& model) {
  int n = 0;
  for (int i = 0; i < model.num_joint_dofs(); ++i) {
    const Dof& d = model.dofs()[i];
    const double c = std::clamp(joint_angles_rad[i], d.lower_rad, d.upper_rad);
    if (c != joint_angles_rad[i]) ++n;
    joint_angles_rad[i] = c;
  }
  return n;
}

KinematicsData::KinematicsData(const BodyModel& model)
    : world_from_part(model.num_parts(), Eigen::Isometry3d::Identity()),
      screws(Eigen::Matrix<double, 6, Eigen::Dynamic>::Zero(6, model.num_params())) {}

Eigen::Matrix3d JointRotation(const BodyModel& model, int part, const Eigen::VectorXd& q) {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  for (int d : model.parts()[part].dofs) R = R * Eigen::AngleAxisd(q[d], model.dofs()[d].axis_in_part).toRotationMatrix();
  return R;
}

void ForwardKinematics(const BodyModel& model, const Pose& pose, KinematicsData* data, bool with_screws) {
  const auto& parts = model.parts();
  auto& T = data->world_from_part;
  T[0].linear() = pose.root_rotation;
  T[0].translation() = pose.root_translation_m;
  if (with_screws) {
    const Eigen::Vector3d& t = pose.root_translation_m;
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d e = Eigen::Vector3d::Unit(k);
      data->screws.col(k) << e, t.cross(e);
      data->screws.col(3 + k) << Eigen::Vector3d::Zero(), e;
    }
  }
  for (int i = 1; i < model.num_parts(); ++i) {
    const Part& p = parts[i];
    const Eigen::Isometry3d& parent = T[p.parent];
    const Eigen::Vector3d joint = parent * p.joint_in_parent;
    Eigen::Matrix3d R = parent.linear();
    for (int d : p.dofs) {
      const Eigen::Vector3d& axis = model.dofs()[d].axis_in_part;
      if (with_screws) {
        const Eigen::Vector3d w = R * axis;
        data->screws.col(BodyModel::kRootParams + d) << w, joint.cross(w);
      }
      R = R * Eigen::AngleAxisd(pose.joint_angles_rad[d], axis).toRotationMatrix();
    }
    T[i].linear() = R;
    T[i].translation() = joint;
  }
}

Eigen::Matrix<double, 6, Eigen::Dynamic> PartScrewJacobian(const BodyModel& model, const KinematicsData& data,
                                                           int part) {
  Eigen::Matrix<double, 6, Eigen::Dynamic> J = data.screws;
  for (int j = 0; j < model.num_params(); ++j)
    if (!model.ParamMovesPart(j, part)) J.col(j).setZero();
  return J;
}

std::vector<Eigen::Vector3d> JointCentres(const KinematicsData& data) {
  std::vector<Eigen::Vector3d> c;
  c.reserve(data.world_from_part.size());
  for (const auto& T : data.world_from_part) c.push_back(T.translation());
  return c;
}

namespace {

// Index of a coordinate axis (0, 1, 2), or -1 if the axis is not one.
int CoordinateAxis(const Eigen::Vector3d& a) {
  for (int k = 0; k < 3; ++k)
    if (std::abs(a[k] - 1.0) < 1e-12) return k;
  return -1;
}

}  // namespace

void FitJointAngles(const BodyModel& model, int part, const Eigen::Matrix3d& target, bool clamp,
                    Eigen::VectorXd* q) {
  const std::vector<int>& dofs = model.parts()[part].dofs;
  if (dofs.empty()) return;
  bool closed_form = dofs.size() == 3;
  int ax[3] = {-1, -1, -1};
  if (closed_form) {
    for (int n = 0; n < 3; ++n) ax[n] = CoordinateAxis(model.dofs()[dofs[n]].axis_in_part);
    closed_form = ax[0] >= 0 && ax[1] >= 0 && ax[2] >= 0 && ax[0] != ax[1] && ax[1] != ax[2] && ax[0] != ax[2];
  }
  if (closed_form) {
    // Intrinsic Tait-Bryan R = R_i(a) R_j(b) R_k(c).
    const int i = ax[0], j = ax[1], k = ax[2];
    const double s = ((j - i + 3) % 3 == 1) ? 1.0 : -1.0;  // even permutation of (x, y, z)
    const double sb = std::clamp(s * target(i, k), -1.0, 1.0);
    (*q)[dofs[1]] = std::asin(sb);
    (*q)[dofs[0]] = std::atan2(-s * target(j, k), target(k, k));
    (*q)[dofs[2]] = std::atan2(-s * target(i, j), target(i, i));
  } else {
    // Gauss-Newton on r = log(R(l)^T target), with J from the body-frame axes.
    for (int it = 0; it < 30; ++it) {
      const Eigen::Matrix3d R = JointRotation(model, part, *q);
      const Eigen::Vector3d r = RotationVector(R.transpose() * target);
      if (r.norm() < 1e-12) break;
      Eigen::MatrixXd J(3, dofs.size());
      Eigen::Matrix3d prefix = Eigen::Matrix3d::Identity();
      for (size_t n = 0; n < dofs.size(); ++n) {
        const Eigen::Vector3d& a = model.dofs()[dofs[n]].axis_in_part;
        // axis of DOF n in the part's final frame
        J.col(n) = R.transpose() * prefix * a;
        prefix = prefix * Eigen::AngleAxisd((*q)[dofs[n]], a).toRotationMatrix();
      }
      const Eigen::VectorXd step = J.colPivHouseholderQr().solve(r);
      for (size_t n = 0; n < dofs.size(); ++n) (*q)[dofs[n]] += step[n];
      if (step.norm() < 1e-12) break;
    }
  }
  if (clamp)
    for (int d : dofs) (*q)[d] = std::clamp((*q)[d], model.dofs()[d].lower_rad, model.dofs()[d].upper_rad);
}

double HalfTurnLimb(const BodyModel& model, const KinematicsData& fk, int part, Pose* pose) {
  if (part <= 0 || part >= model.num_parts())
    throw std::invalid_argument("HalfTurnLimb: part " + std::to_string(part) + " is not a non-root part");
  // world_from_part of the flipped chain as its new joint angles give it, filled parent before child (parts() is
  // in that order, and a part's descendants follow it).
  std::vector<Eigen::Matrix3d> achieved(model.num_parts());
  std::vector<bool> in_chain(model.num_parts(), false);
  in_chain[part] = true;
  double worst = 0;
  for (int q = part; q < model.num_parts(); ++q) {
    const Part& pq = model.parts()[q];
    if (q != part && !(pq.parent >= 0 && in_chain[pq.parent])) continue;
    in_chain[q] = true;
    const Eigen::Vector3d axis = (pq.cone.part_from_cone.linear() * Eigen::Vector3d::UnitZ()).normalized();
    const Eigen::Matrix3d desired =
        fk.world_from_part[q].linear() * Eigen::AngleAxisd(M_PI, axis).toRotationMatrix();
    const Eigen::Matrix3d parent = q == part ? fk.world_from_part[pq.parent].linear() : achieved[pq.parent];
    FitJointAngles(model, q, parent.transpose() * desired, true, &pose->joint_angles_rad);
    achieved[q] = parent * JointRotation(model, q, pose->joint_angles_rad);
    worst = std::max(worst, Eigen::AngleAxisd(achieved[q].transpose() * desired).angle());
  }
  return worst;
}

double RollAboutBone(const BodyModel& model, const KinematicsData& fk, int part, double angle_rad, Pose* pose) {
  if (part <= 0 || part >= model.num_parts())
    throw std::invalid_argument("RollAboutBone: part " + std::to_string(part) + " is not a non-root part");
  const Part& p = model.parts()[part];
  const Eigen::Vector3d axis = (p.cone.part_from_cone.linear() * Eigen::Vector3d::UnitZ()).normalized();
  // Turning about the part's own axis: world R -> R Rot(angle, axis), i.e. parent_from_part -> J Rot(angle, axis).
  const Eigen::Matrix3d parent_from_part =
      fk.world_from_part[p.parent].linear().transpose() * fk.world_from_part[part].linear();
  const Eigen::Matrix3d desired = parent_from_part * Eigen::AngleAxisd(angle_rad, axis).toRotationMatrix();
  FitJointAngles(model, part, desired, true, &pose->joint_angles_rad);
  return Eigen::AngleAxisd(JointRotation(model, part, pose->joint_angles_rad).transpose() * desired).angle();
}

}  // namespace conetrack::tracker
