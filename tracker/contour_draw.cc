#include "tracker/contour_draw.h"

#include <opencv2/imgproc.hpp>

#include <vector>

#include "tracker/extremal_contour.h"

namespace conetrack::tracker {

static void EnsureBgr(cv::Mat* image) {
  if (image->type() == CV_8UC1) cv::cvtColor(*image, *image, cv::COLOR_GRAY2BGR);
}

void DrawPredictedContours(const BodyModel& model, const KinematicsData& fk, const calib::Camera& camera,
                           cv::Mat* image, const ContourDrawOptions& o) {
  EnsureBgr(image);
  constexpr int kShift = 3;
  std::vector<cv::Point> line;
  for (int p = 0; p < model.num_parts(); ++p) {
    const Cone& cone = model.parts()[p].cone;
    const Eigen::Isometry3d T = fk.world_from_part[p] * cone.part_from_cone;
    const ContourGenerator g = SolveContourGenerator(cone, T, camera.center_in_world());
    auto draw = [&](auto point_at, int n, bool closed) {
      line.clear();
      for (int i = 0; i < n; ++i) {
        Eigen::Vector2d px;
        if (!camera.Project(point_at(i), &px)) return;
        line.emplace_back(static_cast<int>(px.x() * (1 << kShift)), static_cast<int>(px.y() * (1 << kShift)));
      }
      cv::polylines(*image, line, closed, o.contour_color, o.thickness, cv::LINE_AA, kShift);
    };
    if (g.valid) {
      const int n = std::max(2, o.points_per_ruling);
      for (int r = 0; r < 2; ++r)
        draw([&](int i) { return Eigen::Vector3d(T * cone.SurfacePoint(g.theta[r], cone.z1 + (cone.z2 - cone.z1) * i / (n - 1))); },
             n, false);
    }
    if (o.draw_caps)
      for (double z : {cone.z1, cone.z2})
        draw([&](int i) { return Eigen::Vector3d(T * cone.SurfacePoint(2 * M_PI * i / 24, z)); }, 24, true);
  }
}

void DrawObservedOutline(const cv::Mat& mask, cv::Mat* image, const ContourDrawOptions& o) {
  EnsureBgr(image);
  std::vector<std::vector<cv::Point>> contours;
  cv::findContours(mask.clone(), contours, cv::RETR_LIST, cv::CHAIN_APPROX_NONE);
  cv::drawContours(*image, contours, -1, o.outline_color, o.thickness);
}

}  // namespace conetrack::tracker
