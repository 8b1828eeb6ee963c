// BodyModel: the articulated body of conetrack, 19 truncated elliptical cones
// on 5 kinematic chains sharing one root part (paper, sections 2.4 and 3).
//
// Purpose: an immutable description of the body (Pinocchio's `Model`): parts,
// their parents, joint positions, rotational degrees of freedom with limits,
// and one truncated elliptical cone per part. Per-frame state lives in a
// separate workspace (kinematics.h), so one model is shared by every thread.
//
// Parameters (the 54 of the paper for the default model):
//   params[0..2]  root rotation: rotation vector (axis * angle, rad) of
//                 world_from_root relative to the model's zero pose
//   params[3..5]  root translation: world position of the root joint (m)
//   params[6..]   joint angles (rad), in the order of the DOFs in the file
// In the zero pose (all joint angles 0, root rotation identity) every part
// frame is parallel to the world frame: x to the subject's right, y forward
// (the way the subject faces), z up. A part frame's origin is its joint.
//
// Cone (eq. 12), in the cone's own frame (z along the cone axis):
//   X(theta, z) = (a cos(theta) (1 + k z), b sin(theta) (1 + k z), z),  z in [z1, z2]
// part_from_cone places the cone in its part's frame.
//
// Units: metres and radians in memory; the model file gives lengths in metres
// and joint limits in degrees.
//
// File format ("conetrack-body 1"), one statement per line, '#' comments:
//   conetrack-body 1
//   name   <model name>
//   height <metres>                      (standing height, used by Scaled())
//   part   <name> <parent|-> joint <x> <y> <z>      (zero-pose joint position, world, m)
//   dof    <part> <dof name> <x|y|z|ax,ay,az> <lower_deg> <upper_deg> [rest <factor>]
//   cone   <part> from <x y z> to <x y z> radii <a> <b> scale <end/start> xaxis <x y z>
// `dof` lines of a part are applied in file order: R = R(axis1, l1) R(axis2, l2) ...
// (intrinsic, each axis in the part frame rotated by the previous ones). The
// root part (parent '-') has the 6 free parameters and takes no `dof` line.
// `cone` gives its start and end on the axis in part coordinates, the half-axes
// at the start (a along the cone's x axis, b along its y axis), the ratio of the
// end's radii to the start's (1 + k L), and a hint for the cone's x axis.
// `rest` scales the tracker's pull of this DOF towards the zero pose
// (TrackerOptions::rest_prior_weight; default 1, >= 0): 0 or small for a DOF the
// silhouettes observe well, which the pull could only bias.
//
// Thread-safety: immutable after construction; share freely.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <stdexcept>
#include <string>
#include <vector>

namespace conetrack::tracker {

// Thrown for malformed model files: the message names the file and line.
class ModelError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// A truncated elliptical cone (eq. 12) in its own frame.
struct Cone {
  double a = 0;   // half-axis along cone x at z = 0 (m)
  double b = 0;   // half-axis along cone y at z = 0 (m)
  double k = 0;   // taper (1/m): the section scales by (1 + k z)
  double z1 = 0;  // start of the truncated cone on its axis (m)
  double z2 = 0;  // end (m), z2 > z1
  Eigen::Isometry3d part_from_cone = Eigen::Isometry3d::Identity();

  // Surface point X(theta, z) of eq. 12, in cone coordinates.
  Eigen::Vector3d SurfacePoint(double theta, double z) const {
    const double s = 1.0 + k * z;
    return {a * std::cos(theta) * s, b * std::sin(theta) * s, z};
  }
};

// One rotational degree of freedom of a joint.
struct Dof {
  std::string name;                  // e.g. "l_knee.flex"
  int part = -1;                     // the part this DOF moves
  Eigen::Vector3d axis_in_part;      // unit axis, part frame before this DOF's own rotation
  double lower_rad = -M_PI, upper_rad = M_PI;
  double rest_prior_scale = 1.0;     // the file's `rest` factor (>= 0): scales the tracker's rest prior on this DOF
};

struct Part {
  std::string name;
  int parent = -1;                       // -1 for the root
  Eigen::Vector3d joint_in_world_zero;   // joint position in the zero pose (world, m)
  Eigen::Vector3d joint_in_parent;       // joint position in the parent's frame (m)
  std::vector<int> dofs;                 // indices into BodyModel::dofs(), in application order
  Cone cone;
};

class BodyModel {
 public:
  static constexpr int kRootParams = 6;

  // Parses the text of a model file. `source` names it in error messages.
  static BodyModel Parse(const std::string& text, const std::string& source);
  static BodyModel Load(const std::string& path);
  // The default adult model shipped with the product (tracker/models/default_adult.body),
  // compiled into the library so that nothing outside the binary is needed.
  static BodyModel DefaultAdult();
  static const char* DefaultAdultText();

  // The same model scaled uniformly to a standing height (lengths and radii).
  BodyModel Scaled(double height_m) const;
  // The same model with one part's length (its children's joints and its cone
  // along the axis) and radii scaled. Used for shape mismatch and subject fitting.
  BodyModel WithPartScale(int part, double length_scale, double radius_scale) const;
  // The same with the two half-axes of the part's cone scaled separately (a: along cone x, b: along cone y).
  BodyModel WithPartScale(int part, double length_scale, double a_scale, double b_scale) const;

  const std::string& name() const { return name_; }
  double height_m() const { return height_m_; }
  const std::vector<Part>& parts() const { return parts_; }
  const std::vector<Dof>& dofs() const { return dofs_; }
  int num_parts() const { return static_cast<int>(parts_.size()); }
  int num_joint_dofs() const { return static_cast<int>(dofs_.size()); }
  int num_params() const { return kRootParams + num_joint_dofs(); }
  int root() const { return 0; }
  int PartIndex(const std::string& name) const;  // -1 when absent
  int DofIndex(const std::string& name) const;   // -1 when absent (index into dofs())
  // Whether joint DOF d turns its part about the part's own cone axis (|cos| of the angle between the DOF's axis
  // and the cone axis in the part frame >= 0.9): a twist, e.g. forearm pronation, as opposed to a swing.
  bool IsTwist(int d) const;
  // Children listed after parents (parts() is in this order already).
  // For each parameter, whether it moves the given part (root params move all).
  bool ParamMovesPart(int param, int part) const;
  // Names of the 54 parameters: root.rx root.ry root.rz root.x root.y root.z, then DOF names.
  std::vector<std::string> ParamNames() const;
  // The left/right counterpart of a part ("l_thigh" <-> "r_thigh"), itself if none.
  int MirrorPart(int part) const;

  // Serialises back to the file format (Parse(ToText()) reproduces the model).
  std::string ToText() const;

 private:
  void Finalize();  // computes joint_in_parent and ancestor tables

  std::string name_ = "unnamed";
  double height_m_ = 1.75;
  std::vector<Part> parts_;
  std::vector<Dof> dofs_;
  std::vector<std::vector<bool>> param_moves_part_;  // [param][part]
};

}  // namespace conetrack::tracker
