#include "tracker/bvh.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>

namespace conetrack::tracker {
namespace {

// Two joints with different rotation orders, a translation channel on a
// non-root joint, an End Site, mixed CRLF / LF line endings.
const char* kSmall =
    "HIERARCHY\r\n"
    "ROOT Hips\r\n"
    "{\r\n"
    "  OFFSET 0 0 0\n"
    "  CHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation\r\n"
    "  JOINT Arm\r\n"
    "  {\r\n"
    "    OFFSET 1 0 0\r\n"
    "    CHANNELS 4 Xrotation Zrotation Yposition Yrotation\r\n"
    "    End Site\r\n"
    "    {\r\n"
    "      OFFSET 2 0 0\r\n"
    "    }\r\n"
    "  }\r\n"
    "}\r\n"
    "MOTION\n"
    "Frames: 2\r\n"
    "Frame Time: 0.04\r\n"
    "1 2 3 0 0 0 0 0 0 0\r\n"
    "0 0 0 90 0 0 0 90 0.5 0\r\n";

TEST(BvhTest, ParsesChannelOrdersTranslationChannelsAndLineEndings) {
  const Bvh b = ParseBvh(kSmall, "small.bvh");
  ASSERT_EQ(b.joints.size(), 2u);
  EXPECT_EQ(b.num_channels, 10);
  EXPECT_EQ(b.num_frames(), 2);
  EXPECT_DOUBLE_EQ(b.fps(), 25.0);
  EXPECT_EQ(b.joints[1].parent, 0);
  EXPECT_EQ(b.joints[1].first_channel, 6);
  ASSERT_EQ(b.joints[1].channels.size(), 4u);
  EXPECT_EQ(b.joints[1].channels[2], BvhChannel::kYposition);
  EXPECT_TRUE(b.joints[1].has_end_site);
  EXPECT_EQ(b.JointIndex("Arm"), 1);

  std::vector<Eigen::Isometry3d> T;
  // Frame 0: root at (1, 2, 3), no rotation; Arm's Yposition channel 0 replaces offset y (0).
  b.ForwardKinematics(0, &T);
  EXPECT_LT((T[0].translation() - Eigen::Vector3d(1, 2, 3)).norm(), 1e-12);
  EXPECT_LT((T[1].translation() - Eigen::Vector3d(2, 2, 3)).norm(), 1e-12);
  EXPECT_LT((b.EndSiteInWorld(1, T) - Eigen::Vector3d(4, 2, 3)).norm(), 1e-12);
  // Frame 1: root Yrotation 90 (listed first): x -> -z. Arm at R*(1, 0.5, 0)
  // (its Yposition 0.5 replaces the offset's y); Arm: Xrotation 0, Zrotation 90: x -> y.
  b.ForwardKinematics(1, &T);
  const Eigen::Matrix3d Ry = Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitY()).toRotationMatrix();
  const Eigen::Matrix3d Rz = Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  EXPECT_LT((T[1].translation() - Ry * Eigen::Vector3d(1, 0.5, 0)).norm(), 1e-12);
  EXPECT_LT((b.EndSiteInWorld(1, T) - (Ry * Eigen::Vector3d(1, 0.5, 0) + Ry * Rz * Eigen::Vector3d(2, 0, 0))).norm(), 1e-12);
  // The other convention: translation channels are added to the offset.
  BvhOptions add;
  add.position_channels_add_to_offset = true;
  const Bvh b2 = ParseBvh(kSmall, "small.bvh", add);
  b2.ForwardKinematics(1, &T);
  EXPECT_LT((T[1].translation() - Ry * Eigen::Vector3d(1, 0.5, 0)).norm(), 1e-12);  // offset y is 0: same here
  // Rest pose: offsets only.
  b.ForwardKinematics(-1, &T);
  EXPECT_LT((T[1].translation() - Eigen::Vector3d(1, 0, 0)).norm(), 1e-12);
}

void ExpectError(const std::string& text, int line, const std::string& what) {
  try {
    ParseBvh(text, "bad.bvh");
    FAIL() << "no error for: " << what;
  } catch (const BvhError& e) {
    const std::string msg = e.what();
    EXPECT_EQ(msg.rfind("bad.bvh:" + std::to_string(line) + ": ", 0), 0u) << msg;
    EXPECT_NE(msg.find(what), std::string::npos) << msg;
  }
}

TEST(BvhTest, MalformedInputNamesFileAndLine) {
  const std::string head = "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 3 Xrotation Yrotation Zrotation\n";
  const std::string tail = "}\nMOTION\nFrames: 1\nFrame Time: 0.1\n1 2 3\n";
  ExpectError("HIERARCH\n", 1, "HIERARCHY");
  ExpectError("", 1, "empty");
  ExpectError(head + tail.substr(0, 2), 6, "MOTION");
  ExpectError("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 zero 0\n" + tail, 4, "number");
  ExpectError("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 3 Xrotation Wrotation Zrotation\n" + tail, 5,
              "unknown channel 'Wrotation'");
  ExpectError("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 2 Xrotation Xrotation\n" + tail, 5, "twice");
  ExpectError("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 7 Xrotation\n" + tail, 5, "CHANNELS count");
  ExpectError(head + "  JOINT\n  {\n" + tail, 7, "JOINT without a name");
  ExpectError(head + "  Bone Arm\n" + tail, 6, "expected JOINT, End Site or '}'");
  ExpectError(head + "  JOINT Hips\n  {\n  OFFSET 0 0 0\n  }\n" + tail, 6, "duplicate joint name");
  ExpectError(head + "}\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n1 2 3\n", 7, "after the ROOT's closing");
  ExpectError(head + "}\nMOTION\nFrames: 1\nFrame Time: 0.1\n1 2\n", 10, "has 2 values, the hierarchy has 3 channels");
  ExpectError(head + "}\nMOTION\nFrames: 1\nFrame Time: 0.1\n1 2 x3\n", 10, "value 3: 'x3' is not a number");
  ExpectError(head + "}\nMOTION\nFrames: 2\nFrame Time: 0.1\n1 2 3\n", 10, "announces 2 frames, the file has 1");
  ExpectError(head + "}\nMOTION\nFrames: 1\nFrame Time: 0.1\n1 2 3\n4 5 6\n", 11, "more motion lines");
  ExpectError(head + "}\nMOTION\nFrames: one\n", 8, "Frames: N");
  ExpectError(head + "}\nMOTION\nFrames: 1\nFrame Time: -1\n1 2 3\n", 9, "Frame Time");
  // Unbalanced braces: the hierarchy ends before the joint closes.
  ExpectError(head + "  JOINT Arm\n  {\n    OFFSET 1 0 0\nMOTION\nFrames: 0\nFrame Time: 0.1\n", 8, "unexpected end");
  // CRLF does not disturb the line numbers.
  ExpectError("HIERARCHY\r\nROOT Hips\r\n{\r\n  OFFSET 0 0 q\r\n" + tail, 4, "number");
  // A missing file names the file.
  try {
    LoadBvh("/nonexistent/clip.bvh");
    FAIL();
  } catch (const BvhError& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/clip.bvh"), std::string::npos);
  }
}

TEST(BvhTest, AllCmuClipsParse) {
  const char* data = std::getenv("CONETRACK_DATA");
  if (!data || !std::filesystem::exists(std::string(data) + "/motions/07_01.bvh"))
    GTEST_SKIP() << "CONETRACK_DATA/motions not available (set CONETRACK_DATA to the shared data folder)";
  const std::pair<const char*, int> clips[] = {
      {"07_01.bvh", 317}, {"09_01.bvh", 149}, {"16_07.bvh", 423}, {"05_04.bvh", 1200}, {"115_06.bvh", 358}};
  for (const auto& [name, frames] : clips) {
    const Bvh b = LoadBvh(std::string(data) + "/motions/" + name);
    EXPECT_EQ(b.joints.size(), 31u) << name;
    EXPECT_EQ(b.num_channels, 96) << name;
    EXPECT_EQ(b.num_frames(), frames) << name;
    EXPECT_NEAR(b.fps(), 120.0, 0.01) << name;
    int end_sites = 0;
    for (const auto& j : b.joints) end_sites += j.has_end_site;
    EXPECT_EQ(end_sites, 7) << name;
    EXPECT_EQ(b.joints[0].name, "Hips");
    EXPECT_EQ(b.joints[0].channels.size(), 6u);
    EXPECT_EQ(b.joints[0].channels[3], BvhChannel::kZrotation);
    // Frame 0 is the T-pose: LeftUpLeg Z = -21 degrees.
    const int lul = b.JointIndex("LeftUpLeg");
    EXPECT_NEAR(b.frames(0, b.joints[lul].first_channel), -21.0, 1e-9) << name;
    // The hips are ~16-18 units high in frame 0.
    EXPECT_GT(b.frames(0, 1), 15.0);
    EXPECT_LT(b.frames(0, 1), 18.5);
  }
}

}  // namespace
}  // namespace conetrack::tracker
