#include "tracker/initializer.h"

#include <gtest/gtest.h>

#include "calib/synthetic_rig.h"
#include "tracker/motion.h"
#include "tracker/render.h"

namespace conetrack::tracker {
namespace {

std::vector<cv::Mat> Render(const BodyModel& model, const calib::Rig& rig, const Pose& pose) {
  KinematicsData fk(model);
  ForwardKinematics(model, pose, &fk, false);
  std::vector<cv::Mat> masks(rig.cameras.size());
  for (size_t c = 0; c < rig.cameras.size(); ++c) RenderSilhouette(model, fk, rig.cameras[c], &masks[c]);
  return masks;
}

struct Case {
  const char* name;
  double heading_deg;
  std::vector<std::pair<const char*, double>> joints;
};

// Not T-poses: a walking step, arms raised, a reach with a bent knee.
const std::vector<Case> kCases = {
    {"walk", 35, {{"r_thigh.flex", 25}, {"r_shin.flex", -20}, {"l_thigh.flex", -15}, {"l_shin.flex", -35},
                  {"r_upperarm.flex", -20}, {"l_upperarm.flex", 25}, {"l_forearm.flex", 40}, {"r_forearm.flex", 15}}},
    {"arms_up", 200, {{"r_upperarm.flex", 160}, {"l_upperarm.flex", 150}, {"r_forearm.flex", 20}, {"abdomen.flex", -5}}},
    // A running stride (CMU 09_01, frame 0 was initialised with a wrong leg before the mirrored-pair and
    // least-supported-chain re-fits): one shin folded back, arms swinging.
    {"run", 120, {{"r_thigh.flex", 50}, {"r_shin.flex", -30}, {"l_thigh.flex", -25}, {"l_shin.flex", -100},
                  {"r_upperarm.flex", -40}, {"r_forearm.flex", 90}, {"l_upperarm.flex", 40}, {"l_forearm.flex", 90}}},
    {"reach", 290, {{"r_upperarm.abd", -80}, {"r_forearm.flex", 30}, {"l_upperarm.flex", 70}, {"l_forearm.flex", 90},
                    {"l_thigh.flex", 60}, {"l_shin.flex", -80}, {"abdomen.flex", 15}, {"neck.flex", 20}}},
};

// Initialises from the silhouettes of `truth` and checks the joint centres and the sides.
void CheckInitialisation(const BodyModel& model, const calib::Rig& rig, Initializer* init, const Pose& truth,
                         const std::string& name) {
  KinematicsData fk_true(model), fk_est(model);
  const InitResult r = init->Run(Render(model, rig, truth));
  ASSERT_TRUE(r.ok) << r.message;
  ForwardKinematics(model, truth, &fk_true, false);
  ForwardKinematics(model, r.pose, &fk_est, false);
  double mpjpe = 0;
  for (int p = 0; p < model.num_parts(); ++p)
    mpjpe += (fk_true.world_from_part[p].translation() - fk_est.world_from_part[p].translation()).norm();
  mpjpe /= model.num_parts();
  std::printf("%s: mpjpe %.1f mm, rms %.2f px, disagreement %.4f (other side %.4f), %d iterations\n", name.c_str(),
              mpjpe * 1000, r.rms_px, r.disagreement, r.swap_disagreement, r.iterations);
  EXPECT_LT(mpjpe, 0.05) << name;
  // No silent side swap: every left/right end effector is nearer its own true position than the mirror one's.
  for (const char* n : {"l_hand", "l_foot", "r_hand", "r_foot", "l_forearm", "r_shin"}) {
    const int p = model.PartIndex(n), q = model.MirrorPart(p);
    // End of the part: its cone's far end.
    const Cone& cone = model.parts()[p].cone;
    const Eigen::Vector3d tip(0, 0, cone.z2);
    const Eigen::Vector3d est = fk_est.world_from_part[p] * (cone.part_from_cone * tip);
    const Eigen::Vector3d own = fk_true.world_from_part[p] * (cone.part_from_cone * tip);
    const Eigen::Vector3d other =
        fk_true.world_from_part[q] * (model.parts()[q].cone.part_from_cone * Eigen::Vector3d(0, 0, model.parts()[q].cone.z2));
    EXPECT_LT((est - own).norm(), (est - other).norm()) << name << " " << n;
  }
  // The other-side interpretation explains the silhouettes measurably worse: a swap is detectable.
  EXPECT_GT(r.swap_disagreement, r.disagreement) << name;
}

TEST(Initializer, FindsNonTPosesWithoutSwappingSides) {
  const BodyModel model = BodyModel::DefaultAdult();
  const calib::Rig rig = calib::MakeRingRig();
  TrackerOptions options;
  Initializer init(model, rig, options);
  for (const Case& c : kCases) {
    Pose truth = Pose::Zero(model);
    for (const auto& [n, deg] : c.joints) truth.joint_angles_rad[model.DofIndex(n)] = deg * M_PI / 180;
    truth.root_rotation = RotationFromVector(Eigen::Vector3d(0, 0, c.heading_deg * M_PI / 180));
    truth.root_translation_m += Eigen::Vector3d(-0.3, 0.4, 0);
    CheckInitialisation(model, rig, &init, truth, c.name);
  }
}

// Poses of the built-in motion (arms raised sideways, turning with the head looking round, marching), turned and
// moved. Known limitation, not asserted: the leaning (frame 162, root pitched 15 deg) and squatting (frame 240)
// poses are not found (300+ mm): the root search only tries headings of an upright torso.
TEST(Initializer, FindsPosesOfTheBuiltinMotion) {
  const BodyModel model = BodyModel::DefaultAdult();
  const calib::Rig rig = calib::MakeRingRig();
  Initializer init(model, rig, TrackerOptions());
  const Motion motion = BuiltinMotion(model, 30, 520);
  const int frames[] = {90, 330, 420, 500};
  for (int k = 0; k < 4; ++k) {
    Pose truth = motion.poses[frames[k]];
    truth.root_rotation = RotationFromVector(Eigen::Vector3d(0, 0, (60 + 85 * k) * M_PI / 180)) * truth.root_rotation;
    truth.root_translation_m += Eigen::Vector3d(0.2 * k - 0.3, 0.3 - 0.15 * k, 0);
    CheckInitialisation(model, rig, &init, truth, "builtin frame " + std::to_string(frames[k]));
  }
}

Pose WithJoints(const BodyModel& model, const std::vector<std::pair<const char*, double>>& joints) {
  Pose p = Pose::Zero(model);
  for (const auto& [n, deg] : joints) p.joint_angles_rad[model.DofIndex(n)] = deg * M_PI / 180;
  return p;
}

std::vector<int> ChainOf(const BodyModel& model, const char* root) {
  for (const auto& c : LimbChains(model))
    if (model.parts()[c[0]].name == root) return c;
  return {};
}

// The swapped, mirrored leg pair is the mirror image of the body (x -> -x in the model frame, root at identity):
// every left part ends where the right part ended, reflected. Checks the signs of the DOFs about y and z.
TEST(Initializer, SwapMirroredReflectsThePair) {
  const BodyModel model = BodyModel::DefaultAdult();
  const calib::Rig rig = calib::MakeRingRig();
  Initializer init(model, rig, TrackerOptions());
  const Pose p = WithJoints(model, {{"r_thigh.flex", 35}, {"r_thigh.abd", -12}, {"r_thigh.twist", 20},
                                    {"r_shin.flex", -50}, {"r_foot.flex", 15}, {"l_thigh.flex", -20},
                                    {"l_thigh.abd", 8}, {"l_shin.flex", -10}, {"l_foot.twist", 10}});
  Pose q = p;
  ASSERT_TRUE(init.SwapMirrored(ChainOf(model, "l_thigh"), ChainOf(model, "r_thigh"), &q));
  EXPECT_FALSE(init.SwapMirrored(ChainOf(model, "l_thigh"), ChainOf(model, "r_clavicle"), &q));
  KinematicsData fp(model), fq(model);
  ForwardKinematics(model, p, &fp, false);
  ForwardKinematics(model, q, &fq, false);
  const Eigen::Vector3d root = fp.world_from_part[model.root()].translation();
  const Eigen::Matrix3d M = Eigen::Vector3d(-1, 1, 1).asDiagonal();
  for (const char* n : {"r_thigh", "r_shin", "r_foot", "l_thigh", "l_shin", "l_foot"}) {
    const int a = model.PartIndex(n), b = model.MirrorPart(a);
    const Cone& cone = model.parts()[a].cone;
    const Eigen::Vector3d tip_p = fp.world_from_part[b] * (model.parts()[b].cone.part_from_cone *
                                                           Eigen::Vector3d(0, 0, model.parts()[b].cone.z2));
    const Eigen::Vector3d tip_q = fq.world_from_part[a] * (cone.part_from_cone * Eigen::Vector3d(0, 0, cone.z2));
    EXPECT_LT((root + M * (tip_p - root) - tip_q).norm(), 1e-9) << n;
  }
  // Twice is the identity.
  ASSERT_TRUE(init.SwapMirrored(ChainOf(model, "l_thigh"), ChainOf(model, "r_thigh"), &q));
  EXPECT_LT((q.joint_angles_rad - p.joint_angles_rad).norm(), 1e-12);
}

// A right arm folded inside the torso (the built-in motion's old failure) explains no observed pixel of its own:
// it is the least supported chain, and Recover() puts it back where the silhouettes show it.
TEST(Initializer, RecoverRefitsAnArmFoldedIntoTheTorso) {
  const BodyModel model = BodyModel::DefaultAdult();
  const calib::Rig rig = calib::MakeRingRig();
  Initializer init(model, rig, TrackerOptions());
  Pose truth = WithJoints(model, {{"r_upperarm.abd", -75}, {"r_forearm.flex", 20}, {"l_upperarm.flex", 20},
                                  {"r_thigh.flex", 10}});
  truth.root_rotation = RotationFromVector(Eigen::Vector3d(0, 0, 0.6));
  Pose folded = truth;
  for (const auto& [n, deg] : std::vector<std::pair<const char*, double>>{
           {"r_upperarm.abd", 10}, {"r_upperarm.flex", -30}, {"r_forearm.flex", 140}})
    folded.joint_angles_rad[model.DofIndex(n)] = deg * M_PI / 180;
  const auto masks = Render(model, rig, truth);
  std::string err;
  ASSERT_TRUE(init.Prepare(masks, &err)) << err;
  const auto chains = LimbChains(model);
  const std::vector<double> support = init.ChainSupport(folded, chains);
  int worst = 0;
  for (size_t k = 0; k < chains.size(); ++k) {
    std::printf("chain %s: support %.3f\n", model.parts()[chains[k][0]].name.c_str(), support[k]);
    if (support[k] < support[worst]) worst = static_cast<int>(k);
  }
  EXPECT_EQ(model.parts()[chains[worst][0]].name, "r_clavicle");
  const InitResult r = init.Recover(masks, folded);
  ASSERT_TRUE(r.ok);
  KinematicsData ft(model), fe(model);
  ForwardKinematics(model, truth, &ft, false);
  ForwardKinematics(model, r.pose, &fe, false);
  const int hand = model.PartIndex("r_hand");
  const double hand_err = (ft.world_from_part[hand].translation() - fe.world_from_part[hand].translation()).norm();
  std::printf("recover: disagreement %.4f -> %.4f, wrist error %.1f mm, %d iterations\n", r.swap_disagreement,
              r.disagreement, hand_err * 1000, r.iterations);
  EXPECT_LT(r.disagreement, r.swap_disagreement);
  EXPECT_LT(hand_err, 0.03);
}

// A bent forearm whose twist is 90 degrees off with the hand flexion negated (the other solution a nearly round
// forearm allows, seen at the initialisation of CMU clips): the hand's flat section and flexion direction tell
// the two apart, and TryTwistAlternatives() re-fits the forearm from twist +-60 / +-90 and keeps the right one.
TEST(Initializer, TwistAlternativesUndoA90DegreeForearmTwistError) {
  const BodyModel model = BodyModel::DefaultAdult();
  const calib::Rig rig = calib::MakeRingRig();
  TrackerOptions options;
  options.init_twist_alternatives = true;
  // The hand is small: the right twist explains 0.003 of the silhouette union more than the wrong one (a local
  // minimum of the re-fit), below the default margin 0.01 (which this frame fails).
  options.init_twist_margin = 0.002;
  Initializer init(model, rig, options);
  Pose truth = WithJoints(model, {{"r_upperarm.abd", -60}, {"r_forearm.flex", 90}, {"r_forearm.twist", 30},
                                  {"r_hand.flex", 50}, {"l_upperarm.flex", 20}});
  truth.root_rotation = RotationFromVector(Eigen::Vector3d(0, 0, 0.6));
  const int twist = model.DofIndex("r_forearm.twist"), hand = model.DofIndex("r_hand.flex");
  Pose wrong = truth;
  wrong.joint_angles_rad[twist] = -60 * M_PI / 180;
  wrong.joint_angles_rad[hand] = -50 * M_PI / 180;
  const auto masks = Render(model, rig, truth);
  std::string err;
  ASSERT_TRUE(init.Prepare(masks, &err)) << err;
  const double before = init.Disagreement(wrong), at_truth = init.Disagreement(truth);
  Pose q = wrong;
  int iterations = 0;
  const double after = init.TryTwistAlternatives(&q, &iterations);
  const double D = M_PI / 180;
  std::printf("twist guard: disagreement %.4f (truth %.4f) -> %.4f; r_forearm.twist %.1f -> %.1f deg (truth 30), "
              "r_hand.flex %.1f -> %.1f deg (truth 50), %d iterations\n",
              before, at_truth, after, wrong.joint_angles_rad[twist] / D, q.joint_angles_rad[twist] / D,
              wrong.joint_angles_rad[hand] / D, q.joint_angles_rad[hand] / D, iterations);
  EXPECT_LT(after, before - 0.002);
  EXPECT_NEAR(q.joint_angles_rad[twist] / D, 30, 20);
  EXPECT_NEAR(q.joint_angles_rad[hand] / D, 50, 20);
}

// The mirrored twist branch (PreferSmallTwist): a flat hand turned by half a turn about its bone with its
// flexion, twist and deviation negated casts the same silhouettes, and the nearly round forearm does not tell the
// two apart, so a forearm twist of 30 deg has a twin near -150 deg, held at the -90 deg limit. From that twin the
// rule returns to the true branch; from the truth it stays.
TEST(Initializer, PreferSmallTwistLeavesTheMirroredBranch) {
  const BodyModel model = BodyModel::DefaultAdult();
  const calib::Rig rig = calib::MakeRingRig();
  TrackerOptions options;
  Initializer init(model, rig, options);
  Pose truth = WithJoints(model, {{"r_upperarm.abd", -40}, {"r_forearm.flex", 60}, {"r_forearm.twist", 30},
                                  {"r_hand.flex", 40}, {"r_hand.dev", 15}, {"l_upperarm.flex", 20}});
  truth.root_rotation = RotationFromVector(Eigen::Vector3d(0, 0, 0.6));
  const int twist = model.DofIndex("r_forearm.twist");
  Pose twin = truth;
  twin.joint_angles_rad[twist] = -90 * M_PI / 180;
  for (const char* d : {"r_hand.flex", "r_hand.twist", "r_hand.dev"})
    twin.joint_angles_rad[model.DofIndex(d)] = -truth.joint_angles_rad[model.DofIndex(d)];
  const auto masks = Render(model, rig, truth);
  std::string err;
  ASSERT_TRUE(init.Prepare(masks, &err)) << err;
  const double D = M_PI / 180;
  for (const Pose* start : {&twin, &truth}) {
    Pose q = *start;
    int iterations = 0;
    const double after = init.PreferSmallTwist(&q, &iterations);
    std::printf("small twist: r_forearm.twist %.1f -> %.1f deg (truth 30), disagreement %.4f -> %.4f (truth %.4f), "
                "%d iterations\n",
                start->joint_angles_rad[twist] / D, q.joint_angles_rad[twist] / D, init.Disagreement(*start), after,
                init.Disagreement(truth), iterations);
    EXPECT_NEAR(q.joint_angles_rad[twist] / D, 30, start == &truth ? 5 : 15);
    EXPECT_LT(after, init.Disagreement(truth) + 0.005);
  }
}

TEST(Initializer, ChainsCoverEveryPartOnce) {
  const BodyModel model = BodyModel::DefaultAdult();
  std::vector<int> count(model.num_parts(), 0);
  for (int p : TorsoParts(model)) ++count[p];
  for (const auto& chain : LimbChains(model))
    for (int p : chain) ++count[p];
  for (int p = 0; p < model.num_parts(); ++p) EXPECT_EQ(count[p], 1) << model.parts()[p].name;
  EXPECT_EQ(LimbChains(model).size(), 5u);
}

TEST(Initializer, FailsClearlyWithoutSilhouettes) {
  const BodyModel model = BodyModel::DefaultAdult();
  const calib::Rig rig = calib::MakeRingRig();
  Initializer init(model, rig, TrackerOptions());
  const InitResult r = init.Run(std::vector<cv::Mat>(6, cv::Mat::zeros(600, 800, CV_8UC1)));
  EXPECT_FALSE(r.ok);
  EXPECT_NE(r.message.find("at least 2 cameras"), std::string::npos);
}

}  // namespace
}  // namespace conetrack::tracker
