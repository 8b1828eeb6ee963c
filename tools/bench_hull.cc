// bench_hull: the consistency ceiling of a calibrated multi-view recording
// (calibration + silhouettes), independent of any body model.
//
//   bench_hull [--data DIR] [--frames F1,F2,...] [--voxel M] [--dump DIR]
//
// For each frame: the silhouettes of every camera (tracker::BackgroundModel
// learnt from background.avi, the same segmentation as `conetrack track`), a
// visual hull carved from them (voxel centres that project inside the mask of
// EVERY camera, through the same distorted projection calib::Camera::Project
// the tracker uses), and its reprojection into every camera (each occupied
// surface voxel's centre marks its pixel; voxels finer than a pixel, 3x3 closing; tracker/hull_carve.h). Printed
// per camera:
//   IoU       reprojected hull vs the observed mask: 1 when the calibration and
//             the masks are consistent; a camera whose mask has parts that no
//             other camera confirms (a calibration error, a segmentation error
//             seen by one camera only) scores lower;
//             (also against the mask's blobs that touch the hull only);
//   rms_in    RMS distance (px) of the hull's outline pixels to the observed
//             outline (the direction of the tracker's chamfer RMS: prediction ->
//             observation): the best RMS any 3-D shape can reach;
//   rms_out   the same from the observed outline to the hull outline.
// Inputs: DIR/camN/{video,background}.avi and config.xml (Utrecht layout,
// default $CONETRACK_DATA/utrecht or ../shared/data/utrecht). Units: the
// calibration's (mm read as m / 1000), pixels.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <sstream>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "calib/rig_io.h"
#include "tracker/hull_carve.h"
#include "tracker/silhouette.h"

namespace {

using namespace conetrack;

cv::Mat Outline(const cv::Mat& mask) {  // inner boundary: mask pixels with a background 4-neighbour
  cv::Mat eroded;
  cv::erode(mask, eroded, cv::getStructuringElement(cv::MORPH_CROSS, cv::Size(3, 3)), cv::Point(-1, -1), 1,
            cv::BORDER_CONSTANT, cv::Scalar(0));
  return (mask != 0) & (eroded == 0);
}

// RMS over the outline pixels of `from` of the distance to the outline of `to`.
double OutlineRms(const cv::Mat& from, const cv::Mat& to, double* p90) {
  cv::Mat dist;
  cv::distanceTransform(Outline(to) == 0, dist, cv::DIST_L2, cv::DIST_MASK_PRECISE);
  const cv::Mat of = Outline(from);
  std::vector<double> d;
  for (int y = 0; y < of.rows; ++y)
    for (int x = 0; x < of.cols; ++x)
      if (of.at<uint8_t>(y, x)) d.push_back(dist.at<float>(y, x));
  if (d.empty()) return 0;
  double s = 0;
  for (double v : d) s += v * v;
  std::sort(d.begin(), d.end());
  *p90 = d[static_cast<size_t>(0.9 * (d.size() - 1))];
  return std::sqrt(s / d.size());
}

}  // namespace

