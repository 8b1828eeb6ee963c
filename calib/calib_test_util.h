// Test helpers for calib/ (header-only, used by *_test.cc only): synthetic
// board poses in front of a camera, rendered and detected.
#pragma once

#include <Eigen/Geometry>
#include <cmath>
#include <random>
#include <vector>

#include "calib/board.h"
#include "calib/camera.h"

namespace conetrack::calib::testing {

inline Eigen::Matrix3d RotXY(double ax, double ay, double az = 0) {
  return (Eigen::AngleAxisd(az, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(ay, Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(ax, Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

// True when every corner projects inside the image with `margin` pixels.
inline bool BoardFullyVisible(const Camera& cam, const BoardSpec& board, const Eigen::Isometry3d& cam_from_board,
                              double margin) {
  const Eigen::Isometry3d world_from_board = cam.world_from_cam() * cam_from_board;
  const double sq = board.square_m;
  for (int j = -1; j <= board.rows; ++j)
    for (int i = -1; i <= board.cols; ++i) {
      Eigen::Vector2d px;
      if (!cam.Project(world_from_board * Eigen::Vector3d(i * sq, j * sq, 0), &px)) return false;
      if (!cam.InImage(px, margin)) return false;
    }
  return true;
}

// `count` board poses (cam_from_board) spread over the image of `cam`, tilted
// up to max_tilt_rad, at depths in [near_m, far_m]. Deterministic.
inline std::vector<Eigen::Isometry3d> SpreadBoardPoses(const Camera& cam, const BoardSpec& board, int count,
                                                       double near_m, double far_m, double max_tilt_rad,
                                                       unsigned seed = 7) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> uni(0, 1);
  std::vector<Eigen::Isometry3d> poses;
  const Eigen::Vector3d board_center((board.cols - 1) * board.square_m / 2, (board.rows - 1) * board.square_m / 2, 0);
  for (int attempt = 0; attempt < 20000 && static_cast<int>(poses.size()) < count; ++attempt) {
    // Target pixel: cycle through a 3x3 grid of image regions plus jitter.
    const int cell = static_cast<int>(poses.size()) % 9;
    const double u = (0.2 + 0.3 * (cell % 3) + 0.2 * (uni(rng) - 0.5)) * cam.width();
    const double v = (0.2 + 0.3 * (cell / 3) + 0.2 * (uni(rng) - 0.5)) * cam.height();
    const Eigen::Vector2d n = cam.PixelToNormalized(Eigen::Vector2d(u, v));
    const double depth = near_m + (far_m - near_m) * uni(rng);
    const Eigen::Vector3d center_in_cam = Eigen::Vector3d(n.x(), n.y(), 1.0) * depth;
    const Eigen::Matrix3d R = RotXY(max_tilt_rad * (2 * uni(rng) - 1), max_tilt_rad * (2 * uni(rng) - 1),
                                    0.3 * (2 * uni(rng) - 1));
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = R;
    T.translation() = center_in_cam - R * board_center;
    if (BoardFullyVisible(cam, board, T, 8.0)) poses.push_back(T);
  }
  return poses;
}

// Adds zero-mean Gaussian noise of `sigma` grey levels (deterministic).
inline void AddNoise(cv::Mat* img, double sigma, unsigned seed) {
  cv::Mat noise(img->size(), CV_32F);
  cv::theRNG().state = seed;
  cv::randn(noise, 0, sigma);
  cv::Mat f;
  img->convertTo(f, CV_32F);
  f += noise;
  f.convertTo(*img, CV_8U);
}

}  // namespace conetrack::calib::testing
