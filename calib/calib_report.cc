#include "calib/calib_report.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/imgproc.hpp>

namespace conetrack::calib {
namespace {

// Maps two world coordinates (a, b) into a panel with b pointing up.
struct PanelMap {
  double a0, b0, scale;
  int px, offset_x;
  cv::Point operator()(double a, double b) const {
    return cv::Point(offset_x + static_cast<int>(std::lround(0.05 * px + (a - a0) * scale)),
                     static_cast<int>(std::lround(0.95 * px - (b - b0) * scale)));
  }
};

PanelMap FitPanel(const std::vector<Eigen::Vector2d>& pts, int px, int offset_x) {
  Eigen::Vector2d lo(1e30, 1e30), hi(-1e30, -1e30);
  for (const auto& p : pts) lo = lo.cwiseMin(p), hi = hi.cwiseMax(p);
  if (pts.empty()) lo.setZero(), hi.setOnes();
  const double extent = std::max({hi.x() - lo.x(), hi.y() - lo.y(), 1e-3});
  PanelMap m;
  m.scale = 0.9 * px / extent;
  // Centre the content in the panel.
  m.a0 = (lo.x() + hi.x()) / 2 - extent / 2;
  m.b0 = (lo.y() + hi.y()) / 2 - extent / 2;
  m.px = px;
  m.offset_x = offset_x;
  return m;
}

}  // namespace

cv::Mat DrawRigLayout(const Rig& rig, const BoardSpec& board, const std::vector<Eigen::Isometry3d>& world_from_board,
                      int panel_px) {
  cv::Mat out(panel_px, 2 * panel_px, CV_8UC3, cv::Scalar(255, 255, 255));
  const double W = (board.cols + 1) * board.square_m, H = (board.rows + 1) * board.square_m;
  const std::vector<Eigen::Vector3d> outline_in_board = {
      {-board.square_m, -board.square_m, 0}, {W - board.square_m, -board.square_m, 0},
      {W - board.square_m, H - board.square_m, 0}, {-board.square_m, H - board.square_m, 0}};
  // Extent of everything drawn.
  double axis_len = 0.3;
  std::vector<Eigen::Vector3d> all;
  for (const Camera& c : rig.cameras) all.push_back(c.center_in_world());
  for (const auto& T : world_from_board)
    for (const auto& p : outline_in_board) all.push_back(T * p);
  if (all.size() >= 2) {
    Eigen::Vector3d lo = all[0], hi = all[0];
    for (const auto& p : all) lo = lo.cwiseMin(p), hi = hi.cwiseMax(p);
    axis_len = 0.12 * (hi - lo).maxCoeff();
  }
  for (const Camera& c : rig.cameras) all.push_back(c.center_in_world() + axis_len * c.optical_axis_in_world());
  for (int panel = 0; panel < 2; ++panel) {
    // panel 0: top view (x, y); panel 1: side view (x, z).
    auto ab = [panel](const Eigen::Vector3d& p) { return Eigen::Vector2d(p.x(), panel == 0 ? p.y() : p.z()); };
    std::vector<Eigen::Vector2d> pts;
    for (const auto& p : all) pts.push_back(ab(p));
    pts.push_back(Eigen::Vector2d::Zero());
    const PanelMap m = FitPanel(pts, panel_px, panel * panel_px);
    cv::rectangle(out, cv::Rect(panel * panel_px, 0, panel_px, panel_px), cv::Scalar(180, 180, 180), 1);
    // World axes at the origin, 0.5 m.
    const cv::Point o = m(0, 0);
    cv::arrowedLine(out, o, m(0.5, 0), cv::Scalar(0, 0, 200), 2, cv::LINE_AA);
    cv::arrowedLine(out, o, m(0, 0.5), cv::Scalar(0, 160, 0), 2, cv::LINE_AA);
    cv::putText(out, "x", m(0.55, 0), cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(0, 0, 200), 1, cv::LINE_AA);
    cv::putText(out, panel == 0 ? "y" : "z", m(0, 0.55), cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(0, 160, 0), 1,
                cv::LINE_AA);
    for (const auto& T : world_from_board) {
      std::vector<cv::Point> poly;
      for (const auto& p : outline_in_board) {
        const Eigen::Vector2d q = ab(T * p);
        poly.push_back(m(q.x(), q.y()));
      }
      cv::polylines(out, poly, true, cv::Scalar(200, 120, 0), 1, cv::LINE_AA);
    }
    for (const Camera& c : rig.cameras) {
      const Eigen::Vector2d p = ab(c.center_in_world());
      const Eigen::Vector2d q = ab(c.center_in_world() + axis_len * c.optical_axis_in_world());
      cv::line(out, m(p.x(), p.y()), m(q.x(), q.y()), cv::Scalar(0, 0, 0), 2, cv::LINE_AA);
      cv::circle(out, m(p.x(), p.y()), 5, cv::Scalar(0, 0, 255), cv::FILLED, cv::LINE_AA);
      cv::putText(out, c.name(), m(p.x(), p.y()) + cv::Point(7, -7), cv::FONT_HERSHEY_SIMPLEX, 0.5,
                  cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
    }
    char title[128];
    std::snprintf(title, sizeof title, "%s (metres; 0.5 m axes at the world origin)",
                  panel == 0 ? "top view: x right, y up" : "side view: x right, z up");
    cv::putText(out, title, cv::Point(panel * panel_px + 8, 18), cv::FONT_HERSHEY_SIMPLEX, 0.45,
                cv::Scalar(60, 60, 60), 1, cv::LINE_AA);
  }
  return out;
}

cv::Mat DrawReprojection(const cv::Mat& image, const Camera& camera, const BoardSpec& board,
                         const BoardDetection& det, const Eigen::Isometry3d& cam_from_board,
                         const std::string& caption, double magnify, double* rms_px) {
  cv::Mat out;
  if (image.channels() == 1) cv::cvtColor(image, out, cv::COLOR_GRAY2BGR);
  else out = image.clone();
  const Eigen::Isometry3d world_from_board = camera.world_from_cam() * cam_from_board;
  double sum = 0;
  int n = 0;
  for (size_t k = 0; k < det.ids.size(); ++k) {
    const cv::Point2d d(det.pixels[k].x(), det.pixels[k].y());
    cv::circle(out, d, 4, cv::Scalar(0, 220, 0), 1, cv::LINE_AA);
    Eigen::Vector2d px;
    if (!camera.Project(world_from_board * board.CornerInBoard(det.ids[k]), &px)) continue;
    const cv::Point2d r(px.x(), px.y());
    cv::drawMarker(out, r, cv::Scalar(0, 0, 255), cv::MARKER_CROSS, 7, 1, cv::LINE_AA);
    cv::line(out, d, d + magnify * (r - d), cv::Scalar(0, 200, 255), 1, cv::LINE_AA);
    sum += (px - det.pixels[k]).squaredNorm();
    ++n;
  }
  const double rms = n ? std::sqrt(sum / n) : -1;
  if (rms_px) *rms_px = rms;
  char text[256];
  std::snprintf(text, sizeof text, "%s  rms %.3f px  (green: detected, red: reprojected, yellow: error x%.0f)",
                caption.c_str(), rms, magnify);
  cv::putText(out, text, cv::Point(8, 20), cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(0, 0, 0), 3, cv::LINE_AA);
  cv::putText(out, text, cv::Point(8, 20), cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
  return out;
}

}  // namespace conetrack::calib
