// Retargeting a BVH clip to the body model: the ground-truth 54-parameter
// trajectory of a real motion.
//
// Purpose: turn motion capture (tracker/bvh.h) into a Motion of a BodyModel
// (tracker/motion.h), so that the synthetic rig can render it and the
// evaluation can compare the tracker with it.
//
// Method (orientation transfer with a constant rest correction per part):
//  1. Axes and units: BVH positions (file units, Y up by default) map to the
//     model's world (metres, Z up) by p_m = s W p_b, rotations by W R_b W^T,
//     with W = (x, y, z) -> (x, -z, y) and s the unit scale (auto-detected
//     from the subject's rest height, or given).
//  2. Each model part p is driven by one BVH joint j(p) (the joint whose
//     rotation orients the bone), with a bone end e(p) (a child joint or the
//     End Site). A constant correction C_p maps the model's zero-pose part
//     frame to the BVH rest pose of that bone: C_p = MinRot(H d_model(p) ->
//     W d_bvh(p)) H, where d_* are the bone directions in the two rest poses
//     and H the heading that turns the model's facing (+y) into the BVH rest
//     pose's facing (from the hips' right-left axis).
//  3. Per frame: world rotation of part p = W R_b(j(p)) W^T C_p; the root
//     (pelvis) takes it directly, with its position from the BVH root joint;
//     every other part gets its joint angles from FitJointAngles(model, p,
//     achieved_parent^T * desired_p, clamp) with the ACHIEVED rotation of
//     its parent (so that approximations do not accumulate down a chain).
//  4. Optionally the model is first scaled to the subject's rest height
//     (BodyModel::Scaled) and the clip is re-centred horizontally on the
//     origin (the centre of its horizontal range), then resampled to the rig's
//     frame rate (ResampleMotion).
//  5. Roll-free round parts (RetargetOptions::roll_free_round_parts): a part
//     whose cone is round (a = b) about its bone and whose children all hang
//     on ball joints (3 DOFs) -- the clavicles -- gets only the swing of its
//     transferred rotation (the smallest rotation taking its bone to the BVH
//     bone's direction), not the BVH's roll about the bone. That roll changes
//     no image (the cone is round, the children take their world orientation
//     from the BVH anyway and their joint centres lie on the bone): a truth
//     carrying it would score a tracker on a value no camera observes (the
//     CMU clips hold the clavicle roll constant at ~10 deg; trackers keep it
//     at their prior and shift the shoulder flexion by as much, so both
//     DOFs were ~9 deg off while their sum was within ~1 deg).
//  6. Roll joints (RetargetMapEntry::roll_joint, RetargetOptions::roll_joints):
//     a part may take, on top of its own joint's rotation, the roll about its
//     bone of a BVH joint at the bone's end (the twist of that joint's local
//     rotation about the bone; its swing is left to the part below). The CMU
//     conversion models pronation / supination as a roll of the wrist
//     segment: its LeftHand / RightHand rotation is a pure roll about the
//     forearm bone (the ASF's lwrist has the single DOF ry; the cgspeed
//     clips hold its other two channels at 0), and LeftFingerBase carries
//     the hand's flexion and deviation. Anatomically that roll is the
//     forearm's (the wrist has no axial rotation), and it is the model's
//     forearm twist (+-90 deg, pronation's range). Without this step it
//     lands in the hand twist (+-30 deg; 8-17 deg mean magnitude on the CMU
//     clips), which the tracker can tell from the forearm twist only through
//     the forearm's slight ellipticity: the two were 8-15 deg off each while
//     their sum was within 6-12 deg. The CMU table maps the forearms' roll
//     to LeftHand / RightHand; the common naming's wrist is the hand itself
//     and has no such entry.
//  7. Swing-only parts (RetargetMapEntry::swing_only, RetargetOptions::
//     swing_only_parts): like step 5, the part gets only the swing of its
//     transferred rotation relative to its parent (the smallest rotation
//     taking its bone where the BVH's goes), for a BVH joint that has no roll
//     DOF of its own. The CMU feet: the ASF's lfoot has rx rz only, so the
//     foot's roll about its bone is inherited, and the cgspeed skeleton's
//     rest pose has the legs splayed 20 deg (LHipJoint -> LeftUpLeg offset
//     2.53, -6.96, 0): bringing a leg vertical (LeftUpLeg Z ~ -18 deg in
//     every clip) rolls the foot by as much. Transferred, that gave a
//     constant foot twist of +-17 deg (sd 1.5 on 07_01 and 16_07, mirrored
//     between the feet) that no capture measured, on a nearly round section
//     (0.045 x 0.040 m) that the tracker's rest prior holds at about half.
//  8. Bounded fits (RetargetOptions::bounded_fit): the fits of steps 3-7
//     are free (closed-form Tait-Bryan angles, the hinge pairs' least
//     squares), and a capture often leaves the model's limits (a hand bent
//     past its deviation, a foot pointed past its flexion). Clamping each
//     angle on its own keeps the other two of a ball joint as the free fit
//     left them, which can turn the part far from anything the capture did:
//     on CMU 05_04 the right hand flipped by 113-168 deg between frames and
//     a bone was 114 deg off its BVH direction. A fit that leaves the limits
//     is also solved inside them (bounded least squares on the same
//     residual, from the clamped angles and from the previous BVH frame's,
//     plus a weak pull towards the previous frame's angles); the bounded
//     solution replaces the clamped one when it brings the parts' world
//     orientations at least bounded_fit_min_gain_deg nearer the free
//     solution's. Milder cases keep the clamped angles, and with them the
//     capture's own values of the DOFs that stayed inside (on the five CMU
//     clips only 05_04 has fits that gain even 1 deg: 383 of its 2351 fits
//     outside the limits, 59 by 5 deg or more; its bone directions' largest
//     error 114 -> 45 deg).
// Residuals are reported: model joint centres against the BVH joint
// positions (mm) and model bone directions against the BVH bones (degrees),
// the DOFs most often outside the limits, and what the limits cost (step 8).
//
// Zero-length links (the CMU conversion's Hips -> LowerBack, Spine1 -> Neck,
// LeftHand -> LeftFingerBase) are never used as bone ends: the first
// descendant away from the joint is. The CMU hands follow LeftFingerBase (at
// the wrist, its rotation includes LeftHand's and orients the hand bone).
//
// Naming: the CMU conversion (Hips, LHipJoint, LeftUpLeg, LeftLeg, LeftFoot,
// LowerBack, Spine, Spine1, Neck, Neck1, Head, LeftShoulder, LeftArm,
// LeftForeArm, LeftHand, ...; also Mixamo-like Spine/Spine1/Spine2), the
// common Hips/Chest/LeftCollar/LeftShoulder/LeftElbow/LeftWrist/LeftHip/
// LeftKnee/LeftAnkle naming, or a user mapping file. Joint names are matched
// after stripping a namespace prefix ("mixamorig:LeftArm" -> "LeftArm").
//
// Mapping file format (one statement per line, '#' comments):
//   conetrack-bvh-map 1
//   map <model part> <bvh joint> [<bvh bone-end joint> | end]
//   roll <model part> <bvh joint>        (optional, after the part's map: step 6)
//   swing <model part>                   (optional, after the part's map: step 7)
//   scale <metres per BVH unit>          (optional)
//   up y|z                               (optional, BVH up axis; default y)
// Parts not mapped keep zero joint angles. Errors name the file and line.
//
// Units: metres, radians (model); file units and degrees (BVH).
// Thread-safety: pure functions.
#pragma once

