// End-to-end tests of `conetrack calib` (tools/cmd_calib.cc): synthetic
// board images and image sequences written to a temporary folder, the
// command run as a user runs it, its files and report checked.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "calib/board.h"
#include "calib/calib_test_util.h"
#include "calib/rig_io.h"
#include "calib/synthetic_rig.h"

#ifndef CONETRACK_PATH
#error "CONETRACK_PATH (the conetrack binary) must be defined by the build"
#endif

namespace conetrack::calib {
namespace {

namespace fs = std::filesystem;
const std::array<double, 8> kDistortion{-0.18, 0.045, 0.0008, -0.0005, 0, 0, 0, 0};

struct CliRun {
  int code = -1;
  std::string output;  // stdout and stderr
};

CliRun Conetrack(const std::string& args, const fs::path& dir) {
  const fs::path log = dir / "log.txt";
  const std::string cmd = std::string(CONETRACK_PATH) + " " + args + " > " + log.string() + " 2>&1";
  CliRun r;
  const int status = std::system(cmd.c_str());
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  std::ifstream in(log);
  std::stringstream ss;
  ss << in.rdbuf();
  r.output = ss.str();
  return r;
}

fs::path TempDir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("conetrack_calib_cli_" + name + "_" + std::to_string(getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

nlohmann::json ReadJson(const fs::path& p) {
  std::ifstream in(p);
  return nlohmann::json::parse(in);
}

TEST(CalibCli, IntrinsicsFromImages) {
  const fs::path dir = TempDir("intrinsics");
  const Rig rig = MakeRingRig(6, 5.0, 2.5, 800, 600, 70.0, kDistortion);
  const Camera& truth = rig.cameras[0];
  BoardSpec board;
  std::string error;
  ASSERT_TRUE(ParseBoardSpec("checkerboard:9x6:40", &board, &error));
  const auto poses = testing::SpreadBoardPoses(truth, board, 14, 0.9, 1.6, 0.6);
  std::string images;
  for (size_t i = 0; i < poses.size(); ++i) {
    cv::Mat img = RenderBoard(truth, board, poses[i], 3);
    testing::AddNoise(&img, 2.0, 100 + i);
    const fs::path p = dir / ("view" + std::to_string(i) + ".png");
    cv::imwrite(p.string(), img);
    images += " " + p.string();
  }
  // A near-duplicate must be rejected and reported.
  fs::copy_file(dir / "view0.png", dir / "view0_again.png");
  images += " " + (dir / "view0_again.png").string();
  const CliRun r = Conetrack("calib intrinsics --board checkerboard:9x6:40" + images + " --name cam0 --out " +
                              (dir / "cam0.json").string() + " --report " + (dir / "report").string(),
                          dir);
  ASSERT_EQ(r.code, 0) << r.output;
  const Rig out = LoadRig((dir / "cam0.json").string());
  ASSERT_EQ(out.cameras.size(), 1u);
  EXPECT_NEAR(out.cameras[0].intrinsics().fx / truth.intrinsics().fx, 1.0, 0.005);
  EXPECT_NEAR(out.cameras[0].intrinsics().cx, truth.intrinsics().cx, 2.0);
  EXPECT_NEAR(out.cameras[0].intrinsics().cy, truth.intrinsics().cy, 2.0);
  EXPECT_GT(out.rms_px, 0.0);
  const auto j = ReadJson(dir / "report" / "summary.json");
  EXPECT_LT(j["rms_px"].get<double>(), 0.3);
  EXPECT_NEAR(j["rms_px"].get<double>(), out.rms_px, 1e-9);
  EXPECT_GE(j["views_used"].get<int>(), 12);
  EXPECT_EQ(j["views"].size(), j["views_used"].get<size_t>());
  ASSERT_GE(j["rejected"].size(), 1u);
  EXPECT_NE(j["rejected"][0]["reason"].get<std::string>().find("duplicate"), std::string::npos);
  EXPECT_TRUE(fs::exists(dir / "report" / "reprojection_cam0.png"));
  if (!HasFailure()) fs::remove_all(dir);  // kept for inspection on failure
}

TEST(CalibCli, IntrinsicsFromCharucoImagesToToml) {
  if (!HaveCharuco()) GTEST_SKIP() << "built without OpenCV's aruco module";
  const fs::path dir = TempDir("charuco");
  const Rig rig = MakeRingRig(6, 5.0, 2.5, 800, 600, 70.0, kDistortion);
  const Camera& truth = rig.cameras[2];
  BoardSpec board;
  std::string error;
  ASSERT_TRUE(ParseBoardSpec("charuco:7x5:50:37", &board, &error)) << error;
  const auto poses = testing::SpreadBoardPoses(truth, board, 20, 0.9, 1.5, 0.6, 3);
  std::string images;
  for (size_t i = 0; i < poses.size(); ++i) {
    const fs::path p = dir / ("charuco" + std::to_string(i) + ".png");
    cv::imwrite(p.string(), RenderBoard(truth, board, poses[i], 3));
    images += " " + p.string();
  }
  const CliRun r = Conetrack("calib intrinsics --board charuco:7x5:50:37" + images + " --name cam2 --out " +
                                 (dir / "Calib.toml").string() + " --report " + (dir / "report").string(),
                             dir);
  ASSERT_EQ(r.code, 0) << r.output;
  const Rig out = LoadRig((dir / "Calib.toml").string());
  ASSERT_EQ(out.cameras.size(), 1u);
  EXPECT_EQ(out.cameras[0].name(), "cam2");
  // Bounds of the library's ChArUco test (noisier saddle points than checkerboard corners).
  EXPECT_NEAR(out.cameras[0].intrinsics().fx / truth.intrinsics().fx, 1.0, 0.01);
  const auto j = ReadJson(dir / "report" / "summary.json");
  EXPECT_LT(j["rms_px"].get<double>(), 0.5);
  EXPECT_GE(j["views_used"].get<int>(), 12);
  if (!HasFailure()) fs::remove_all(dir);  // kept for inspection on failure
}

TEST(CalibCli, ExtrinsicsFromImageSequencesThenConvertAndCheck) {
  const fs::path dir = TempDir("extrinsics");
  const Rig truth = MakeRingRig(6, 5.0, 2.5, 800, 600, 70.0, kDistortion);
  BoardSpec board;
  std::string error;
  ASSERT_TRUE(ParseBoardSpec("checkerboard:9x6:200", &board, &error));
  // 9x6 inner corners (10x7 squares): corner 0 is unambiguous, so the world
  // frame from the floor board is the truth's.
  // Frame 0: the board on the floor at the world origin; then boards between
  // cam0-cam1 and cam1-cam2, facing those cameras.
  std::vector<Eigen::Isometry3d> placements;
  Eigen::Isometry3d floor = Eigen::Isometry3d::Identity();
  floor.linear() = Eigen::Vector3d(1, -1, -1).asDiagonal();
  placements.push_back(floor);
  const Eigen::Vector3d mid((board.cols - 1) * board.square_m / 2, (board.rows - 1) * board.square_m / 2, 0);
  for (double az_deg : {24.0, 36.0, 84.0, 96.0}) {
    const double az = az_deg * M_PI / 180;
    const Eigen::Vector3d z = -Eigen::Vector3d(std::cos(az), std::sin(az), 0.3 + 0.001 * az_deg).normalized();
    Eigen::Vector3d x = Eigen::Vector3d::UnitZ().cross(z).normalized();
    x = Eigen::AngleAxisd(0.01 * (az_deg - 60), z) * x;
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear().col(0) = x;
    T.linear().col(1) = z.cross(x);
    T.linear().col(2) = z;
    T.translation() = Eigen::Vector3d(2.0 * std::cos(az), 2.0 * std::sin(az), 1.1 + 0.002 * az_deg) - T.linear() * mid;
    placements.push_back(T);
  }
  std::string videos, intrinsics;
  for (int c = 0; c < 3; ++c) {
    const Camera& cam = truth.cameras[c];
    const fs::path cdir = dir / cam.name();
    fs::create_directories(cdir);
    for (size_t f = 0; f < placements.size(); ++f) {
      const Eigen::Isometry3d cam_from_board = cam.cam_from_world() * placements[f];
      cv::Mat img;
      if (testing::BoardFullyVisible(cam, board, cam_from_board, 10.0) && cam_from_board.linear()(2, 2) > 0.2) {
        img = RenderBoard(cam, board, cam_from_board, 3);
      } else {
        img = cv::Mat(cam.height(), cam.width(), CV_8U, cv::Scalar(128));
      }
      testing::AddNoise(&img, 1.5, 10 * f + c);
      char name[32];
      std::snprintf(name, sizeof name, "frame_%03zu.png", f);
      cv::imwrite((cdir / name).string(), img);
    }
    videos += " " + (cdir / "frame_%03d.png").string();
    Rig one;
    one.cameras.emplace_back(cam.name(), cam.width(), cam.height(), cam.intrinsics(), Eigen::Isometry3d::Identity());
    SaveRig(one, (cdir / "intrinsics.json").string());
    intrinsics += " " + (cdir / "intrinsics.json").string();
  }
  const fs::path rig_path = dir / "rig.json";
  const CliRun r = Conetrack("calib extrinsics --board checkerboard:9x6:200 --sector --world-frame 0 --intrinsics" +
                              intrinsics + " --video" + videos + " --out " + rig_path.string() + " --report " +
                              (dir / "report").string(),
                          dir);
  ASSERT_EQ(r.code, 0) << r.output;
  const auto j = ReadJson(dir / "report" / "summary.json");
  EXPECT_LT(j["rms_px"].get<double>(), 0.3) << r.output;
  ASSERT_EQ(j["cameras"].size(), 3u);
  for (int c = 0; c < 3; ++c) {
    const auto& cj = j["cameras"][c];
    ASSERT_TRUE(cj["center_m"].is_array()) << cj.dump();
    const Eigen::Vector3d C(cj["center_m"][0].get<double>(), cj["center_m"][1].get<double>(),
                            cj["center_m"][2].get<double>());
    EXPECT_LT((C - truth.cameras[c].center_in_world()).norm(), 0.02) << cj.dump();
  }
  EXPECT_TRUE(fs::exists(dir / "report" / "layout.png"));
  for (int c = 0; c < 3; ++c) EXPECT_TRUE(fs::exists(dir / "report" / ("reprojection_cam" + std::to_string(c) + ".png")));
  // convert: JSON -> Calib.toml -> OpenCV XML; the cameras agree.
  ASSERT_EQ(Conetrack("calib convert " + rig_path.string() + " " + (dir / "Calib.toml").string(), dir).code, 0);
  const CliRun conv = Conetrack("calib convert " + (dir / "Calib.toml").string() + " " + (dir / "rig.xml").string(), dir);
  ASSERT_EQ(conv.code, 0) << conv.output;
  const Rig a = LoadRig(rig_path.string()), b = LoadRig((dir / "rig.xml").string());
  ASSERT_EQ(a.cameras.size(), b.cameras.size());
  for (size_t c = 0; c < a.cameras.size(); ++c)
    EXPECT_LT((a.cameras[c].center_in_world() - b.cameras[c].center_in_world()).norm(), 1e-9);
  // check prints the cameras and the baselines.
  const CliRun chk = Conetrack("calib check " + rig_path.string(), dir);
  EXPECT_EQ(chk.code, 0) << chk.output;
  EXPECT_NE(chk.output.find("cam2"), std::string::npos) << chk.output;
  EXPECT_NE(chk.output.find("cam0-cam1"), std::string::npos) << chk.output;
  if (!HasFailure()) fs::remove_all(dir);  // kept for inspection on failure
}

TEST(CalibCli, ClearErrors) {
  const fs::path dir = TempDir("errors");
  CliRun r = Conetrack("calib intrinsics --out x.json a.png", dir);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("--board"), std::string::npos) << r.output;
  r = Conetrack("calib intrinsics --board checkerboard:9x6 --out x.json a.png", dir);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("checkerboard:9x6"), std::string::npos) << r.output;
  r = Conetrack("calib check " + (dir / "missing.json").string(), dir);
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("missing.json"), std::string::npos) << r.output;
  if (!HasFailure()) fs::remove_all(dir);  // kept for inspection on failure
}

TEST(CalibCli, CheckUtrechtConfigFiles) {
  const char* data = std::getenv("CONETRACK_DATA");
  const fs::path u = data ? fs::path(data) / "utrecht" : fs::path();
  if (!data || !fs::exists(u / "cam1" / "config.xml"))
    GTEST_SKIP() << "Utrecht data absent (CONETRACK_DATA/utrecht/camN/config.xml)";
  const fs::path dir = TempDir("utrecht");
  std::string files;
  for (int c = 1; c <= 4; ++c) files += " " + (u / ("cam" + std::to_string(c)) / "config.xml").string();
  const CliRun r = Conetrack("calib check" + files, dir);
  EXPECT_EQ(r.code, 0) << r.output;
  for (const char* name : {"cam1", "cam4", "cam1-cam2"}) EXPECT_NE(r.output.find(name), std::string::npos) << r.output;
  if (!HasFailure()) fs::remove_all(dir);  // kept for inspection on failure
}

}  // namespace
}  // namespace conetrack::calib