int main(int argc, char** argv) {
  std::string data;
  if (const char* e = std::getenv("CONETRACK_DATA")) data = std::string(e) + "/utrecht";
  if (data.empty() || !std::filesystem::exists(data)) data = "../shared/data/utrecht";
  std::vector<int> frames = {0, 100, 200, 300, 400};
  double voxel = 0.005;
  std::string dump;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--data" && i + 1 < argc) data = argv[++i];
    else if (a == "--voxel" && i + 1 < argc) voxel = std::atof(argv[++i]);
    else if (a == "--dump" && i + 1 < argc) dump = argv[++i];
    else if (a == "--frames" && i + 1 < argc) {
      frames.clear();
      std::stringstream ss(argv[++i]);
      for (std::string t; std::getline(ss, t, ',');) frames.push_back(std::atoi(t.c_str()));
    } else {
      std::fprintf(stderr, "usage: bench_hull [--data DIR] [--frames F1,F2,...] [--voxel M] [--dump DIR]\n");
      return 2;
    }
  }
  if (!std::filesystem::exists(data + "/cam1/config.xml")) {
    std::fprintf(stderr, "bench_hull: %s/cam1/config.xml not found (give --data DIR)\n", data.c_str());
    return 1;
  }
  if (!(voxel > 0)) {
    std::fprintf(stderr, "bench_hull: --voxel must be > 0\n");
    return 2;
  }
  std::vector<std::string> calibs;
  int n = 0;
  while (std::filesystem::exists(data + "/cam" + std::to_string(n + 1) + "/config.xml"))
    calibs.push_back(data + "/cam" + std::to_string(++n) + "/config.xml");
  const calib::Rig rig = calib::LoadRig(calibs);
  std::vector<tracker::BackgroundModel> bg(n);
  std::vector<cv::VideoCapture> vids;
  for (int c = 0; c < n; ++c) {
    cv::VideoCapture cap(data + "/cam" + std::to_string(c + 1) + "/background.avi");
    for (cv::Mat f; cap.read(f) && !f.empty();) bg[c].AddFrame(f);
    bg[c].Finish();
    vids.emplace_back(data + "/cam" + std::to_string(c + 1) + "/video.avi");
  }
  std::sort(frames.begin(), frames.end());
  if (!dump.empty()) std::filesystem::create_directories(dump);
  std::vector<std::vector<double>> iou(n), iou_t(n), rin(n), rout(n);
  int next = 0;
  std::printf("voxel %.4f m (calibration units); per frame and camera: IoU, rms_in px (p90), rms_out px (p90)\n",
              voxel);
  for (int f = 0; next < static_cast<int>(frames.size()); ++f) {
    std::vector<cv::Mat> img(n), masks(n);
    bool ok = true;
    for (int c = 0; c < n; ++c) ok = ok && vids[c].read(img[c]) && !img[c].empty();
    if (!ok) break;
    if (f != frames[next]) continue;
    ++next;
    for (int c = 0; c < n; ++c) bg[c].Segment(img[c], &masks[c]);
    const auto t0 = std::chrono::steady_clock::now();
    // Coarse carve over a large box around the world origin, then fine inside the occupied box.
    tracker::VoxelHull coarse = tracker::CarveVisualHull(rig, masks, Eigen::Vector3d(-4, -4, -4), Eigen::Vector3d(4, 4, 4), 0.05);
    Eigen::Vector3d lo, hi;
    if (!coarse.Bounds(&lo, &hi)) {
      std::printf("frame %d: empty hull\n", f);
      continue;
    }
    lo -= Eigen::Vector3d::Constant(0.1);
    hi += Eigen::Vector3d::Constant(0.1);
    const tracker::VoxelHull g = tracker::CarveVisualHull(rig, masks, lo, hi, voxel);
    const size_t occupied = g.Occupied();
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    std::printf("frame %d: hull box (%.2f %.2f %.2f)-(%.2f %.2f %.2f), %zu voxels, %.0f ms\n", f, lo.x(), lo.y(),
                lo.z(), hi.x(), hi.y(), hi.z(), occupied, ms);
    for (int c = 0; c < n; ++c) {
      const cv::Mat rep = tracker::ReprojectVisualHull(g, rig.cameras[c]);
      // The mask's blobs that touch the hull (drops objects seen by this camera alone, e.g. a leaning board).
      cv::Mat labels, stats, cents, touched = cv::Mat::zeros(masks[c].size(), CV_8UC1);
      const int nl = cv::connectedComponentsWithStats(masks[c], labels, stats, cents, 8, CV_32S);
      for (int l = 1; l < nl; ++l)
        if (cv::countNonZero((labels == l) & rep) > 0) touched.setTo(255, labels == l);
      const double i = tracker::MaskIoU(rep, masks[c]);
      const double it = tracker::MaskIoU(rep, touched);
      iou_t[c].push_back(it);
      double p_in = 0, p_out = 0;
      const double a = OutlineRms(rep, masks[c], &p_in), b = OutlineRms(masks[c], rep, &p_out);
      iou[c].push_back(i);
      rin[c].push_back(a);
      rout[c].push_back(b);
      std::printf("  %s: IoU %.3f (touching blobs %.3f)  rms_in %.2f (%.1f)  rms_out %.2f (%.1f)  mask %d px, hull %d px\n",
                  rig.cameras[c].name().c_str(), i, it, a, p_in, b, p_out, cv::countNonZero(masks[c]),
                  cv::countNonZero(rep));
      if (!dump.empty()) {
        cv::Mat vis = img[c].clone();
        std::vector<std::vector<cv::Point>> cs;
        cv::findContours(masks[c].clone(), cs, cv::RETR_LIST, cv::CHAIN_APPROX_NONE);
        cv::drawContours(vis, cs, -1, cv::Scalar(0, 255, 0), 1);
        cs.clear();
        cv::findContours(rep.clone(), cs, cv::RETR_LIST, cv::CHAIN_APPROX_NONE);
        cv::drawContours(vis, cs, -1, cv::Scalar(0, 0, 255), 1);
        cv::imwrite(dump + "/hull_f" + std::to_string(f) + "_" + rig.cameras[c].name() + ".png", vis);
      }
    }
  }
  std::printf("mean over frames:\n");
  for (int c = 0; c < n; ++c) {
    auto mean = [](const std::vector<double>& v) {
      double s = 0;
      for (double x : v) s += x;
      return v.empty() ? 0 : s / v.size();
    };
    std::printf("  %s: IoU %.3f (touching blobs %.3f)  rms_in %.2f px  rms_out %.2f px\n",
                rig.cameras[c].name().c_str(), mean(iou[c]), mean(iou_t[c]), mean(rin[c]), mean(rout[c]));
  }
  return 0;
}
