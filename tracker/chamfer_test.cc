#include "tracker/chamfer.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>
#include <algorithm>
#include <cstring>
#include <random>

#include "calib/synthetic_rig.h"
#include "tracker/motion.h"
#include "tracker/pose_jacobian_check.h"
#include "tracker/render.h"
#include "tracker/solver.h"

namespace conetrack::tracker {
namespace {

TEST(Chamfer, BilinearGradientMatchesFiniteDifferences) {
  std::mt19937 rng(5);
  cv::Mat img(20, 30, CV_32FC1);
  cv::randu(img, -5, 5);
  std::uniform_real_distribution<double> ux(0.01, 28.0), uy(0.01, 18.0);
  for (int t = 0; t < 500; ++t) {
    double x = ux(rng), y = uy(rng);
    // Keep away from cell edges, where the piecewise-bilinear surface has kinks.
    if (std::abs(x - std::round(x)) < 1e-3 || std::abs(y - std::round(y)) < 1e-3) continue;
    Eigen::Vector2d g;
    BilinearWithGradient(img, x, y, &g);
    const double e = 1e-6;
    Eigen::Vector2d fd;
    fd[0] = (BilinearWithGradient(img, x + e, y, nullptr) - BilinearWithGradient(img, x - e, y, nullptr)) / (2 * e);
    fd[1] = (BilinearWithGradient(img, x, y + e, nullptr) - BilinearWithGradient(img, x, y - e, nullptr)) / (2 * e);
    EXPECT_LT((g - fd).norm(), 1e-6 * std::max(1.0, fd.norm())) << x << " " << y;
  }
  // Interpolation reproduces the pixels and the paper's convention (x = column, y = row).
  EXPECT_FLOAT_EQ(BilinearWithGradient(img, 7, 3, nullptr), img.at<float>(3, 7));
}

TEST(Chamfer, PrintedGradientFormulaIsWrong) {
  // Eq. 59's printed dD/dx2 = (r1-1)(C10 + C00) + r1 (C11 + C01) disagrees with the derivative.
  cv::Mat img = (cv::Mat_<float>(2, 3) << 1, 4, 0, 2, 9, 0);
  Eigen::Vector2d g;
  const double x = 0.3, y = 0.6;
  BilinearWithGradient(img, x, y, &g);
  const double c00 = 1, c10 = 4, c01 = 2, c11 = 9, r1 = 0.3;
  const double printed = (r1 - 1) * (c10 + c00) + r1 * (c11 + c01);
  const double e = 1e-6;
  const double fd = (BilinearWithGradient(img, x, y + e, nullptr) - BilinearWithGradient(img, x, y - e, nullptr)) / (2 * e);
  EXPECT_NEAR(g[1], fd, 1e-8);
  EXPECT_GT(std::abs(printed - fd), 1.0);
}

cv::Mat Disc(int w, int h, double cx, double cy, double R) {
  cv::Mat m(h, w, CV_8UC1);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) m.at<unsigned char>(y, x) = std::hypot(x - cx, y - cy) < R ? 255 : 0;
  return m;
}

TEST(Chamfer, SignedDistanceCrossesZeroOnTheEdge) {
  const double cx = 100.3, cy = 80.7, R = 40.2;
  const cv::Mat mask = Disc(200, 160, cx, cy, R);
  DistanceImage di;
  di.Compute(mask, cv::Rect(), true);
  DistanceImage du;
  du.Compute(mask, cv::Rect(), false);
  double worst = 0, mean_along = 0;
  int n_along = 0;
  for (int k = 0; k < 360; ++k) {
    const double a = k * M_PI / 180;
    for (double off : {-6.0, -2.0, -0.5, 0.0, 0.5, 2.0, 6.0}) {
      const double x = cx + (R + off) * std::cos(a), y = cy + (R + off) * std::sin(a);
      double d;
      Eigen::Vector2d g;
      ASSERT_TRUE(di.Lookup(x, y, &d, &g));
      worst = std::max(worst, std::abs(d - off));
      if (std::abs(off) >= 2) {
        // The gradient points away from the disc (outwards); a digital outline bends it locally.
        const double along = g.dot(Eigen::Vector2d(std::cos(a), std::sin(a)));
        EXPECT_GT(along, 0.5);
        mean_along += along, ++n_along;
      }
      double du_v;
      du.Lookup(x, y, &du_v, &g);
      EXPECT_GE(du_v, 0.0);
    }
  }
  EXPECT_LT(worst, 0.75);
  EXPECT_GT(mean_along / n_along, 0.9);  // pixel-quantised edge, 5x5 chamfer mask
}

TEST(Chamfer, RegionOfInterestMatchesFullImage) {
  const cv::Mat mask = Disc(400, 300, 200, 150, 50);
  DistanceImage full, roi;
  full.Compute(mask, cv::Rect(), true);
  roi.Compute(mask, cv::Rect(120, 70, 160, 160), true);
  double a, b;
  Eigen::Vector2d ga, gb;
  for (double x = 125; x < 275; x += 3.3)
    for (double y = 75; y < 225; y += 2.9) {
      ASSERT_TRUE(roi.Lookup(x, y, &b, &gb));
      full.Lookup(x, y, &a, &ga);
      // Inside the disc and near it the nearest outline pixel lies in the ROI: identical values.
      if (std::hypot(x - 200, y - 150) < 75) {
        EXPECT_NEAR(a, b, 1e-5) << x << " " << y;
      }
    }
  EXPECT_FALSE(roi.Lookup(10, 10, &b, &gb));
  EXPECT_EQ(b, roi.outside_value);
  EXPECT_EQ(gb.norm(), 0.0);
}

// The outline (the zero pixels of outline()) is the set of mask pixels with a background 4-neighbour, a pixel
// beyond the image counting as background and one beyond the ROI read from the mask; any non-zero value is
// foreground. Random masks, ROIs inside the image and touching each of its borders.
TEST(Chamfer, OutlineIsTheMaskPixelsWithABackgroundNeighbour) {
  std::mt19937 rng(3);
  std::uniform_int_distribution<int> value(0, 3);
  for (int trial = 0; trial < 40; ++trial) {
    const int W = 20 + static_cast<int>(rng() % 40), H = 20 + static_cast<int>(rng() % 40);
    cv::Mat mask(H, W, CV_8UC1);
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) mask.at<unsigned char>(y, x) = value(rng) == 0 ? 0 : 1 + rng() % 255;
    const int x0 = trial % 4 == 0 ? 0 : static_cast<int>(rng() % (W / 2));
    const int y0 = trial % 4 == 1 ? 0 : static_cast<int>(rng() % (H / 2));
    const int x1 = trial % 4 == 2 ? W : x0 + 2 + static_cast<int>(rng() % (W - x0 - 1));
    const int y1 = trial % 4 == 3 ? H : y0 + 2 + static_cast<int>(rng() % (H - y0 - 1));
    const cv::Rect roi(x0, y0, std::min(x1, W) - x0, std::min(y1, H) - y0);
    DistanceImage di;
    di.Compute(mask, roi, true);
    auto fg = [&](int x, int y) { return x >= 0 && y >= 0 && x < W && y < H && mask.at<unsigned char>(y, x) != 0; };
    for (int y = 0; y < roi.height; ++y)
      for (int x = 0; x < roi.width; ++x) {
        const int gx = roi.x + x, gy = roi.y + y;
        const bool on = fg(gx, gy) && !(fg(gx - 1, gy) && fg(gx + 1, gy) && fg(gx, gy - 1) && fg(gx, gy + 1));
        ASSERT_EQ(di.outline().at<unsigned char>(y, x), on ? 0 : 255)
            << "trial " << trial << " roi " << roi << " pixel " << gx << " " << gy;
      }
  }
}

