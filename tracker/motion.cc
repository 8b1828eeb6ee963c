#include "tracker/motion.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <map>
#include <utility>

namespace conetrack::tracker {
namespace {

constexpr double kDeg = M_PI / 180.0;

// A key pose of the built-in motion: DOF name -> degrees, plus root yaw and
// pitch (degrees, about world z and the subject's x axis).
struct Key {
  double t_s;
  double yaw_deg = 0, pitch_deg = 0;
  std::map<std::string, double> deg;
};

std::vector<Key> BuiltinKeys() {
  // Arms hang slightly bent at rest.
  const std::map<std::string, double> rest = {{"l_forearm.flex", 12}, {"r_forearm.flex", 12}};
  auto with = [&](std::map<std::string, double> m) {
    for (const auto& [k, v] : rest) m.emplace(k, v);
    return m;
  };
  std::vector<Key> keys;
  keys.push_back({0.0, 0, 0, with({})});
  keys.push_back({0.8, 0, 0, with({})});
  // Raise the arms sideways, then overhead.
  keys.push_back({2.0, 0, 0, with({{"l_upperarm.abd", 85}, {"r_upperarm.abd", -85}, {"l_forearm.flex", 15},
                                   {"r_forearm.flex", 15}, {"l_clavicle.elevate", 8}, {"r_clavicle.elevate", -8}})});
  keys.push_back({3.0, 0, 0, with({{"l_upperarm.abd", 155}, {"r_upperarm.abd", -155}, {"l_clavicle.elevate", 20},
                                   {"r_clavicle.elevate", -20}, {"head.flex", 15}, {"l_hand.flex", 20},
                                   {"r_hand.flex", 20}})});
  // Arms forward.
  keys.push_back({4.2, 0, 0, with({{"l_upperarm.flex", 90}, {"r_upperarm.flex", 90}, {"l_upperarm.abd", 10},
                                   {"r_upperarm.abd", -10}, {"l_forearm.flex", 35}, {"r_forearm.flex", 35},
                                   {"l_forearm.twist", 40}, {"r_forearm.twist", -40}})});
  // Lean forward, reaching out: pelvis tilt + spine flexion, legs stay vertical.
  keys.push_back({5.4, 0, -15, with({{"l_thigh.flex", 15}, {"r_thigh.flex", 15}, {"abdomen.flex", -28},
                                     {"thorax.flex", -18}, {"neck.flex", 15}, {"l_upperarm.flex", 75},
                                     {"r_upperarm.flex", 75}, {"l_forearm.flex", 10}, {"r_forearm.flex", 10}})});
  keys.push_back({6.4, 0, 0, with({{"l_forearm.flex", 20}, {"r_forearm.flex", 20}})});
  // Squat: thighs ~80 deg from vertical, shins leaning forward, feet flat.
  const std::map<std::string, double> squat = {
      {"l_thigh.flex", 105}, {"r_thigh.flex", 105}, {"l_shin.flex", -105}, {"r_shin.flex", -105},
      {"l_foot.flex", 25},   {"r_foot.flex", 25},   {"l_thigh.abd", 10},   {"r_thigh.abd", -10},
      {"abdomen.flex", -12}, {"neck.flex", 10},     {"l_upperarm.flex", 80}, {"r_upperarm.flex", 80},
      {"l_forearm.flex", 15}, {"r_forearm.flex", 15}};
  keys.push_back({7.6, 0, -25, squat});
  keys.push_back({8.3, 0, -25, squat});
  keys.push_back({9.6, 0, 0, with({})});
  // Turn by 90 degrees and back, the head looking around, one arm moving.
  keys.push_back({11.6, 90, 0, with({{"thorax.twist", 15}, {"neck.twist", 30}, {"head.twist", 20},
                                     {"head.side", 10}, {"l_upperarm.abd", 35}, {"r_upperarm.abd", -30},
                                     {"l_forearm.flex", 70}, {"r_forearm.flex", 30}})});
  keys.push_back({13.6, 0, 0, with({{"thorax.twist", -15}, {"neck.twist", -35}, {"head.twist", -15},
                                    {"abdomen.side", 8}, {"r_upperarm.abd", -40}, {"r_forearm.flex", 60}})});
  keys.push_back({14.4, 0, 0, with({})});
  // Walking in place follows (an overlay, see below) from 14.4 s to 20.4 s.
  keys.push_back({20.4, 0, 0, with({})});
  keys.push_back({21.0, 0, 0, with({})});
  return keys;
}

constexpr double kWalkStart = 14.4, kWalkEnd = 20.4, kWalkRamp = 0.6, kWalkPeriod = 1.6;

double Smooth(double u) { return 0.5 - 0.5 * std::cos(M_PI * std::clamp(u, 0.0, 1.0)); }

}  // namespace

double BuiltinMotionCycleSeconds() { return 21.0; }

Motion BuiltinMotion(const BodyModel& model, double fps, int frames) {
  assert(fps > 0 && frames >= 0);
  const std::vector<Key> keys = BuiltinKeys();
  const double cycle = BuiltinMotionCycleSeconds();
  Motion motion;
  motion.name = "builtin";
  motion.fps = fps;
  motion.poses.reserve(frames);

  const int l_foot = model.PartIndex("l_foot"), r_foot = model.PartIndex("r_foot");
  const Eigen::Vector3d root_zero = model.parts()[model.root()].joint_in_world_zero;
  Eigen::Vector3d anchor_zero(0, 0, 0);
  double ankle_zero_z = 0;
  if (l_foot >= 0 && r_foot >= 0) {
    anchor_zero = 0.5 * (model.parts()[l_foot].joint_in_world_zero + model.parts()[r_foot].joint_in_world_zero);
    ankle_zero_z = std::min(model.parts()[l_foot].joint_in_world_zero.z(), model.parts()[r_foot].joint_in_world_zero.z());
  }
  KinematicsData fk(model);

  auto set = [&](Pose* p, const std::string& name, double deg) {
    const int d = model.DofIndex(name);
    if (d >= 0) p->joint_angles_rad[d] += deg * kDeg;
  };

  for (int f = 0; f < frames; ++f) {
    const double t = std::fmod(f / fps, cycle);
    size_t k = 0;
    while (k + 2 < keys.size() && keys[k + 1].t_s <= t) ++k;
    const Key& a = keys[k];
    const Key& b = keys[k + 1];
    const double s = Smooth((t - a.t_s) / (b.t_s - a.t_s));

    Pose pose = Pose::Zero(model);
    std::map<std::string, double> deg;
    for (const auto& [n, v] : a.deg) deg[n] += (1 - s) * v;
    for (const auto& [n, v] : b.deg) deg[n] += s * v;
    double yaw = (1 - s) * a.yaw_deg + s * b.yaw_deg;
    const double pitch = (1 - s) * a.pitch_deg + s * b.pitch_deg;

    // Small continuous motions of the head and hands throughout.
    deg["head.twist"] += 12 * std::sin(2 * M_PI * 0.23 * t);
    deg["l_hand.flex"] += 15 * std::sin(2 * M_PI * 0.4 * t);
    deg["r_hand.flex"] += 15 * std::sin(2 * M_PI * 0.37 * t + 1.0);
    deg["l_hand.dev"] += 10 * std::sin(2 * M_PI * 0.3 * t);
    deg["r_hand.dev"] += 10 * std::sin(2 * M_PI * 0.33 * t + 0.5);

    // Walking in place (marching): alternate knee lifts, opposite arm swing.
    if (t > kWalkStart && t < kWalkEnd) {
      const double env = Smooth((t - kWalkStart) / kWalkRamp) * Smooth((kWalkEnd - t) / kWalkRamp);
      const double ph = 2 * M_PI * (t - kWalkStart) / kWalkPeriod;
      const double sl = std::sin(ph);
      const double hl = sl > 0 ? sl * sl : 0.0;   // left knee lift
      const double hr = sl < 0 ? sl * sl : 0.0;   // right knee lift
      deg["l_thigh.flex"] += env * 45 * hl;
      deg["l_shin.flex"] += env * -65 * hl;
      deg["l_foot.flex"] += env * 15 * hl;
      deg["r_thigh.flex"] += env * 45 * hr;
      deg["r_shin.flex"] += env * -65 * hr;
      deg["r_foot.flex"] += env * 15 * hr;
      deg["l_upperarm.flex"] += env * -25 * sl;
      deg["r_upperarm.flex"] += env * 25 * sl;
      deg["l_forearm.flex"] += env * (15 + 10 * sl);
      deg["r_forearm.flex"] += env * (15 - 10 * sl);
      deg["thorax.twist"] += env * 6 * sl;
      deg["abdomen.side"] += env * 3 * sl;
      yaw += env * 8 * std::sin(2 * M_PI * (t - kWalkStart) / (3 * kWalkPeriod));
    }
    for (const auto& [n, v] : deg) set(&pose, n, v);
    pose.root_rotation = (Eigen::AngleAxisd(yaw * kDeg, Eigen::Vector3d::UnitZ()) *
                          Eigen::AngleAxisd(pitch * kDeg, Eigen::Vector3d::UnitX()))
                             .toRotationMatrix();

    // Feet on the floor: lift/lower the root so that the lower ankle is at its
    // zero-pose height, and shift it so that the ankles (weighted towards the
    // lower, i.e. stance, foot) stay at their zero-pose midpoint.
    pose.root_translation_m = root_zero;
    if (l_foot >= 0 && r_foot >= 0) {
      ForwardKinematics(model, pose, &fk);
      const Eigen::Vector3d al = fk.world_from_part[l_foot].translation();
      const Eigen::Vector3d ar = fk.world_from_part[r_foot].translation();
      const double zmin = std::min(al.z(), ar.z());
      const double wl = std::exp(-(al.z() - zmin) / 0.02), wr = std::exp(-(ar.z() - zmin) / 0.02);
      const Eigen::Vector3d anchor = (wl * al + wr * ar) / (wl + wr);
      pose.root_translation_m.x() += anchor_zero.x() - anchor.x();
      pose.root_translation_m.y() += anchor_zero.y() - anchor.y();
      pose.root_translation_m.z() += ankle_zero_z - zmin;
    }
    motion.poses.push_back(std::move(pose));
  }
  return motion;
}

Pose InterpolatePose(const Motion& motion, double t_s) {
  assert(!motion.poses.empty());
  const double x = t_s * motion.fps;
  const int n = motion.num_frames();
  if (x <= 0) return motion.poses.front();
  if (x >= n - 1) return motion.poses.back();
  const int i = static_cast<int>(std::floor(x));
  const double u = x - i;
  const Pose& a = motion.poses[i];
  const Pose& b = motion.poses[i + 1];
  Pose p;
  p.root_rotation = Eigen::Quaterniond(a.root_rotation).slerp(u, Eigen::Quaterniond(b.root_rotation)).toRotationMatrix();
  p.root_translation_m = (1 - u) * a.root_translation_m + u * b.root_translation_m;
  p.joint_angles_rad = (1 - u) * a.joint_angles_rad + u * b.joint_angles_rad;
  return p;
}

Motion ResampleMotion(const Motion& motion, double fps) {
  assert(fps > 0);
  Motion out;
  out.name = motion.name;
  out.fps = fps;
  if (motion.poses.empty()) return out;
  const int n = static_cast<int>(std::floor(motion.duration_s() * fps + 1e-6)) + 1;
  out.poses.reserve(n);
  for (int i = 0; i < n; ++i) out.poses.push_back(InterpolatePose(motion, i / fps));
  return out;
}

}  // namespace conetrack::tracker
