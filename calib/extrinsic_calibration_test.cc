#include "calib/extrinsic_calibration.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <random>

#include "calib/calib_test_util.h"
#include "calib/intrinsic_calibration.h"
#include "calib/synthetic_rig.h"

namespace conetrack::calib {
namespace {

const std::array<double, 8> kDistortion{-0.18, 0.045, 0.0008, -0.0005, 0, 0, 0, 0};

// Board placements around the capture volume: world_from_board.
std::vector<Eigen::Isometry3d> BoardPlacements(const BoardSpec& board, int count, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> uni(0, 1);
  std::vector<Eigen::Isometry3d> out;
  const Eigen::Vector3d center_in_board((board.cols - 1) * board.square_m / 2, (board.rows - 1) * board.square_m / 2, 0);
  for (int i = 0; i < count; ++i) {
    const Eigen::Vector3d center(1.5 * (2 * uni(rng) - 1), 1.5 * (2 * uni(rng) - 1), 0.6 + 1.2 * uni(rng));
    // Board normal (-Z of the board faces the cameras it is shown to): towards a random azimuth.
    const double az = 2 * M_PI * uni(rng);
    const double tilt = 0.5 * (2 * uni(rng) - 1);
    const Eigen::Vector3d towards(std::cos(az) * std::cos(tilt), std::sin(az) * std::cos(tilt), std::sin(tilt) + 0.2);
    const Eigen::Vector3d z = -towards.normalized();  // board z points away from the viewers
    Eigen::Vector3d x = Eigen::Vector3d::UnitZ().cross(z).normalized();
    const double roll = 0.4 * (2 * uni(rng) - 1);
    x = Eigen::AngleAxisd(roll, z) * x;
    const Eigen::Vector3d y = z.cross(x);
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear().col(0) = x;
    T.linear().col(1) = y;
    T.linear().col(2) = z;
    T.translation() = center - T.linear() * center_in_board;
    out.push_back(T);
  }
  return out;
}

// Board placements between neighbouring ring cameras (about 3.6 m from
// both), facing outwards so that the two see it at about 30 degrees:
// `per_pair` placements per pair, with jittered height, tilt and roll.
std::vector<Eigen::Isometry3d> PairPlacements(const BoardSpec& board, int num_cameras, int per_pair, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> uni(-1, 1);
  std::vector<Eigen::Isometry3d> out;
  const Eigen::Vector3d center_in_board((board.cols - 1) * board.square_m / 2, (board.rows - 1) * board.square_m / 2, 0);
  for (int i = 0; i < num_cameras; ++i)
    for (int k = 0; k < per_pair; ++k) {
      const double az = 2 * M_PI * (i + 0.5 + 0.08 * uni(rng)) / num_cameras;
      const Eigen::Vector3d center(2.0 * std::cos(az), 2.0 * std::sin(az), 1.2 + 0.3 * uni(rng));
      const Eigen::Vector3d towards(std::cos(az), std::sin(az), 0.3 + 0.15 * uni(rng));
      const Eigen::Vector3d z = -towards.normalized();
      Eigen::Vector3d x = Eigen::Vector3d::UnitZ().cross(z).normalized();
      x = Eigen::AngleAxisd(0.5 * uni(rng), z) * x;
      Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
      T.linear().col(0) = x;
      T.linear().col(1) = z.cross(x);
      T.linear().col(2) = z;
      T.translation() = center - T.linear() * center_in_board;
      out.push_back(T);
    }
  return out;
}

// Board front-facing and fully inside the image.
bool Sees(const Camera& cam, const BoardSpec& board, const Eigen::Isometry3d& world_from_board) {
  const Eigen::Isometry3d cam_from_board = cam.cam_from_world() * world_from_board;
  const Eigen::Vector3d normal_in_cam = cam_from_board.linear().col(2);
  const Eigen::Vector3d center = cam_from_board * Eigen::Vector3d(board.cols * board.square_m / 2, board.rows * board.square_m / 2, 0);
  if (normal_in_cam.dot(center.normalized()) < 0.35) return false;  // seen too obliquely or from behind
  return testing::BoardFullyVisible(cam, board, cam_from_board, 10.0);
}

double RotationAngle(const Camera& a, const Camera& b) {
  const Eigen::Matrix3d d = a.cam_from_world().linear() * b.cam_from_world().linear().transpose();
  return std::acos(std::clamp((d.trace() - 1) / 2, -1.0, 1.0)) * 180 / M_PI;
}

double CenterError(const Rig& est, const Rig& truth) {
  double worst = 0;
  for (const Camera& c : est.cameras) {
    const int j = truth.IndexOf(c.name());
    worst = std::max(worst, (c.center_in_world() - truth.cameras[j].center_in_world()).norm());
  }
  return worst;
}

// Renders the board for every camera that sees it and detects it (sector
// detector: predictable time on renders where the classic one gives up slowly).
std::vector<std::vector<BoardDetection>> RenderAndDetect(const Rig& truth, const BoardSpec& board,
                                                         const std::vector<Eigen::Isometry3d>& placements,
                                                         int* rendered) {
  std::vector<std::vector<BoardDetection>> dets(truth.cameras.size());
  DetectOptions dopt;
  dopt.sector_only = true;
  *rendered = 0;
  for (size_t f = 0; f < placements.size(); ++f) {
    for (size_t c = 0; c < truth.cameras.size(); ++c) {
      const Camera& cam = truth.cameras[c];
      const bool floor = f == 0;
      if (floor ? !testing::BoardFullyVisible(cam, board, cam.cam_from_world() * placements[f], 10.0)
                : !Sees(cam, board, placements[f]))
        continue;
      cv::Mat img = RenderBoard(cam, board, cam.cam_from_world() * placements[f], 3);
      testing::AddNoise(&img, 1.5, 1000 * f + c);
      ++*rendered;
      auto det = DetectBoard(img, board, dopt);
      if (!det) continue;
      det->frame_index = static_cast<int>(f);
      dets[c].push_back(*det);
    }
  }
  return dets;
}

TEST(ExtrinsicCalibration, RenderedSixCameraRing) {
  const Rig truth = MakeRingRig(6, 5.0, 2.5, 800, 600, 70.0, kDistortion);
  BoardSpec board;
  std::string error;
  // 8x6 inner corners (9x7 squares): half-turn symmetric, as the Utrecht board,
  // so the corner-order ambiguity is exercised.
  ASSERT_TRUE(ParseBoardSpec("checkerboard:8x6:200", &board, &error));
  // Frame 0: the board flat on the floor at the world origin, axes along the world's.
  // Board Z points away from the cameras that see it, i.e. down on the floor.
  Eigen::Isometry3d floor_board = Eigen::Isometry3d::Identity();
  floor_board.linear() = Eigen::Vector3d(1, -1, -1).asDiagonal();
  std::vector<Eigen::Isometry3d> placements = {floor_board};
  for (const auto& T : PairPlacements(board, 6, 2, 5)) placements.push_back(T);
  int rendered = 0;
  const auto dets = RenderAndDetect(truth, board, placements, &rendered);
  ASSERT_GT(rendered, 25);
  int detected = 0;
  for (int c = 0; c < 6; ++c) {
    EXPECT_GE(dets[c].size(), 3u) << "camera " << c;
    detected += static_cast<int>(dets[c].size());
  }
  EXPECT_GE(detected, rendered * 9 / 10);
  ExtrinsicOptions opt;
  opt.world_frame_index = 0;
  ExtrinsicResult r = CalibrateExtrinsics(truth.cameras, board, dets, opt);
  ASSERT_TRUE(r.ok) << r.error;
  ASSERT_EQ(r.rig.cameras.size(), 6u);
  EXPECT_TRUE(r.disconnected.empty());
  EXPECT_LT(r.rms_px, 0.3);
  // The world frame is the floor board: it coincides with the truth's world.
  Rig aligned = r.rig;
  AlignmentReport rep;
  ASSERT_TRUE(AlignRigToReference(&aligned, truth, false, &rep, &error)) << error;
  std::printf("camera centre error: %.2f mm (world frame from the floor board), %.2f mm after rigid alignment; "
              "rms %.3f px over %zu views\n",
              1000 * CenterError(r.rig, truth), 1000 * CenterError(aligned, truth), r.rms_px, r.views.size());
  // The rig's shape: camera centres within 5 mm (issue 4).
  EXPECT_LT(CenterError(aligned, truth), 0.005) << "centre error after rigid alignment";
  // The world frame from one oblique board on the floor, 5.6 m from the
  // cameras (squares about 9 px wide in the images): its orientation error
  // (about 1 mrad) adds a few millimetres at the cameras.
  EXPECT_LT(CenterError(r.rig, truth), 0.010) << "centre error (world frame from the floor board)";
  for (int c = 0; c < 6; ++c) {
    EXPECT_LT(RotationAngle(r.rig.cameras[c], truth.cameras[c]), 0.1) << c;
    EXPECT_GT(r.camera_views[c], 0);
    EXPECT_LT(r.camera_rms_px[c], 0.3);
  }

}

// Projected corners with noise (no rendering): fast fixtures for the
// bookkeeping tests.
BoardDetection ProjectedDetection(const Camera& cam, const BoardSpec& board, const Eigen::Isometry3d& world_from_board,
                                  int frame, std::mt19937* rng) {
  std::normal_distribution<double> noise(0, 0.1);
  BoardDetection d;
  d.frame_index = frame;
  const auto px = ProjectBoardCorners(cam, board, cam.cam_from_world() * world_from_board);
  for (int k = 0; k < board.NumCorners(); ++k) {
    d.ids.push_back(k);
    d.pixels.push_back(px[k] + Eigen::Vector2d(noise(*rng), noise(*rng)));
  }
  return d;
}

TEST(ExtrinsicCalibration, CameraNeverSeenWithOthersIsReported) {
  const Rig truth = MakeRingRig(6, 5.0, 2.5, 800, 600, 70.0, kDistortion);
  BoardSpec board;
  std::string error;
  ASSERT_TRUE(ParseBoardSpec("checkerboard:9x6:100", &board, &error));
  std::mt19937 rng(3);
  std::vector<std::vector<BoardDetection>> dets(6);
  const auto placements = BoardPlacements(board, 60, 11);
  // cam3 sees the board, but never in a frame where another camera does
  // (as if its video were not synchronised: its frame numbers are shifted).
  int cam3_views = 0;
  for (size_t f = 0; f < placements.size(); ++f)
    for (int c = 0; c < 6; ++c) {
      if (!Sees(truth.cameras[c], board, placements[f])) continue;
      const int frame = c == 3 ? 1000 + static_cast<int>(f) : static_cast<int>(f);
      dets[c].push_back(ProjectedDetection(truth.cameras[c], board, placements[f], frame, &rng));
      cam3_views += c == 3;
    }
  ASSERT_GT(cam3_views, 0);
  ExtrinsicResult r = CalibrateExtrinsics(truth.cameras, board, dets, {});
  ASSERT_TRUE(r.ok) << r.error;
  EXPECT_EQ(r.rig.cameras.size(), 5u);
  EXPECT_EQ(r.rig_index[3], -1);
  ASSERT_EQ(r.disconnected.size(), 1u);
  EXPECT_NE(r.disconnected[0].find("cam3"), std::string::npos) << r.disconnected[0];
  EXPECT_NE(r.disconnected[0].find("never saw the board in the same frame"), std::string::npos)
      << r.disconnected[0];
  bool warned = false;
  for (const auto& w : r.warnings) warned |= w.find("cam3") != std::string::npos;
  EXPECT_TRUE(warned);
  EXPECT_LT(r.rms_px, 0.3);
}

TEST(ExtrinsicCalibration, RefinesRoughIntrinsics) {
  // Projected corners (noise 0.1 px) of many placements; intrinsics start 1 %
  // off in focal length and 4 px off in the principal point.
  const Rig truth = MakeRingRig(6, 5.0, 2.5, 800, 600, 70.0, kDistortion);
  BoardSpec board;
  std::string error;
  ASSERT_TRUE(ParseBoardSpec("checkerboard:9x6:150", &board, &error));
  std::mt19937 rng(5);
  std::vector<std::vector<BoardDetection>> dets(6);
  Eigen::Isometry3d floor_board = Eigen::Isometry3d::Identity();
  floor_board.linear() = Eigen::Vector3d(1, -1, -1).asDiagonal();
  std::vector<Eigen::Isometry3d> placements = {floor_board};
  for (const auto& T : PairPlacements(board, 6, 4, 9)) placements.push_back(T);
  for (const auto& T : BoardPlacements(board, 40, 13)) placements.push_back(T);
  for (size_t f = 0; f < placements.size(); ++f)
    for (int c = 0; c < 6; ++c) {
      const Camera& cam = truth.cameras[c];
      if (f == 0 ? !testing::BoardFullyVisible(cam, board, cam.cam_from_world() * placements[f], 10.0)
                 : !Sees(cam, board, placements[f]))
        continue;
      dets[c].push_back(ProjectedDetection(cam, board, placements[f], static_cast<int>(f), &rng));
    }
  std::vector<Camera> rough;
  for (const Camera& cam : truth.cameras) {
    Intrinsics in = cam.intrinsics();
    in.fx *= 1.01, in.fy *= 1.01, in.cx += 4, in.cy -= 4;
    rough.emplace_back(cam.name(), cam.width(), cam.height(), in, Eigen::Isometry3d::Identity());
  }
  ExtrinsicOptions opt;
  opt.world_frame_index = 0;
  opt.refine_intrinsics = true;
  ExtrinsicResult r = CalibrateExtrinsics(rough, board, dets, opt);
  ASSERT_TRUE(r.ok) << r.error;
  ASSERT_EQ(r.rig.cameras.size(), 6u);
  std::printf("refined: rms %.3f px (initial %.3f), centre error %.2f mm\n", r.rms_px, r.initial_rms_px,
              1000 * CenterError(r.rig, truth));
  EXPECT_LT(r.rms_px, 0.3);
  EXPECT_LT(CenterError(r.rig, truth), 0.005);
  for (int c = 0; c < 6; ++c) {
    const Intrinsics& a = r.rig.cameras[c].intrinsics();
    const Intrinsics& t = truth.cameras[c].intrinsics();
    EXPECT_NEAR(a.fx / t.fx, 1.0, 0.005) << c;
    EXPECT_NEAR(a.fy / t.fy, 1.0, 0.005) << c;
    EXPECT_NEAR(a.cx, t.cx, 2.0) << c;
    EXPECT_NEAR(a.cy, t.cy, 2.0) << c;
  }
}

TEST(ExtrinsicCalibration, NoCommonViewIsAClearError) {
  const Rig truth = MakeRingRig(2, 5.0, 2.5, 800, 600, 70.0, kDistortion);
  BoardSpec board;
  std::string error;
  ASSERT_TRUE(ParseBoardSpec("checkerboard:9x6:100", &board, &error));
  std::vector<std::vector<BoardDetection>> dets(2);
  ExtrinsicResult r = CalibrateExtrinsics(truth.cameras, board, dets, {});
  EXPECT_FALSE(r.ok);
  EXPECT_NE(r.error.find("cam0=0"), std::string::npos) << r.error;
}

TEST(ExtrinsicCalibration, AlignToReferenceRig) {
  const Rig truth = MakeRingRig(6, 5.0, 2.5, 800, 600, 70.0, kDistortion);
  Rig moved = truth;
  Eigen::Isometry3d new_from_old = Eigen::Isometry3d::Identity();
  new_from_old.linear() = testing::RotXY(0.3, -0.2, 1.1);
  new_from_old.translation() = Eigen::Vector3d(0.4, -2.0, 1.0);
  for (auto& cam : moved.cameras) cam.set_cam_from_world(cam.cam_from_world() * new_from_old.inverse());
  AlignmentReport rep;
  std::string error;
  ASSERT_TRUE(AlignRigToReference(&moved, truth, false, &rep, &error)) << error;
  EXPECT_LT(rep.rms_center_m, 1e-9);
  EXPECT_LT(CenterError(moved, truth), 1e-9);
  for (int c = 0; c < 6; ++c) EXPECT_LT(RotationAngle(moved.cameras[c], truth.cameras[c]), 1e-4);
}

TEST(ExtrinsicCalibration, OpenCvSampleStereoPair) {
  const std::string dir = "/usr/share/doc/opencv-doc/examples/data";
  if (!std::filesystem::exists(dir + "/left01.jpg"))
    GTEST_SKIP() << "opencv-doc sample images absent (apt-get install opencv-doc)";
  BoardSpec board;
  std::string error;
  ASSERT_TRUE(ParseBoardSpec("checkerboard:9x6:25", &board, &error));
  std::vector<Camera> cams;
  std::vector<std::vector<BoardDetection>> dets;
  for (const char* side : {"left", "right"}) {
    ViewCollector views(board);
    for (int i = 1; i <= 14; ++i) {
      char name[128];
      std::snprintf(name, sizeof name, "%s/%s%02d.jpg", dir.c_str(), side, i);
      if (std::filesystem::exists(name)) views.Add(cv::imread(name, cv::IMREAD_GRAYSCALE), name, i);
    }
    const IntrinsicResult r = CalibrateIntrinsics(views, side);
    ASSERT_TRUE(r.ok) << r.error;
    EXPECT_LT(r.rms_px, 0.5) << side;
    cams.push_back(r.camera);
    dets.push_back(r.used_detections);
  }
  ExtrinsicOptions opt;
  ExtrinsicResult r = CalibrateExtrinsics(cams, board, dets, opt);
  ASSERT_TRUE(r.ok) << r.error;
  ASSERT_EQ(r.rig.cameras.size(), 2u);
  EXPECT_LT(r.rms_px, 0.5);
  const double baseline = (r.rig.cameras[0].center_in_world() - r.rig.cameras[1].center_in_world()).norm();
  // Reference: OpenCV's own stereoCalibrate on the same corners, intrinsics fixed.
  std::vector<std::vector<cv::Point3f>> object;
  std::vector<std::vector<cv::Point2f>> left, right;
  for (const auto& dl : dets[0])
    for (const auto& dr : dets[1]) {
      if (dl.frame_index != dr.frame_index || dl.ids != dr.ids) continue;
      object.emplace_back();
      left.emplace_back();
      right.emplace_back();
      for (size_t k = 0; k < dl.ids.size(); ++k) {
        const Eigen::Vector3d p = board.CornerInBoard(dl.ids[k]);
        object.back().emplace_back(p.x(), p.y(), p.z());
        left.back().emplace_back(dl.pixels[k].x(), dl.pixels[k].y());
        right.back().emplace_back(dr.pixels[k].x(), dr.pixels[k].y());
      }
    }
  ASSERT_GE(object.size(), 8u);
  auto K = [](const Camera& c) {
    cv::Mat k = cv::Mat::eye(3, 3, CV_64F);
    k.at<double>(0, 0) = c.intrinsics().fx, k.at<double>(1, 1) = c.intrinsics().fy;
    k.at<double>(0, 2) = c.intrinsics().cx, k.at<double>(1, 2) = c.intrinsics().cy;
    return k;
  };
  auto D = [](const Camera& c) { return cv::Mat(1, 5, CV_64F, const_cast<double*>(c.intrinsics().distortion.data())).clone(); };
  cv::Mat K0 = K(cams[0]), K1 = K(cams[1]), D0 = D(cams[0]), D1 = D(cams[1]), R, T, E, F;
  cv::stereoCalibrate(object, left, right, K0, D0, K1, D1, cv::Size(640, 480), R, T, E, F, cv::CALIB_FIX_INTRINSIC);
  const double cv_baseline = cv::norm(T);
  std::printf("stereo baseline: ours %.2f mm, cv::stereoCalibrate %.2f mm, rms %.3f px\n", baseline * 1000,
              cv_baseline * 1000, r.rms_px);
  EXPECT_NEAR(baseline, cv_baseline, 0.01 * cv_baseline);
  // The sample's cameras are a few centimetres apart, side by side.
  EXPECT_GT(baseline, 0.03);
  EXPECT_LT(baseline, 0.3);
  const Eigen::Vector3d right_in_left = r.rig.cameras[0].cam_from_world() * r.rig.cameras[1].center_in_world();
  EXPECT_GT(std::abs(right_in_left.x()), 0.9 * baseline) << "the right camera is not beside the left one";
}

}  // namespace
}  // namespace conetrack::calib
