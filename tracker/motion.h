// Motion: a sampled trajectory of body-model poses (the ground truth of the
// synthetic rig), the built-in procedural motion of the demo, and resampling.
//
// Purpose: everything that synthesises or evaluates a sequence works on a
// Motion: poses of one BodyModel at a constant frame rate. Motions come from
// BuiltinMotion() (needs nothing outside the repository) or from a BVH file
// retargeted to the model (tracker/retarget.h).
//
// Units: seconds, frames per second, radians and metres inside the poses.
// Frames: the model's world frame (z up, metres, origin on the floor).
// Thread-safety: plain values and pure functions.
#pragma once

#include <string>
#include <vector>

#include "tracker/body_model.h"
#include "tracker/kinematics.h"

namespace conetrack::tracker {

struct Motion {
  std::string name;
  double fps = 30.0;
  std::vector<Pose> poses;

  int num_frames() const { return static_cast<int>(poses.size()); }
  double duration_s() const { return poses.empty() ? 0.0 : (poses.size() - 1) / fps; }
};

// The demo's default motion, written directly in the model's parameters:
// standing still, raising the arms sideways then overhead, leaning forward
// with the arms reaching out, a squat, a turn of the whole body (90 degrees
// and back) with the head looking around, and walking in place with swinging
// arms. Phases blend smoothly (C1, zero velocity at key poses; peak joint
// speeds up to ~250 deg/s, at the knees while marching); all joint angles stay inside the model's limits.
// The root is placed so that the feet stay on the floor (the lower ankle at
// its zero-pose height) and the two ankles stay centred on their zero-pose
// midpoint. The cycle lasts BuiltinMotionCycleSeconds() and repeats when more
// frames are asked for. DOFs are found by name ("l_upperarm.abd", ...); a
// model lacking some of them just does not move them.
Motion BuiltinMotion(const BodyModel& model, double fps, int frames);
double BuiltinMotionCycleSeconds();

// The pose of a motion at time t (seconds from its first frame): joint angles
// and root translation linearly interpolated, the root rotation by slerp.
// Clamped to the first/last pose outside the motion's time range.
Pose InterpolatePose(const Motion& motion, double t_s);

// Resamples a motion to another frame rate (e.g. 120 fps BVH -> 30 fps rig),
// covering the same duration: frame i of the result is InterpolatePose(i / fps).
Motion ResampleMotion(const Motion& motion, double fps);

}  // namespace conetrack::tracker
