#include "daemon/pose_message.h"

#include <gtest/gtest.h>

namespace conetrack::daemon {
namespace {

PoseSample MakeSample() {
  PoseSample s;
  s.frame = 42;
  s.trigger = 1042;
  s.trigger_time_ns = 1234567890123;
  s.output_time_ns = 1234577890123;
  s.status = TrackStatus::kTracking;
  s.cameras_used = 5;
  s.cameras_total = 6;
  s.rms_px = 1.5;
  s.iterations = 4;
  for (int i = 0; i < 54; ++i) s.params.push_back(0.01 * i - 0.2);
  for (int i = 0; i < 19; ++i) {
    PartPose p;
    p.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(0.1 * i, Eigen::Vector3d::UnitZ()));
    p.translation_m = {0.1 * i, -0.2, 1.0};
    s.parts.push_back(p);
    s.joints_m.push_back(p.translation_m);
  }
  s.drops = {3, 2, 1};
  s.ground_truth_error_mm = 12.5;
  return s;
}

TEST(PoseMessage, IsOneLineOfValidJsonWithEveryField) {
  const std::string line = EncodePose(MakeSample());
  ASSERT_FALSE(line.empty());
  EXPECT_EQ(line.back(), '\n');
  EXPECT_EQ(line.find('\n'), line.size() - 1);  // exactly one line
  nlohmann::json j = nlohmann::json::parse(line);
  EXPECT_EQ(j["type"], "pose");
  EXPECT_EQ(j["protocol"], kPoseProtocolVersion);
  EXPECT_EQ(j["frame"], 42);
  EXPECT_EQ(j["params"].size(), 54u);
  EXPECT_EQ(j["parts"].size(), 19u);
  EXPECT_EQ(j["parts"][0].size(), 7u);
  EXPECT_EQ(j["joints"].size(), 19u);
  EXPECT_EQ(j["status"], "tracking");
  EXPECT_EQ(j["drops"]["frame_sets"], 2);
}

TEST(PoseMessage, RoundTrips) {
  const PoseSample a = MakeSample();
  PoseSample b;
  std::string err;
  ASSERT_TRUE(DecodePose(EncodePose(a), &b, &err)) << err;
  EXPECT_EQ(b.frame, a.frame);
  EXPECT_EQ(b.trigger, a.trigger);
  EXPECT_EQ(b.trigger_time_ns, a.trigger_time_ns);
  EXPECT_EQ(b.status, a.status);
  EXPECT_EQ(b.cameras_used, 5);
  ASSERT_EQ(b.params.size(), a.params.size());
  for (std::size_t i = 0; i < a.params.size(); ++i) EXPECT_NEAR(b.params[i], a.params[i], 1e-9);
  ASSERT_EQ(b.parts.size(), 19u);
  EXPECT_NEAR(b.parts[7].rotation.angularDistance(a.parts[7].rotation), 0, 1e-6);
  EXPECT_NEAR((b.joints_m[3] - a.joints_m[3]).norm(), 0, 1e-6);
  EXPECT_EQ(b.drops.camera_frames, 3u);
  EXPECT_NEAR(b.ground_truth_error_mm, 12.5, 1e-3);
}

TEST(PoseMessage, NonFiniteNumbersBecomeNull) {
  PoseSample s = MakeSample();
  s.rms_px = std::numeric_limits<double>::quiet_NaN();
  s.params[3] = std::numeric_limits<double>::infinity();
  nlohmann::json j = nlohmann::json::parse(EncodePose(s));  // still valid JSON
  EXPECT_TRUE(j["rms_px"].is_null());
  EXPECT_TRUE(j["params"][3].is_null());
}

TEST(PoseMessage, MalformedIsRejectedWithTheField) {
  PoseSample s;
  std::string err;
  EXPECT_FALSE(DecodePose("{not json", &s, &err));
  EXPECT_NE(err.find("not JSON"), std::string::npos);
  nlohmann::json j = nlohmann::json::parse(EncodePose(MakeSample()));
  j.erase("iterations");
  EXPECT_FALSE(DecodePose(j.dump(), &s, &err));
  EXPECT_NE(err.find("iterations"), std::string::npos) << err;
  j = nlohmann::json::parse(EncodePose(MakeSample()));
  j["status"] = "dancing";
  EXPECT_FALSE(DecodePose(j.dump(), &s, &err));
  EXPECT_NE(err.find("status"), std::string::npos) << err;
  j["status"] = "tracking";
  j["protocol"] = 99;
  EXPECT_FALSE(DecodePose(j.dump(), &s, &err));
  EXPECT_NE(err.find("protocol"), std::string::npos) << err;
}

TEST(PoseMessage, HelloAndBye) {
  nlohmann::json h = nlohmann::json::parse(EncodeHello({"pelvis", "l_thigh"}, {-1, 0}, {"root.rx"}, 6, 30));
  EXPECT_EQ(h["type"], "hello");
  EXPECT_EQ(h["protocol"], kPoseProtocolVersion);
  EXPECT_EQ(h["parts"][1], "l_thigh");
  nlohmann::json b = nlohmann::json::parse(EncodeBye("shutdown"));
  EXPECT_EQ(b["type"], "bye");
  EXPECT_EQ(b["reason"], "shutdown");
}

}  // namespace
}  // namespace conetrack::daemon