// The on-demand distances against the transform they replace: the outline() image through
// cv::distanceTransform(DIST_L2, DIST_MASK_PRECISE), then the signed shift. Random masks (blobs and speckle),
// random ROIs, both modes; lookups at random points in random order first (the cache filled on demand), then the
// whole image. Every value and gradient must be equal bit for bit.
TEST(Chamfer, OnDemandDistancesEqualOpenCvBitForBit) {
  std::mt19937 rng(11);
  long checked = 0;
  for (int trial = 0; trial < 60; ++trial) {
    const int W = 8 + static_cast<int>(rng() % 300), H = 8 + static_cast<int>(rng() % 300);
    cv::Mat mask = cv::Mat::zeros(H, W, CV_8UC1);
    const int blobs = 1 + static_cast<int>(rng() % 6);
    for (int b = 0; b < blobs; ++b)
      cv::ellipse(mask, cv::Point(static_cast<int>(rng() % W), static_cast<int>(rng() % H)),
                  cv::Size(1 + static_cast<int>(rng() % (W / 2)), 1 + static_cast<int>(rng() % (H / 2))),
                  static_cast<double>(rng() % 180), 0, 360, cv::Scalar(255), cv::FILLED);
    if (trial % 3 == 0)
      for (int k = 0; k < W * H / 50; ++k) mask.at<unsigned char>(rng() % H, rng() % W) ^= 255;
    const int x0 = static_cast<int>(rng() % (W / 2)), y0 = static_cast<int>(rng() % (H / 2));
    const cv::Rect roi = trial % 5 == 0 ? cv::Rect(0, 0, W, H)
                                        : cv::Rect(x0, y0, 2 + static_cast<int>(rng() % (W - x0 - 1)),
                                                   2 + static_cast<int>(rng() % (H - y0 - 1)));
    const bool signed_distance = trial % 2 == 0;
    DistanceImage di;
    di.Compute(mask, roi, signed_distance);
    if (cv::countNonZero(di.outline() == 0) == 0) continue;  // no outline: the far-everywhere case, tested below
    cv::Mat reference;
    cv::distanceTransform(di.outline(), reference, cv::DIST_L2, cv::DIST_MASK_PRECISE, CV_32F);
    if (signed_distance)
      for (int y = 0; y < roi.height; ++y)
        for (int x = 0; x < roi.width; ++x) {
          float& d = reference.at<float>(y, x);
          d = mask.at<unsigned char>(roi.y + y, roi.x + x) ? -(d + 0.5f) : d - 0.5f;
        }
    std::uniform_real_distribution<double> ux(roi.x, roi.x + roi.width - 1), uy(roi.y, roi.y + roi.height - 1);
    for (int k = 0; k < 300; ++k) {
      const double x = k % 7 == 0 ? std::floor(ux(rng)) : ux(rng), y = k % 5 == 0 ? std::floor(uy(rng)) : uy(rng);
      if (!(x - roi.x < roi.width - 1 && y - roi.y < roi.height - 1)) continue;
      double d;
      Eigen::Vector2d g, gr;
      ASSERT_TRUE(di.Lookup(x, y, &d, &g));
      const double dr = BilinearWithGradient(reference, x - roi.x, y - roi.y, &gr);
      ASSERT_EQ(d, dr) << "trial " << trial << " at " << x << " " << y;
      ASSERT_EQ(g, gr) << "trial " << trial << " at " << x << " " << y;
      ++checked;
    }
    EXPECT_LE(di.computed_pixels(), 4 * 300);
    const cv::Mat& full = di.distance();
    ASSERT_EQ(full.size(), reference.size());
    EXPECT_EQ(di.computed_pixels(), roi.area()) << "trial " << trial;
    for (int y = 0; y < roi.height; ++y)
      ASSERT_EQ(0, std::memcmp(full.ptr<float>(y), reference.ptr<float>(y), sizeof(float) * roi.width))
          << "trial " << trial << " row " << y << " roi " << roi;
  }
  EXPECT_GT(checked, 10000);
}

