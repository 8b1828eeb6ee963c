// BVH (Biovision Hierarchy) motion files: parser and forward kinematics.
//
// Purpose: read motion-capture clips (e.g. the CMU database's BVH conversion)
// so that they can be retargeted to the body model (tracker/retarget.h).
//
// Accepted input: HIERARCHY with one ROOT, nested JOINTs and End Sites, any
// number of channels per joint in ANY order among Xposition Yposition
// Zposition Xrotation Yrotation Zrotation (so translation channels on any
// joint), then MOTION with "Frames: N", "Frame Time: t" and N lines of
// numbers. Line endings LF, CRLF or CR (mixed too). Keywords are
// case-sensitive as in the format; numbers are C locale.
// Malformed input throws BvhError whose message starts with "file:line: ".
//
// Semantics (the usual ones, as in Blender and MotionBuilder):
//  - a joint's local transform is T(t) * R, with R = R_c1 R_c2 R_c3 the
//    rotation channels composed in the order they are listed (intrinsic),
//    angles in degrees;
//  - t is the OFFSET, except for the coordinates that have a position
//    channel: those REPLACE the offset coordinate (translation channels carry
//    the joint's full local position, as MotionBuilder writes them; for a
//    root with a zero offset, as in the CMU files, both conventions agree).
//    BvhOptions::position_channels_add_to_offset selects the other convention.
//  - world_from_joint = world_from_parent * local. In the rest pose (no
//    rotation, every joint at its OFFSET) joints sit at the sums of the
//    offsets. Positions are in the file's units, axes as in the file (usually
//    Y up).
//
// Thread-safety: plain values and pure functions.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <stdexcept>
#include <string>
#include <vector>

namespace conetrack::tracker {

class BvhError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

enum class BvhChannel { kXposition, kYposition, kZposition, kXrotation, kYrotation, kZrotation };
const char* BvhChannelName(BvhChannel channel);

struct BvhJoint {
  std::string name;
  int parent = -1;                       // index into Bvh::joints, -1 for the root
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();
  std::vector<BvhChannel> channels;
  int first_channel = 0;                 // index of channels[0] in a motion line
  std::vector<int> children;
  bool has_end_site = false;
  Eigen::Vector3d end_site = Eigen::Vector3d::Zero();  // End Site offset (joint frame)
  int line = 0;                          // line of the ROOT/JOINT statement
};

struct BvhOptions {
  bool position_channels_add_to_offset = false;  // see the header comment
};

struct Bvh {
  std::string source;                     // file name for messages
  std::vector<BvhJoint> joints;           // parents before children (file order)
  int num_channels = 0;
  double frame_time_s = 0;
  Eigen::MatrixXd frames;                 // num_frames x num_channels, as in the file
  BvhOptions options;

  int num_frames() const { return static_cast<int>(frames.rows()); }
  double fps() const { return frame_time_s > 0 ? 1.0 / frame_time_s : 0.0; }
  int JointIndex(const std::string& name) const;  // -1 when absent

  // world_from_joint for every joint at one frame (file units and axes).
  // frame = -1 gives the rest pose (offsets only, no rotation).
  void ForwardKinematics(int frame, std::vector<Eigen::Isometry3d>* world_from_joint) const;
  // World position of a joint's End Site (requires has_end_site).
  Eigen::Vector3d EndSiteInWorld(int joint, const std::vector<Eigen::Isometry3d>& world_from_joint) const;
};

// Parses the text of a BVH file; `source` names it in error messages.
Bvh ParseBvh(const std::string& text, const std::string& source, const BvhOptions& options = {});
// Reads and parses a file. Throws BvhError (naming the file) when it cannot be read.
Bvh LoadBvh(const std::string& path, const BvhOptions& options = {});

}  // namespace conetrack::tracker
