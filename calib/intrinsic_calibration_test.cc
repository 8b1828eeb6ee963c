#include "calib/intrinsic_calibration.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "calib/calib_test_util.h"
#include "calib/synthetic_rig.h"

namespace conetrack::calib {
namespace {

const std::array<double, 8> kDistortion{-0.18, 0.045, 0.0008, -0.0005, 0, 0, 0, 0};

TEST(BoardSpec, Parse) {
  BoardSpec b;
  std::string error;
  ASSERT_TRUE(ParseBoardSpec("checkerboard:8x6:115", &b, &error)) << error;
  EXPECT_EQ(b.cols, 8);
  EXPECT_EQ(b.rows, 6);
  EXPECT_DOUBLE_EQ(b.square_m, 0.115);
  EXPECT_TRUE(b.IsHalfTurnAmbiguous());  // 9x7 squares
  ASSERT_TRUE(ParseBoardSpec("checkerboard:9x6:25", &b, &error));
  EXPECT_FALSE(b.IsHalfTurnAmbiguous());
  ASSERT_TRUE(ParseBoardSpec("charuco:6x4:40:30:5X5_100", &b, &error)) << error;
  EXPECT_EQ(b.type, BoardSpec::Type::kCharuco);
  EXPECT_DOUBLE_EQ(b.marker_m, 0.030);
  for (const char* bad : {"checkerboard:8:115", "checkerboard:8x6", "board:8x6:1", "checkerboard:8x6:-1",
                          "charuco:6x4:40:50", "charuco:6x4:40:30:9X9_1", "checkerboard:1x6:10"}) {
    EXPECT_FALSE(ParseBoardSpec(bad, &b, &error)) << bad;
    EXPECT_NE(error.find(bad), std::string::npos) << error;
  }
}

TEST(Board, RenderedCornersAreDetectedAccurately) {
  const Rig rig = MakeRingRig(6, 5.0, 2.5, 800, 600, 70.0, kDistortion);
  const Camera& cam = rig.cameras[0];
  BoardSpec board;
  std::string error;
  ASSERT_TRUE(ParseBoardSpec("checkerboard:9x6:40", &board, &error));
  const auto poses = testing::SpreadBoardPoses(cam, board, 3, 1.0, 1.4, 0.5);
  ASSERT_EQ(poses.size(), 3u);
  for (const auto& T : poses) {
    const cv::Mat img = RenderBoard(cam, board, T);
    auto det = DetectBoard(img, board);
    ASSERT_TRUE(det.has_value());
    const auto truth = ProjectBoardCorners(cam, board, T);
    // Detected order may be a half turn of ours only for ambiguous boards (9x6 is not).
    double sum = 0;
    for (size_t k = 0; k < det->ids.size(); ++k) sum += (det->pixels[k] - truth[det->ids[k]]).squaredNorm();
    EXPECT_LT(std::sqrt(sum / det->ids.size()), 0.1);
  }
}

TEST(IntrinsicCalibration, SyntheticCheckerboard) {
  const Rig rig = MakeRingRig(6, 5.0, 2.5, 800, 600, 70.0, kDistortion);
  const Camera& truth = rig.cameras[0];
  BoardSpec board;
  std::string error;
  ASSERT_TRUE(ParseBoardSpec("checkerboard:9x6:40", &board, &error));
  const auto poses = testing::SpreadBoardPoses(truth, board, 16, 0.9, 1.6, 0.6);
  ASSERT_EQ(poses.size(), 16u);
  ViewCollector views(board);
  for (size_t i = 0; i < poses.size(); ++i) {
    cv::Mat img = RenderBoard(truth, board, poses[i], 3);
    testing::AddNoise(&img, 2.0, 100 + i);
    views.Add(img, "synthetic", static_cast<int>(i));
  }
  // A duplicate, and a blurred copy, must be rejected with reasons.
  {
    cv::Mat img = RenderBoard(truth, board, poses[0], 3);
    views.Add(img, "duplicate", 100);
    cv::Mat blurred;
    const auto T = testing::SpreadBoardPoses(truth, board, 1, 1.0, 1.0, 0.0, 99)[0];
    cv::GaussianBlur(RenderBoard(truth, board, T, 3), blurred, cv::Size(0, 0), 4.0);
    views.Add(blurred, "blurred", 101);
  }
  const IntrinsicResult r = CalibrateIntrinsics(views, "cam0");
  ASSERT_TRUE(r.ok) << r.error;
  const Intrinsics& in = r.camera.intrinsics();
  const Intrinsics& t = truth.intrinsics();
  EXPECT_NEAR(in.fx / t.fx, 1.0, 0.005);
  EXPECT_NEAR(in.fy / t.fy, 1.0, 0.005);
  EXPECT_NEAR(in.cx, t.cx, 2.0);
  EXPECT_NEAR(in.cy, t.cy, 2.0);
  EXPECT_NEAR(in.distortion[0], t.distortion[0], 0.02);
  EXPECT_LT(r.rms_px, 0.3);
  EXPECT_GE(r.views_used, 14);
  ASSERT_EQ(r.views.size(), 18u);
  EXPECT_NE(r.views[16].rejected_reason.find("duplicate"), std::string::npos) << r.views[16].rejected_reason;
  EXPECT_TRUE(r.views[17].rejected_reason.find("blurred") != std::string::npos ||
              r.views[17].rejected_reason == "no board")
      << r.views[17].rejected_reason;
  for (const auto& v : r.views) {
    if (v.used) {
      EXPECT_GT(v.rms_px, 0.0);
    }
  }
  EXPECT_GT(r.coverage_fraction, 0.5);
  // Reprojection through the calibrated model agrees with the truth over the image.
  for (double u : {50.0, 400.0, 750.0})
    for (double v : {50.0, 300.0, 550.0}) {
      const Eigen::Vector2d n = truth.PixelToNormalized({u, v});
      const Eigen::Vector2d back = r.camera.NormalizedToPixel(n);
      EXPECT_LT((back - Eigen::Vector2d(u, v)).norm(), 1.5) << u << "," << v;
    }
}

TEST(IntrinsicCalibration, OutlierViewIsRemovedAndReported) {
  const Rig rig = MakeRingRig(6, 5.0, 2.5, 800, 600, 70.0, kDistortion);
  const Camera& truth = rig.cameras[1];
  BoardSpec board;
  std::string error;
  ASSERT_TRUE(ParseBoardSpec("checkerboard:9x6:40", &board, &error));
  const auto poses = testing::SpreadBoardPoses(truth, board, 12, 0.9, 1.6, 0.6, 11);
  ViewCollector views(board);
  for (size_t i = 0; i < poses.size(); ++i) {
    BoardDetection det;
    const auto px = ProjectBoardCorners(truth, board, poses[i]);
    std::mt19937 rng(i);
    std::normal_distribution<double> noise(0, i == 5 ? 3.0 : 0.05);  // view 5 is garbage
    for (int k = 0; k < board.NumCorners(); ++k) {
      det.ids.push_back(k);
      det.pixels.push_back(px[k] + Eigen::Vector2d(noise(rng), noise(rng)));
    }
    det.source = "view" + std::to_string(i);
    det.frame_index = static_cast<int>(i);
    views.AddDetection(det, cv::Size(800, 600));
  }
  const IntrinsicResult r = CalibrateIntrinsics(views, "cam1");
  ASSERT_TRUE(r.ok) << r.error;
  EXPECT_FALSE(r.views[5].used);
  EXPECT_NE(r.views[5].rejected_reason.find("outlier"), std::string::npos);
  EXPECT_EQ(r.views_used, 11);
  EXPECT_LT(r.rms_px, 0.1);
  bool warned = false;
  for (const auto& w : r.warnings) warned |= w.find("view5") != std::string::npos;
  EXPECT_TRUE(warned);
}

TEST(IntrinsicCalibration, CoverageWarning) {
  const Rig rig = MakeRingRig();
  const Camera& truth = rig.cameras[0];
  BoardSpec board;
  std::string error;
  ASSERT_TRUE(ParseBoardSpec("checkerboard:9x6:20", &board, &error));
  // All views near the image centre.
  ViewCollector views(board);
  for (int i = 0; i < 6; ++i) {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = testing::RotXY(0.3 * std::sin(i), 0.3 * std::cos(i));
    T.translation() = Eigen::Vector3d(-0.08, -0.05, 1.5 + 0.1 * i);
    BoardDetection det;
    const auto px = ProjectBoardCorners(truth, board, T);
    for (int k = 0; k < board.NumCorners(); ++k) det.ids.push_back(k), det.pixels.push_back(px[k]);
    det.source = "v";
    views.AddDetection(det, cv::Size(800, 600));
  }
  const IntrinsicResult r = CalibrateIntrinsics(views, "c");
  ASSERT_TRUE(r.ok) << r.error;
  EXPECT_LT(r.coverage_fraction, 0.3);
  bool warned = false;
  for (const auto& w : r.warnings) warned |= w.find("cover only") != std::string::npos;
  EXPECT_TRUE(warned);
}

TEST(IntrinsicCalibration, NoBoardGivesClearError) {
  BoardSpec board;
  std::string error;
  ASSERT_TRUE(ParseBoardSpec("checkerboard:9x6:20", &board, &error));
  ViewCollector views(board);
  views.Add(cv::Mat(600, 800, CV_8U, cv::Scalar(90)), "blank.png", 0);
  const IntrinsicResult r = CalibrateIntrinsics(views, "c");
  EXPECT_FALSE(r.ok);
  EXPECT_NE(r.error.find("no usable view"), std::string::npos);
  EXPECT_EQ(r.views[0].rejected_reason, "no board");
}

TEST(IntrinsicCalibration, Charuco) {
  if (!HaveCharuco()) GTEST_SKIP() << "built without OpenCV's aruco module";
  const Rig rig = MakeRingRig(6, 5.0, 2.5, 800, 600, 70.0, kDistortion);
  const Camera& truth = rig.cameras[2];
  BoardSpec board;
  std::string error;
  ASSERT_TRUE(ParseBoardSpec("charuco:7x5:50:37", &board, &error)) << error;
  const auto poses = testing::SpreadBoardPoses(truth, board, 20, 0.9, 1.5, 0.6, 3);
  ViewCollector views(board);
  int detected = 0;
  for (size_t i = 0; i < poses.size(); ++i) {
    const cv::Mat img = RenderBoard(truth, board, poses[i], 3);
    const ViewRecord& rec = views.Add(img, "charuco", static_cast<int>(i));
    if (rec.detected) {
      ++detected;
      // Ids map to the right corners.
      const BoardDetection& det = views.kept().back();
      const auto px = ProjectBoardCorners(truth, board, poses[i]);
      double worst = 0;
      for (size_t k = 0; k < det.ids.size(); ++k) worst = std::max(worst, (det.pixels[k] - px[det.ids[k]]).norm());
      Eigen::Vector2d mean = Eigen::Vector2d::Zero();
      double ss = 0;
      for (size_t k = 0; k < det.ids.size(); ++k) mean += det.pixels[k] - px[det.ids[k]], ss += (det.pixels[k] - px[det.ids[k]]).squaredNorm();
      mean /= det.ids.size();
      EXPECT_LT(std::sqrt(ss / det.ids.size()), 1.0) << "view " << i;
      EXPECT_LT(mean.norm(), 0.15) << "view " << i;
      EXPECT_LT(worst, 2.5) << "view " << i;
    }
  }
  EXPECT_GE(detected, 16);
  const IntrinsicResult r = CalibrateIntrinsics(views, "cam2");
  ASSERT_TRUE(r.ok) << r.error;
  // ChArUco saddle points next to the markers are refined with small windows
  // and are noisier than checkerboard corners on these renders (per-view RMS
  // 0.1-0.4 px), hence looser bounds than the checkerboard test.
  EXPECT_NEAR(r.camera.intrinsics().fx / truth.intrinsics().fx, 1.0, 0.01);
  EXPECT_NEAR(r.camera.intrinsics().cx, truth.intrinsics().cx, 6.0);
  EXPECT_NEAR(r.camera.intrinsics().cy, truth.intrinsics().cy, 6.0);
  EXPECT_LT(r.rms_px, 0.5);
}

TEST(IntrinsicCalibration, OpenCvSampleStereoImages) {
  const std::string dir = "/usr/share/doc/opencv-doc/examples/data";
  if (!std::filesystem::exists(dir + "/left01.jpg"))
    GTEST_SKIP() << "opencv-doc sample images absent (apt-get install opencv-doc)";
  BoardSpec board;
  std::string error;
  ASSERT_TRUE(ParseBoardSpec("checkerboard:9x6:25", &board, &error));
  for (const char* side : {"left", "right"}) {
    ViewCollector views(board);
    for (int i = 1; i <= 14; ++i) {
      char name[64];
      std::snprintf(name, sizeof name, "%s/%s%02d.jpg", dir.c_str(), side, i);
      if (!std::filesystem::exists(name)) continue;
      views.Add(cv::imread(name, cv::IMREAD_GRAYSCALE), name, i);
    }
    const IntrinsicResult r = CalibrateIntrinsics(views, side);
    ASSERT_TRUE(r.ok) << r.error;
    EXPECT_LT(r.rms_px, 0.5) << side;
    EXPECT_GE(r.views_used, 10) << side;
    // 640x480 images, a focal length around 530 px.
    EXPECT_GT(r.camera.intrinsics().fx, 450);
    EXPECT_LT(r.camera.intrinsics().fx, 600);
  }
}

}  // namespace
}  // namespace conetrack::calib