TEST(Chamfer, EmptyMaskIsFarEverywhere) {
  cv::Mat mask = cv::Mat::zeros(50, 60, CV_8UC1);
  DistanceImage di;
  di.Compute(mask, cv::Rect(), true);
  double d;
  Eigen::Vector2d g;
  di.Lookup(20, 20, &d, &g);
  EXPECT_GE(d, 100.0);
}

// The chamfer residual's full gradient dD_j/dPhi = dD/dx J_I (A + B) J_H (eq. 55, 61) against central
// differences of D_j over the 54 parameters, at poses of the built-in motion seen by the 6-camera ring with lens
// distortion. The distance image is only piecewise bilinear, so the rare rows whose point crosses a cell edge
// within the step are excluded by looking at the 99th percentile of the relative row error.
TEST(Chamfer, ResidualJacobianMatchesFiniteDifferences) {
  const BodyModel model = BodyModel::DefaultAdult();
  const calib::Rig rig = calib::MakeRingRig(6, 5.0, 2.5, 800, 600, 70.0, {-0.1, 0.03, 0.001, -0.0005, 0, 0, 0, 0});
  const Motion motion = BuiltinMotion(model, 30, 400);
  ContourFitProblem problem(model, rig);
  std::vector<DistanceImage> images(rig.cameras.size());
  problem.SetDistanceImages(&images);
  KinematicsData fk(model);
  std::vector<double> rel;
  const int n = model.num_params();
  for (int f : {60, 250, 380}) {
    ForwardKinematics(model, motion.poses[f], &fk, false);
    cv::Mat mask;
    for (size_t c = 0; c < rig.cameras.size(); ++c) {
      RenderSilhouette(model, fk, rig.cameras[c], &mask);
      images[c].Compute(mask, cv::Rect(), true);
    }
    Pose pose = motion.poses[f];
    pose.Plus(Eigen::VectorXd::Constant(n, 0.015));  // off the optimum
    problem.UpdateVisibility(pose);
    const std::vector<double> frame_rel = RelativeJacobianErrors(
        pose, [&](const Pose& q, Eigen::VectorXd* r, Eigen::MatrixXd* J, std::vector<char>* valid) {
          problem.Residuals(q, r, J, valid);
        });
    rel.insert(rel.end(), frame_rel.begin(), frame_rel.end());
  }
  ASSERT_GT(rel.size(), 2000u);
  std::sort(rel.begin(), rel.end());
  const double median = rel[rel.size() / 2], p99 = rel[rel.size() * 99 / 100];
  std::printf("dD/dPhi vs central differences: median %.1e, 99th percentile %.1e over %zu rows\n", median, p99,
              rel.size());
  EXPECT_LT(median, 1e-6);
  EXPECT_LT(p99, 1e-6);
}

}  // namespace
}  // namespace conetrack::tracker
