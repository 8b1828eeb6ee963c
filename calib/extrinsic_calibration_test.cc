#include "calib/extrinsic_calibration.h"

#include <gtest/gtest.h>

#include <chrono>
#include <opencv2/imgcodecs.hpp>
#include <random>

#include "calib/calib_test_util.h"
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

TEST(ExtrinsicCalibration, RenderedSixCameraRing) {
  const Rig truth = MakeRingRig(6, 5.0, 2.5, 800, 600, 70.0, kDistortion);
  BoardSpec board;
  std::string error;
  ASSERT_TRUE(ParseBoardSpec("checkerboard:9x6:100", &board, &error));
  // Frame 0: the board flat on the floor at the world origin, axes along the world's.
  // Board Z points away from the cameras that see it, i.e. down on the floor.
  Eigen::Isometry3d floor_board = Eigen::Isometry3d::Identity();
  floor_board.linear() = Eigen::Vector3d(1, -1, -1).asDiagonal();
  std::vector<Eigen::Isometry3d> placements = {floor_board};
  for (const auto& T : BoardPlacements(board, 26, 5)) placements.push_back(T);
  std::vector<std::vector<BoardDetection>> dets(6);
  int rendered = 0;
  for (size_t f = 0; f < placements.size(); ++f) {
    for (int c = 0; c < 6; ++c) {
      const Camera& cam = truth.cameras[c];
      const bool floor = f == 0;
      if (floor ? !testing::BoardFullyVisible(cam, board, cam.cam_from_world() * placements[f], 10.0)
                : !Sees(cam, board, placements[f]))
        continue;
      auto t0 = std::chrono::steady_clock::now();
      cv::Mat img = RenderBoard(cam, board, cam.cam_from_world() * placements[f], 3);
      testing::AddNoise(&img, 1.5, 1000 * f + c);
      ++rendered;
      auto t1 = std::chrono::steady_clock::now();
      if (getenv("DUMP")) cv::imwrite("/tmp/calibwork/r_" + std::to_string(f) + "_" + std::to_string(c) + ".png", img);
      DetectOptions dopt;
      dopt.fast_check = getenv("FC") != nullptr;
      dopt.try_sector_detector = getenv("SB") != nullptr;
      dopt.upscale = getenv("UP") ? atof(getenv("UP")) : 1.0;
      auto det = DetectBoard(img, board, dopt);
      auto t2 = std::chrono::steady_clock::now();
      std::printf("f %zu c %d render %.3f detect %.3f found %d\n", f, c, std::chrono::duration<double>(t1 - t0).count(), std::chrono::duration<double>(t2 - t1).count(), det.has_value()); fflush(stdout);
      if (!det) continue;
      det->frame_index = static_cast<int>(f);
      dets[c].push_back(*det);
    }
  }
  ASSERT_GT(rendered, 40);
  for (int c = 0; c < 6; ++c) EXPECT_GE(dets[c].size(), 4u) << "camera " << c;
  ExtrinsicOptions opt;
  opt.world_frame_index = 0;
  ExtrinsicResult r = CalibrateExtrinsics(truth.cameras, board, dets, opt);
  ASSERT_TRUE(r.ok) << r.error;
  ASSERT_EQ(r.rig.cameras.size(), 6u);
  EXPECT_TRUE(r.disconnected.empty());
  EXPECT_LT(r.rms_px, 0.3);
  // The world frame is the floor board: it coincides with the truth's world.
  EXPECT_LT(CenterError(r.rig, truth), 0.005) << "centre error (world frame from the floor board)";
  for (int c = 0; c < 6; ++c) {
    EXPECT_LT(RotationAngle(r.rig.cameras[c], truth.cameras[c]), 0.1) << c;
    EXPECT_GT(r.camera_views[c], 0);
    EXPECT_LT(r.camera_rms_px[c], 0.3);
  }
}

}  // namespace
}  // namespace conetrack::calib
