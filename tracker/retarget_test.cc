#include "tracker/retarget.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>

#include "calib/synthetic_rig.h"
#include "tracker/render.h"

namespace conetrack::tracker {
namespace {

Motion TestMotion(const BodyModel& m) {
  // Every 4th frame of the built-in motion over its whole cycle: all phases.
  const Motion full = BuiltinMotion(m, 30, static_cast<int>(BuiltinMotionCycleSeconds() * 30));
  Motion out;
  out.fps = 7.5;
  for (int i = 0; i < full.num_frames(); i += 4) out.poses.push_back(full.poses[i]);
  return out;
}

// The BVH of `truth` with the model's own part names prefixed "Bob_" (not a built-in naming), and the mapping
// file text (header and one `map` line per part) that retargets it back.
Bvh BobBvh(const BodyModel& m, const Motion& truth, const std::string& name, std::string* mapping_text) {
  BvhExportOptions eo;
  eo.common_naming = false;
  eo.name_prefix = "Bob_";
  *mapping_text = "conetrack-bvh-map 1\n";
  for (const auto& p : m.parts()) {
    std::string end;
    if (p.name == "pelvis") end = " Bob_abdomen";
    if (p.name == "thorax") end = " Bob_neck";
    *mapping_text += "map " + p.name + " Bob_" + p.name + end + "\n";
  }
  return ParseBvh(MotionToBvh(m, truth, eo), name);
}

// Retarget options for exact comparisons with the exported motion (no re-centring, resampling or step 5).
RetargetOptions ExactOptions() {
  RetargetOptions ro;
  ro.recentre = false;
  ro.skip_frames = 0;
  ro.target_fps = 0;
  ro.roll_free_round_parts = false;
  return ro;
}

void ExpectRoundTrip(const BodyModel& m, const Motion& truth, const RetargetResult& r, double tol_mm) {
  ASSERT_EQ(r.motion.num_frames(), truth.num_frames());
  KinematicsData a(m), b(r.model);
  double max_mm = 0, max_angle = 0;
  for (int f = 0; f < truth.num_frames(); ++f) {
    ForwardKinematics(m, truth.poses[f], &a);
    ForwardKinematics(r.model, r.motion.poses[f], &b);
    for (int p = 0; p < m.num_parts(); ++p)
      max_mm = std::max(max_mm, 1000 * (a.world_from_part[p].translation() - b.world_from_part[p].translation()).norm());
    max_angle = std::max(max_angle, (truth.poses[f].joint_angles_rad - r.motion.poses[f].joint_angles_rad).cwiseAbs().maxCoeff());
  }
  EXPECT_LT(max_mm, tol_mm);
  EXPECT_LT(max_angle, 1e-6);
  EXPECT_LT(r.report.mean_bone_direction_error_deg, 1e-4);
  EXPECT_LT(r.report.max_joint_residual_mm, tol_mm);
  EXPECT_EQ(r.report.clamped_angles, 0);
}

TEST(RetargetTest, RoundTripThroughBvhWithCommonNaming) {
  const BodyModel m = BodyModel::DefaultAdult();
  const Motion truth = TestMotion(m);
  for (const char* order : {"ZXY", "XYZ", "YZX", "ZYX"}) {
    for (const bool pos_all : {false, true}) {
      BvhExportOptions eo;
      eo.rotation_order = order;
      eo.position_channels_on_all_joints = pos_all;
      eo.crlf = pos_all;
      const Bvh bvh = ParseBvh(MotionToBvh(m, truth, eo), std::string("roundtrip_") + order + ".bvh");
      RetargetOptions ro;
      ro.recentre = false;
      ro.skip_frames = 0;
      ro.target_fps = 0;
      ro.roll_free_round_parts = false;  // the exact angles back (the clavicle roll too)
      const RetargetResult r = RetargetBvh(bvh, m, ro);
      EXPECT_EQ(r.report.naming, "common");
      EXPECT_EQ(r.report.mapping.size(), 19u);
      EXPECT_TRUE(r.report.scale_auto_detected);
      EXPECT_DOUBLE_EQ(r.report.scale_m_per_unit, 0.01);  // centimetres detected
      EXPECT_NEAR(r.report.subject_height_m, m.height_m(), 1e-9);
      ExpectRoundTrip(m, truth, r, 0.01);
    }
  }
  // Translation channels written as deltas need the other convention.
  BvhExportOptions eo;
  eo.position_channels_on_all_joints = true;
  eo.position_channels_add_to_offset = true;
  BvhOptions bo;
  bo.position_channels_add_to_offset = true;
  RetargetOptions ro;
  ro.recentre = false;
  ro.skip_frames = 0;
  ro.target_fps = 0;
  ro.roll_free_round_parts = false;
  ExpectRoundTrip(m, truth, RetargetBvh(ParseBvh(MotionToBvh(m, truth, eo), "delta.bvh", bo), m, ro), 0.01);
}

TEST(RetargetTest, RoundTripWithAUserMappingAndPrefixedNames) {
  const BodyModel m = BodyModel::DefaultAdult();
  const Motion truth = TestMotion(m);
  BvhExportOptions eo;
  eo.common_naming = false;
  eo.name_prefix = "Bob_";
  eo.units_per_m = 1000;  // millimetres
  const Bvh bvh = ParseBvh(MotionToBvh(m, truth, eo), "bob.bvh");
  // The pelvis and thorax have several children: give their bone ends.
  std::string fixed;
  for (const auto& p : m.parts()) {
    std::string end;
    if (p.name == "pelvis") end = " Bob_abdomen";
    if (p.name == "thorax") end = " Bob_neck";
    fixed += "map " + p.name + " Bob_" + p.name + end + "\n";
  }
  const RetargetMapping mapping = ParseRetargetMapping("conetrack-bvh-map 1\nscale 0.001\n" + fixed, "bob.map");
  RetargetOptions ro;
  ro.recentre = false;
  ro.skip_frames = 0;
  ro.target_fps = 0;
  ro.roll_free_round_parts = false;
  const RetargetResult r = RetargetBvh(bvh, m, ro, &mapping);
  EXPECT_EQ(r.report.naming, "bob.map");
  EXPECT_FALSE(r.report.scale_auto_detected);
  ExpectRoundTrip(m, truth, r, 0.01);

  // The automatic naming detection refuses this skeleton with a useful message.
  try {
    RetargetBvh(bvh, m, ro);
    FAIL();
  } catch (const BvhError& e) {
    EXPECT_NE(std::string(e.what()).find("mapping file"), std::string::npos) << e.what();
  }
  // Mapping errors name the mapping file and line.
  auto expect_map_error = [&](const std::string& text, const std::string& where, const std::string& what) {
    try {
      const RetargetMapping bad = ParseRetargetMapping(text, "bad.map");
      RetargetBvh(bvh, m, ro, &bad);
      FAIL() << what;
    } catch (const BvhError& e) {
      EXPECT_EQ(std::string(e.what()).rfind(where, 0), 0u) << e.what();
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  expect_map_error("conetrack-bvh-map 2\n", "bad.map:1: ", "header");
  expect_map_error("conetrack-bvh-map 1\n\nmap pelvis\n", "bad.map:3: ", "expected 'map");
  expect_map_error("conetrack-bvh-map 1\nmap torso Bob_pelvis\n", "bad.map:2: ", "unknown model part 'torso'");
  expect_map_error("conetrack-bvh-map 1\nmap pelvis Bob_pelvis\nmap head Bob_skull\n", "bad.map:3: ",
                   "no joint 'Bob_skull'");
  expect_map_error("conetrack-bvh-map 1\nmap pelvis Bob_pelvis Bob_head_x\n", "bad.map:2: ", "no bone end");
  expect_map_error("conetrack-bvh-map 1\nscale -1\n", "bad.map:2: ", "scale");
  expect_map_error("conetrack-bvh-map 1\nmove pelvis Bob_pelvis\n", "bad.map:2: ", "unknown statement");
}

// Roll-free round parts (RetargetOptions::roll_free_round_parts, the default): a clavicle roll in the BVH (the
// built-in motion with r/l_clavicle.twist set to +-12 deg) comes back as a clavicle with (almost) no twist, while
// every joint centre and every other part's world orientation is the BVH's, the clavicle's orientation differs
// only about its bone, and the rendered silhouettes are the same: the roll is invisible, so the truth does not
// carry it. Only the clavicles qualify in the default model (round, coaxial with the bone, ball-joint children).
TEST(RetargetTest, RoundPartsRollIsLeftToTheirChildren) {
  const BodyModel m = BodyModel::DefaultAdult();
  Motion truth = TestMotion(m);
  const int rc = m.PartIndex("r_clavicle"), lc = m.PartIndex("l_clavicle");
  const int rt = m.DofIndex("r_clavicle.twist"), lt = m.DofIndex("l_clavicle.twist");
  for (Pose& p : truth.poses) {
    p.joint_angles_rad[rt] = 12 * M_PI / 180;
    p.joint_angles_rad[lt] = -12 * M_PI / 180;
  }
  const Bvh bvh = ParseBvh(MotionToBvh(m, truth, {}), "roll.bvh");
  RetargetOptions ro;
  ro.recentre = false;
  ro.skip_frames = 0;
  ro.target_fps = 0;
  const RetargetResult r = RetargetBvh(bvh, m, ro);
  ASSERT_EQ(r.motion.num_frames(), truth.num_frames());
  const calib::Rig rig = calib::MakeRingRig();
  KinematicsData a(m), b(r.model);
  double max_mm = 0, max_other_rad = 0, max_off_bone = 0, max_twist_deg = 0, max_changed = 0;
  for (int f = 0; f < truth.num_frames(); ++f) {
    ForwardKinematics(m, truth.poses[f], &a);
    ForwardKinematics(r.model, r.motion.poses[f], &b);
    for (int p = 0; p < m.num_parts(); ++p) {
      max_mm = std::max(max_mm, 1000 * (a.world_from_part[p].translation() - b.world_from_part[p].translation()).norm());
      const Eigen::Matrix3d d = b.world_from_part[p].linear().transpose() * a.world_from_part[p].linear();
      if (p == rc || p == lc) {
        // A rotation about the bone: the bone direction (part frame) is fixed by it.
        const Eigen::Vector3d bone = (m.parts()[p == rc ? m.PartIndex("r_upperarm") : m.PartIndex("l_upperarm")]
                                          .joint_in_world_zero - m.parts()[p].joint_in_world_zero).normalized();
        max_off_bone = std::max(max_off_bone, (d * bone - bone).norm());
      } else {
        max_other_rad = std::max(max_other_rad, RotationVector(d).norm());
      }
    }
    max_twist_deg = std::max({max_twist_deg, std::abs(r.motion.poses[f].joint_angles_rad[rt]) * 180 / M_PI,
                              std::abs(r.motion.poses[f].joint_angles_rad[lt]) * 180 / M_PI});
    if (f % 8 == 0) {
      for (const calib::Camera& cam : rig.cameras) {
        cv::Mat ma, mb;
        RenderSilhouette(m, a, cam, &ma);
        RenderSilhouette(r.model, b, cam, &mb);
        const double changed = cv::countNonZero(ma != mb) / std::max(1.0, double(cv::countNonZero(ma)));
        max_changed = std::max(max_changed, changed);
      }
    }
  }
  std::printf("roll-free clavicles: joint centres within %.4f mm, other parts within %.1e rad, clavicle axis moved "
              "%.1e, clavicle twist at most %.2f deg (BVH: 12), silhouettes changed by at most %.5f of the area\n",
              max_mm, max_other_rad, max_off_bone, max_twist_deg, max_changed);
  EXPECT_LT(max_mm, 0.01);
  EXPECT_LT(max_other_rad, 1e-6);
  EXPECT_LT(max_off_bone, 1e-6);
  EXPECT_LT(max_twist_deg, 3.0);  // what is left: the ZXY decomposition of a pure swing (second order)
  EXPECT_LT(max_changed, 2e-3);
  EXPECT_EQ(r.report.clamped_angles, 0);
  // Off: the BVH's roll comes back.
  ro.roll_free_round_parts = false;
  const RetargetResult exact = RetargetBvh(bvh, m, ro);
  EXPECT_NEAR(exact.motion.poses[0].joint_angles_rad[rt], 12 * M_PI / 180, 1e-6);
}

// Roll joints (method step 6): a mapping's `roll l_forearm <wrist joint>` moves a wrist roll (here the hand twist
// of the exported BVH, +-20 deg, hand flexion and deviation 0) into the forearm twist: every joint centre and the
// hands' world orientations stay the BVH's, the forearm turns about its bone only, and the hand twist is (almost)
// gone. Mapping errors name file and line.
TEST(RetargetTest, RollJointsMoveTheWristRollIntoTheForearm) {
  const BodyModel m = BodyModel::DefaultAdult();
  Motion truth = TestMotion(m);
  const int lh = m.PartIndex("l_hand"), rh = m.PartIndex("r_hand");
  const int lf = m.PartIndex("l_forearm"), rf = m.PartIndex("r_forearm");
  for (Pose& p : truth.poses) {
    for (int part : {lh, rh})
      for (int d : m.parts()[part].dofs) p.joint_angles_rad[d] = 0;
    p.joint_angles_rad[m.DofIndex("l_hand.twist")] = 20 * M_PI / 180;
    p.joint_angles_rad[m.DofIndex("r_hand.twist")] = -20 * M_PI / 180;
  }
  std::string text;
  const Bvh bvh = BobBvh(m, truth, "wrist.bvh", &text);
  text += "roll l_forearm Bob_l_hand\nroll r_forearm Bob_r_hand\n";
  const RetargetMapping mapping = ParseRetargetMapping(text, "wrist.map");
  RetargetOptions ro = ExactOptions();
  const RetargetResult r = RetargetBvh(bvh, m, ro, &mapping);
  ASSERT_EQ(r.motion.num_frames(), truth.num_frames());
  KinematicsData a(m), b(r.model);
  double max_mm = 0, max_hand_rad = 0, max_off_bone = 0, max_hand_twist_deg = 0, min_forearm_change_deg = 1e9;
  for (int f = 0; f < truth.num_frames(); ++f) {
    ForwardKinematics(m, truth.poses[f], &a);
    ForwardKinematics(r.model, r.motion.poses[f], &b);
    for (int p = 0; p < m.num_parts(); ++p)
      max_mm = std::max(max_mm, 1000 * (a.world_from_part[p].translation() - b.world_from_part[p].translation()).norm());
    for (int p : {lh, rh}) {
      const Eigen::Matrix3d d = b.world_from_part[p].linear().transpose() * a.world_from_part[p].linear();
      max_hand_rad = std::max(max_hand_rad, RotationVector(d).norm());
      max_hand_twist_deg = std::max(max_hand_twist_deg,
                                    std::abs(r.motion.poses[f].joint_angles_rad[m.parts()[p].dofs[1]]) * 180 / M_PI);
    }
    for (int p : {lf, rf}) {
      const Eigen::Matrix3d d = b.world_from_part[p].linear().transpose() * a.world_from_part[p].linear();
      const Eigen::Vector3d bone = (m.parts()[p == lf ? lh : rh].joint_in_world_zero - m.parts()[p].joint_in_world_zero)
                                       .normalized();
      max_off_bone = std::max(max_off_bone, (d * bone - bone).norm());
      min_forearm_change_deg = std::min(min_forearm_change_deg, RotationVector(d).norm() * 180 / M_PI);
    }
  }
  std::printf("roll joints: joint centres within %.4f mm, hands within %.1e rad, forearm axis moved %.1e, forearms "
              "turned by at least %.2f deg, hand twist at most %.2f deg (BVH: 20)\n",
              max_mm, max_hand_rad, max_off_bone, min_forearm_change_deg, max_hand_twist_deg);
  // The model's forearm twist turns about the forearm's z axis, 6.8 deg off its bone (0.03, 0, -0.25): the elbow's
  // two DOFs reach a roll about the bone only to ~1e-3 rad (measured 1.2e-3, 0.32 mm at the wrist); the hand's three
  // DOFs take the rest exactly.
  EXPECT_LT(max_mm, 0.5);
  EXPECT_LT(max_hand_rad, 1e-6);
  EXPECT_LT(max_off_bone, 2e-3);
  EXPECT_GT(min_forearm_change_deg, 18.0);
  EXPECT_LT(max_hand_twist_deg, 2.0);
  // Off: the hand twist comes back.
  ro.roll_joints = false;
  const RetargetResult off = RetargetBvh(bvh, m, ro, &mapping);
  EXPECT_NEAR(off.motion.poses[0].joint_angles_rad[m.DofIndex("l_hand.twist")], 20 * M_PI / 180, 1e-6);
  ro.roll_joints = true;
  auto expect_map_error = [&](const std::string& extra, const std::string& where, const std::string& what) {
    try {
      const RetargetMapping bad = ParseRetargetMapping(text + extra, "bad.map");
      RetargetBvh(bvh, m, ro, &bad);
      FAIL() << what;
    } catch (const BvhError& e) {
      EXPECT_EQ(std::string(e.what()).rfind(where, 0), 0u) << e.what();
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  const std::string line = "bad.map:" + std::to_string(m.num_parts() + 4) + ": ";
  expect_map_error("roll l_forearm\n", line, "expected 'roll");
  expect_map_error("roll torso Bob_l_hand\n", line, "before the part's 'map' line");
  // A roll joint that is not below the part's joint (reported at the part's map line).
  const RetargetMapping no_joint = ParseRetargetMapping(
      "conetrack-bvh-map 1\nmap pelvis Bob_pelvis Bob_abdomen\nroll pelvis Bob_nothing\n", "bad.map");
  try {
    RetargetBvh(bvh, m, ro, &no_joint);
    FAIL();
  } catch (const BvhError& e) {
    EXPECT_NE(std::string(e.what()).find("bad.map:2: no roll joint 'Bob_nothing'"), std::string::npos) << e.what();
  }
}

// Bounded fits (method step 8): a BVH whose right hand turns outside the model's limits (flexion 100-170 deg,
// twist up to 75, deviation up to 55, on frames of the built-in motion). Every truth angle is inside the limits
// with the step on and off; the hand's world orientation is never farther from the BVH's with the step than with
// each angle clamped on its own, and on some frames it is nearer by more than bounded_fit_min_gain_deg; the report
// counts the fits that left the limits and those re-solved. Every other part is the BVH's in both.
TEST(RetargetTest, BoundedFitsKeepTheTruthNearTheCaptureOutsideTheLimits) {
  const BodyModel m = BodyModel::DefaultAdult();
  Motion truth = TestMotion(m);
  const int rh = m.PartIndex("r_hand");
  const int flex = m.DofIndex("r_hand.flex"), twist = m.DofIndex("r_hand.twist"), dev = m.DofIndex("r_hand.dev");
  const double kDegRad = M_PI / 180;
  const int n = truth.num_frames();
  for (int f = 0; f < n; ++f) {
    const double u = static_cast<double>(f) / std::max(1, n - 1);
    truth.poses[f].joint_angles_rad[flex] = (100 + 70 * u) * kDegRad;
    truth.poses[f].joint_angles_rad[twist] = 75 * std::sin(7 * u) * kDegRad;
    truth.poses[f].joint_angles_rad[dev] = 55 * std::cos(5 * u) * kDegRad;
  }
  std::string text;
  const Bvh bvh = BobBvh(m, truth, "bent.bvh", &text);
  const RetargetMapping mapping = ParseRetargetMapping(text, "bent.map");
  RetargetOptions ro = ExactOptions();
  const RetargetResult bounded = RetargetBvh(bvh, m, ro, &mapping);
  ro.bounded_fit = false;
  const RetargetResult clamped = RetargetBvh(bvh, m, ro, &mapping);
  ASSERT_EQ(bounded.motion.num_frames(), n);
  ASSERT_EQ(clamped.motion.num_frames(), n);
  KinematicsData a(m), b(m), c(m);
  int nearer = 0;
  double max_worse_deg = -1e9, max_gain_deg = 0, max_other_deg = 0;
  for (int f = 0; f < n; ++f) {
    for (const RetargetResult* r : {&bounded, &clamped})
      for (int d = 0; d < m.num_joint_dofs(); ++d) {
        const double q = r->motion.poses[f].joint_angles_rad[d];
        ASSERT_GE(q, m.dofs()[d].lower_rad - 1e-12) << m.dofs()[d].name << " frame " << f;
        ASSERT_LE(q, m.dofs()[d].upper_rad + 1e-12) << m.dofs()[d].name << " frame " << f;
      }
    ForwardKinematics(m, truth.poses[f], &a);
    ForwardKinematics(m, bounded.motion.poses[f], &b);
    ForwardKinematics(m, clamped.motion.poses[f], &c);
    auto off_deg = [&](const KinematicsData& k, int p) {
      return RotationVector(a.world_from_part[p].linear().transpose() * k.world_from_part[p].linear()).norm() / kDegRad;
    };
    const double gain = off_deg(c, rh) - off_deg(b, rh);
    max_worse_deg = std::max(max_worse_deg, -gain);
    max_gain_deg = std::max(max_gain_deg, gain);
    nearer += gain > ro.bounded_fit_min_gain_deg;
    for (int p = 0; p < m.num_parts(); ++p)
      if (p != rh) max_other_deg = std::max({max_other_deg, off_deg(b, p), off_deg(c, p)});
  }
  std::printf("bounded fits: %d of %d frames nearer than the clamped truth by > %.0f deg (at most %.1f), never farther "
              "(at most %.2g deg); %d fits left the limits, %d re-solved; the limits cost %.1f deg on average\n",
              nearer, n, ro.bounded_fit_min_gain_deg, max_gain_deg, max_worse_deg, bounded.report.fits_outside_limits,
              bounded.report.bounded_fits, bounded.report.mean_limit_residual_deg);
  EXPECT_LT(max_worse_deg, 1e-6);
  EXPECT_GT(nearer, 0);
  EXPECT_LT(max_other_deg, 1e-5);
  EXPECT_EQ(bounded.report.fits_outside_limits, n);  // the flexion is outside on every frame
  EXPECT_GE(bounded.report.bounded_fits, nearer);
  EXPECT_LT(bounded.report.bounded_fits, n);
  EXPECT_GE(bounded.report.clamped_angles, n);
  EXPECT_EQ(clamped.report.bounded_fits, 0);
  EXPECT_EQ(clamped.report.fits_outside_limits, 0);
  EXPECT_EQ(bounded.report.clamped_angles, clamped.report.clamped_angles);
  ASSERT_FALSE(bounded.report.outside_limits_per_dof.empty());
  EXPECT_EQ(bounded.report.outside_limits_per_dof[0], std::make_pair(std::string("r_hand.flex"), n));
  EXPECT_NE(bounded.report.Summary().find("re-solved inside"), std::string::npos) << bounded.report.Summary();
}

// Swing-only parts (method step 7): a mapping's `swing l_foot` drops a foot roll (here a +-15 deg foot twist in the
// exported BVH): every joint centre and every other part's world orientation stay the BVH's, the foot's bone
// keeps its direction and the twist is (almost) gone. Off, the twist comes back.
TEST(RetargetTest, SwingOnlyPartsDropTheRollAboutTheirBone) {
  const BodyModel m = BodyModel::DefaultAdult();
  Motion truth = TestMotion(m);
  const int lf = m.PartIndex("l_foot"), rf = m.PartIndex("r_foot");
  for (Pose& p : truth.poses) {
    p.joint_angles_rad[m.DofIndex("l_foot.twist")] = 15 * M_PI / 180;
    p.joint_angles_rad[m.DofIndex("r_foot.twist")] = -15 * M_PI / 180;
  }
  std::string text;
  const Bvh bvh = BobBvh(m, truth, "feet.bvh", &text);
  text += "swing l_foot\nswing r_foot\n";
  const RetargetMapping mapping = ParseRetargetMapping(text, "feet.map");
  RetargetOptions ro = ExactOptions();
  const RetargetResult r = RetargetBvh(bvh, m, ro, &mapping);
  ASSERT_EQ(r.motion.num_frames(), truth.num_frames());
  KinematicsData a(m), b(r.model);
  double max_mm = 0, max_other_rad = 0, max_bone = 0, max_twist_deg = 0;
  for (int f = 0; f < truth.num_frames(); ++f) {
    ForwardKinematics(m, truth.poses[f], &a);
    ForwardKinematics(r.model, r.motion.poses[f], &b);
    for (int p = 0; p < m.num_parts(); ++p) {
      max_mm = std::max(max_mm, 1000 * (a.world_from_part[p].translation() - b.world_from_part[p].translation()).norm());
      const Eigen::Matrix3d d = b.world_from_part[p].linear().transpose() * a.world_from_part[p].linear();
      if (p != lf && p != rf) {
        max_other_rad = std::max(max_other_rad, RotationVector(d).norm());
        continue;
      }
      const Eigen::Vector3d tip = m.parts()[p].cone.part_from_cone * Eigen::Vector3d(0, 0, m.parts()[p].cone.z2);
      max_bone = std::max(max_bone, (d * tip.normalized() - tip.normalized()).norm());
      const double twist = r.motion.poses[f].joint_angles_rad[m.parts()[p].dofs[1]];
      max_twist_deg = std::max(max_twist_deg, std::abs(twist) * 180 / M_PI);
    }
  }
  std::printf("swing-only feet: joint centres within %.4f mm, other parts within %.1e rad, foot bones moved %.1e, "
              "foot twist at most %.2f deg (BVH: 15)\n", max_mm, max_other_rad, max_bone, max_twist_deg);
  EXPECT_LT(max_mm, 0.01);
  EXPECT_LT(max_other_rad, 1e-6);
  EXPECT_LT(max_bone, 1e-6);
  EXPECT_LT(max_twist_deg, 3.0);  // the x-y-z decomposition of a pure swing (second order)
  ro.swing_only_parts = false;
  EXPECT_NEAR(RetargetBvh(bvh, m, ro, &mapping).motion.poses[0].joint_angles_rad[m.DofIndex("l_foot.twist")],
              15 * M_PI / 180, 1e-6);
  try {
    ParseRetargetMapping("conetrack-bvh-map 1\nswing l_foot\n", "bad.map");
    FAIL();
  } catch (const BvhError& e) {
    EXPECT_NE(std::string(e.what()).find("bad.map:2: 'swing l_foot' before the part's 'map' line"), std::string::npos)
        << e.what();
  }
}

TEST(RetargetTest, RecentresResamplesAndWarnsWhenLeavingTheViews) {
  const BodyModel m = BodyModel::DefaultAdult();
  Motion truth = BuiltinMotion(m, 120, 241);  // 2 s at 120 fps
  // Walk 6 m along x: twice the capture volume (the 3 m volume of the ring rig
  // is entirely inside every view, so the subject must go further to leave one).
  for (int f = 0; f < truth.num_frames(); ++f) truth.poses[f].root_translation_m.x() += 10.0 + 6.0 * f / 240.0;
  const Bvh bvh = ParseBvh(MotionToBvh(m, truth), "walk.bvh");
  RetargetOptions ro;
  ro.skip_frames = 0;
  const RetargetResult r = RetargetBvh(bvh, m, ro);
  EXPECT_EQ(r.motion.num_frames(), 61);  // 2 s at 30 fps
  EXPECT_DOUBLE_EQ(r.motion.fps, 30.0);
  EXPECT_NEAR(r.report.horizontal_range_m.x(), 6.0, 0.05);
  EXPECT_NEAR(r.motion.poses.front().root_translation_m.x(), -3.0, 0.05);
  EXPECT_NEAR(r.motion.poses.back().root_translation_m.x(), 3.0, 0.05);
  bool warned = false;
  for (const auto& w : r.report.warnings) warned |= w.find("capture volume") != std::string::npos;
  EXPECT_TRUE(warned);
  // Frame 30 at 30 fps is frame 120 at 120 fps.
  EXPECT_LT((r.motion.poses[30].joint_angles_rad - truth.poses[120].joint_angles_rad).norm(), 1e-6);

  const calib::Rig rig = calib::MakeRingRig();
  EXPECT_FALSE(CheckMotionInViews(r.model, r.motion, rig).empty());
  // The built-in motion stays inside every view of the default rig.
  const Motion builtin = BuiltinMotion(m, 30, static_cast<int>(BuiltinMotionCycleSeconds() * 30));
  const auto w = CheckMotionInViews(m, builtin, rig);
  EXPECT_TRUE(w.empty()) << w[0];
}

TEST(RetargetTest, CmuClipsRetargetWithSmallResiduals) {
  const char* data = std::getenv("CONETRACK_DATA");
  if (!data || !std::filesystem::exists(std::string(data) + "/motions/07_01.bvh"))
    GTEST_SKIP() << "CONETRACK_DATA/motions not available (set CONETRACK_DATA to the shared data folder)";
  const BodyModel m = BodyModel::DefaultAdult();
  for (const char* name : {"07_01.bvh", "09_01.bvh", "16_07.bvh", "05_04.bvh", "115_06.bvh"}) {
    const Bvh bvh = LoadBvh(std::string(data) + "/motions/" + name);
    const RetargetResult r = RetargetBvh(bvh, m);
    SCOPED_TRACE(name);
    SCOPED_TRACE(r.report.Summary());
    EXPECT_EQ(r.report.naming, "cmu");
    EXPECT_EQ(r.report.mapping.size(), 19u);
    EXPECT_EQ(r.report.skipped_frames, 1);  // the added T-pose
    EXPECT_NEAR(r.report.scale_m_per_unit, 0.0254 / 0.45, 1e-12);
    EXPECT_GT(r.report.subject_height_m, 1.5);
    EXPECT_LT(r.report.subject_height_m, 2.0);
    EXPECT_EQ(r.motion.num_frames(), static_cast<int>(std::floor((bvh.num_frames() - 2) / 4.0)) + 1);
    // Bone directions follow the capture closely (measured 1.9-3.4 deg mean);
    // joint centres differ by the proportions of the CMU skeleton and the model
    // (measured 138-170 mm mean): scaled by leg length, the cgspeed skeleton's
    // shoulders sit ~1.2 m high and its head top ~1.4 m, about 0.25 m lower
    // than the model's.
    EXPECT_LT(r.report.mean_bone_direction_error_deg, 4.0);
    EXPECT_LT(r.report.mean_joint_residual_mm, 200.0);
    for (const auto& p : r.motion.poses) {
      EXPECT_TRUE(p.ToVector().allFinite());
      for (int d = 0; d < m.num_joint_dofs(); ++d) {
        EXPECT_GE(p.joint_angles_rad[d], r.model.dofs()[d].lower_rad - 1e-9);
        EXPECT_LE(p.joint_angles_rad[d], r.model.dofs()[d].upper_rad + 1e-9);
      }
    }
    // The subject faces the model's way at the start (+-90 degrees of +y is
    // not required, only that the pelvis is upright).
    EXPECT_GT(r.motion.poses[0].root_rotation(2, 2), 0.7);
    // Method step 6: the wrist roll (pronation) is the forearm twist, not the hand's; the bones follow the capture
    // as closely as without it.
    // Method step 7: the feet without the roll the legs' rest splay gives them.
    RetargetOptions keep;
    keep.roll_joints = false;
    keep.swing_only_parts = false;
    const RetargetResult old = RetargetBvh(bvh, m, keep);
    auto mean_abs_deg = [&](const Motion& motion, const char* a, const char* b) {
      double sum = 0;
      for (const Pose& p : motion.poses)
        sum += std::abs(p.joint_angles_rad[m.DofIndex(a)]) + std::abs(p.joint_angles_rad[m.DofIndex(b)]);
      return sum / (2 * motion.num_frames()) * 180 / M_PI;
    };
    const double hand_twist = mean_abs_deg(r.motion, "l_hand.twist", "r_hand.twist");
    const double hand_twist_old = mean_abs_deg(old.motion, "l_hand.twist", "r_hand.twist");
    const double foot_twist = mean_abs_deg(r.motion, "l_foot.twist", "r_foot.twist");
    const double foot_twist_old = mean_abs_deg(old.motion, "l_foot.twist", "r_foot.twist");
    std::printf("%s: mean |hand twist| %.2f deg (wrist roll in the hand: %.2f), |foot twist| %.2f (with the roll: "
                "%.2f); bone directions %.3f deg (%.3f), %d clamped (%d)\n",
                name, hand_twist, hand_twist_old, foot_twist, foot_twist_old, r.report.mean_bone_direction_error_deg,
                old.report.mean_bone_direction_error_deg, r.report.clamped_angles, old.report.clamped_angles);
    // Measured: 2.6-6.4 deg against 7.7-16.7 (05_04's hand twists sat at their +-30 deg limits in 191 of 600
    // values, now 21); bone directions 1.9-3.1 deg either way (at most 0.24 deg apart).
    EXPECT_LT(hand_twist, 0.5 * hand_twist_old);
    // Feet: 0.9-2.1 deg on the walk, run and jump (16.8-18.5 with the roll), 5.6 on 115_06 (15.9); on the dance
    // 05_04 12.9 (8.7): its feet swing far (pointed and turned out: the right flexion at its limit ~70 % of the
    // time), and the x-y-z decomposition of such a swing has a twist of its own.
    EXPECT_LT(foot_twist, std::string(name) == "05_04.bvh" ? 15.0 : 0.4 * foot_twist_old);
    EXPECT_LT(r.report.mean_bone_direction_error_deg, old.report.mean_bone_direction_error_deg + 0.5);
    // Method step 8: the fits re-solved inside the limits bring the bones nearer the capture, never farther. Measured:
    // only 05_04 has any (59 of 2351 fits outside): bone directions max 114.2 -> 45.1 deg, joint centres max 627 ->
    // 426 mm; the other clips' truths are those of per-angle clamping.
    RetargetOptions per_angle;
    per_angle.bounded_fit = false;
    const RetargetResult clamped = RetargetBvh(bvh, m, per_angle);
    std::printf("%s: step 8 re-solved %d of %d fits outside the limits: bone directions max %.2f deg (clamped %.2f), "
                "joint centres max %.1f mm (%.1f)\n",
                name, r.report.bounded_fits, r.report.fits_outside_limits, r.report.max_bone_direction_error_deg,
                clamped.report.max_bone_direction_error_deg, r.report.max_joint_residual_mm,
                clamped.report.max_joint_residual_mm);
    EXPECT_LE(r.report.max_bone_direction_error_deg, clamped.report.max_bone_direction_error_deg + 1e-6);
    EXPECT_LE(r.report.mean_bone_direction_error_deg, clamped.report.mean_bone_direction_error_deg + 1e-6);
    EXPECT_LE(r.report.max_joint_residual_mm, clamped.report.max_joint_residual_mm + 1e-6);
    EXPECT_GE(r.report.clamped_angles, r.report.fits_outside_limits);
    if (std::string(name) == "05_04.bvh") {
      EXPECT_GT(r.report.bounded_fits, 0);
      EXPECT_LT(r.report.max_bone_direction_error_deg, 0.5 * clamped.report.max_bone_direction_error_deg);
    }
  }
}

}  // namespace
}  // namespace conetrack::tracker