#include <string>
#include <vector>

#include "calib/camera.h"
#include "tracker/body_model.h"
#include "tracker/bvh.h"
#include "tracker/motion.h"

namespace conetrack::tracker {

struct RetargetMapEntry {
  std::string part;       // model part name
  std::string joint;      // BVH joint (alternatives separated by '|', first present wins)
  std::string end_joint;  // BVH bone end ('|' alternatives), "end" for the End Site, "" = first child
  int line = 0;           // line in the mapping file (0 for built-in tables)
  // Method step 6: a BVH joint below `joint` ('|' alternatives, first present wins; "" none) whose roll about the
  // part's bone the part takes. Not found in the BVH: ignored for built-in tables, an error for mapping files.
  std::string roll_joint;
  // Method step 7: the part takes only the swing of its transferred rotation (its BVH joint has no roll DOF).
  bool swing_only = false;
};

struct RetargetMapping {
  std::string source;     // "cmu", "common" or the mapping file name
  std::vector<RetargetMapEntry> entries;
  double scale_m_per_unit = 0;  // 0: not given
  char up_axis = 'y';
};

// The built-in tables.
RetargetMapping CmuMapping();
RetargetMapping CommonMapping();
// Parses a user mapping file's text (`source` names it in errors); throws BvhError.
RetargetMapping ParseRetargetMapping(const std::string& text, const std::string& source);
RetargetMapping LoadRetargetMapping(const std::string& path);

struct RetargetOptions {
  double scale_m_per_unit = 0;     // 0: mapping's scale, else auto-detect from the rest height
  bool scale_model_to_subject = true;
  int skip_frames = -1;            // -1: auto (drop frame 0 when it is an added T-pose, as in the CMU clips)
  double target_fps = 30;          // 0: keep the BVH rate
  bool recentre = true;            // centre the horizontal range of the root on the origin
  bool clamp_to_limits = true;
  // Method step 8: with clamp_to_limits, a joint fit whose free solution leaves the limits is solved again inside
  // them (bounded least squares on the same residual, from the clamped solution and from the previous BVH frame's
  // angles, the lower cost kept), with a weak pull bounded_fit_continuity * (angle - previous frame's angle) per
  // DOF (rad) that settles directions the residual leaves flat. The bounded solution is kept when the largest
  // angle between a part's world orientation and the free solution's is at least bounded_fit_min_gain_deg smaller
  // than with the clamped angles. false: each angle clamped on its own (the truth of sessions 1-15).
  bool bounded_fit = true;
  double bounded_fit_continuity = 0.01;
  double bounded_fit_min_gain_deg = 5;
  bool roll_free_round_parts = true;  // method step 5; false: the BVH's roll too (exact model round trips)
  bool roll_joints = true;         // method step 6; false: the mapping's roll joints are ignored (the truth of sessions
                                   // 1-8: the CMU wrist roll in the hand twist)
  bool swing_only_parts = true;    // method step 7; false: the mapping's swing-only parts take the BVH's roll too
                                   // (the truth of sessions 1-8: the CMU feet rolled by the legs' rest splay)
  int max_frames = 0;              // 0: all (counted after resampling)
  double capture_volume_m = 3.0;   // warn when the horizontal range exceeds this
};

struct RetargetReport {
  std::string naming;              // "cmu", "common" or the mapping file
  std::vector<std::pair<std::string, std::string>> mapping;  // (part, joint) actually used
  double scale_m_per_unit = 0;
  bool scale_auto_detected = false;
  double subject_height_m = 0;     // rest-pose height of the BVH subject
  int skipped_frames = 0;
  int bvh_frames_used = 0;
  double bvh_fps = 0;
  Eigen::Vector2d recentre_offset_m = Eigen::Vector2d::Zero();
  Eigen::Vector2d horizontal_range_m = Eigen::Vector2d::Zero();  // extent of the root in x and y
  // Residuals over the BVH frames used (before resampling).
  double mean_joint_residual_mm = 0, max_joint_residual_mm = 0;
  double mean_bone_direction_error_deg = 0, max_bone_direction_error_deg = 0;
  // Mean bone-direction error per mapped part (degrees), in mapping order.
  std::vector<std::pair<std::string, double>> bone_direction_error_deg_per_part;
  int clamped_angles = 0;          // joint-angle values the free fit put outside the limits
  std::vector<std::pair<std::string, int>> outside_limits_per_dof;  // DOF name, values outside; most first
  // Method step 8 (RetargetOptions::bounded_fit): the joint fits (a part, or a hinge pair) whose free solution left
  // the limits, those of them re-solved inside the limits, and the orientation the limits cost (the largest angle
  // between a part's world rotation and the free solution's; mean over those fits, and the largest; degrees).
  int fits_outside_limits = 0;
  int bounded_fits = 0;
  double mean_limit_residual_deg = 0, max_limit_residual_deg = 0;
  std::vector<std::string> warnings;
  std::string Summary() const;     // a few human-readable lines
};

struct RetargetResult {
  BodyModel model;                 // the model the motion is for (scaled if asked)
  Motion motion;
  RetargetReport report;
};

// Retargets a parsed BVH to `model`. `mapping` null: CMU or common naming,
// auto-detected from the joint names (throws BvhError when neither fits).
RetargetResult RetargetBvh(const Bvh& bvh, const BodyModel& model, const RetargetOptions& options = {},
                           const RetargetMapping* mapping = nullptr);

// Writes a motion of the model as BVH text (Y up): one BVH joint per part at
// the part's joint, rest pose = the model's zero pose, End Sites at the far
// ends of the terminal cones. Used for round-trip tests and to export tracked
// motions to animation software.
struct BvhExportOptions {
  double units_per_m = 100;              // centimetres
  std::string rotation_order = "ZXY";    // any permutation of "XYZ" (channel order = composition order)
  bool common_naming = true;             // Hips/Chest/LeftShoulder/...; false: the model's part names
  std::string name_prefix;               // e.g. "mixamorig:" (tests of the prefix handling)
  bool position_channels_on_all_joints = false;
  bool position_channels_add_to_offset = false;  // with the above: write deltas instead of full positions
  bool crlf = false;
};
std::string MotionToBvh(const BodyModel& model, const Motion& motion, const BvhExportOptions& options = {});

// Per-camera visibility of a motion: one warning per camera and part that
// leaves the image (with the first frame and the number of frames), empty
// when the whole body stays inside every view.
std::vector<std::string> CheckMotionInViews(const BodyModel& model, const Motion& motion, const calib::Rig& rig);

}  // namespace conetrack::tracker
