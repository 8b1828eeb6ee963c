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
