// bench_render: cost of RenderSilhouette for the default six-camera ring rig
// (800x600) over the built-in motion. Prints ms per camera and per frame set.
#include <chrono>
#include <cstdio>

#include "calib/synthetic_rig.h"
#include "tracker/motion.h"
#include "tracker/render.h"

using namespace conetrack;

int main() {
  const tracker::BodyModel model = tracker::BodyModel::DefaultAdult();
  const calib::Rig rig = calib::MakeRingRig();
  const calib::Rig rig_distorted = calib::MakeRingRig(6, 5.0, 2.5, 800, 600, 70.0, {-0.2, 0.05, 0.001, -0.001, 0, 0, 0, 0});
  const tracker::Motion motion = tracker::BuiltinMotion(model, 30, 300);
  tracker::KinematicsData fk(model);
  cv::Mat mask, labels;
  for (const auto* r : {&rig, &rig_distorted}) {
    double ms = 0, ms_labels = 0;
    long pixels = 0;
    int n = 0;
    for (const auto& pose : motion.poses) {
      tracker::ForwardKinematics(model, pose, &fk);
      for (const auto& cam : r->cameras) {
        const auto t0 = std::chrono::steady_clock::now();
        tracker::RenderSilhouette(model, fk, cam, &mask);
        const auto t1 = std::chrono::steady_clock::now();
        tracker::RenderPartLabels(model, fk, cam, &labels);
        const auto t2 = std::chrono::steady_clock::now();
        ms += std::chrono::duration<double, std::milli>(t1 - t0).count();
        ms_labels += std::chrono::duration<double, std::milli>(t2 - t1).count();
        pixels += cv::countNonZero(mask);
        ++n;
      }
    }
    std::printf("%s rig: RenderSilhouette %.3f ms/camera (%.2f ms per 6-camera frame set), "
                "RenderPartLabels %.3f ms/camera, mean silhouette area %.0f px, %d renders\n",
                r == &rig ? "undistorted" : "distorted", ms / n, 6 * ms / n, ms_labels / n,
                static_cast<double>(pixels) / n, n);
  }
  return 0;
}
