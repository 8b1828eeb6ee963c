#include "tracker/render.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <cstring>
#include <numeric>

#include "tracker/convex_hull.h"

namespace conetrack::tracker {
namespace {

using Eigen::Vector2d;
using Eigen::Vector3d;

// Maximum chord error (pixels) of the sampled end ellipses.
constexpr double kChordTolerancePx = 0.02;
// Maximum length (undistorted pixels) of a boundary segment mapped through the distortion.
constexpr double kResampleStepPx = 1.0;

// Sutherland-Hodgman clip of a polygon against the axis-aligned box [lo, hi].
void ClipToBox(const Vector2d& lo, const Vector2d& hi, std::vector<Vector2d>* poly) {
  std::vector<Vector2d> out;
  for (int edge = 0; edge < 4 && !poly->empty(); ++edge) {
    const int axis = edge / 2;
    const bool keep_greater = (edge % 2 == 0);
    const double bound = keep_greater ? lo[axis] : hi[axis];
    auto inside = [&](const Vector2d& v) { return keep_greater ? v[axis] >= bound : v[axis] <= bound; };
    out.clear();
    const size_t n = poly->size();
    for (size_t i = 0; i < n; ++i) {
      const Vector2d& a = (*poly)[i];
      const Vector2d& b = (*poly)[(i + 1) % n];
      const bool ia = inside(a), ib = inside(b);
      if (ia) out.push_back(a);
      if (ia != ib) {
        const double t = (bound - a[axis]) / (b[axis] - a[axis]);
        out.push_back(a + t * (b - a));
      }
    }
    poly->swap(out);
  }
}

// The rectangle of the normalised plane inside which the camera's distortion
// is trusted: the undistorted image border with a margin, shrunk if needed so
// that the radial mapping stays monotonic over it.
void ValidNormalizedBox(const calib::Camera& cam, Vector2d* lo, Vector2d* hi) {
  const double w = cam.width(), h = cam.height();
  Vector2d bmin(1e300, 1e300), bmax(-1e300, -1e300);
  const int n = 8;
  for (int i = 0; i <= n; ++i) {
    const double s = static_cast<double>(i) / n;
    const Vector2d border[4] = {{s * w - 0.5, -0.5}, {s * w - 0.5, h - 0.5}, {-0.5, s * h - 0.5}, {w - 0.5, s * h - 0.5}};
    for (const auto& px : border) {
      const Vector2d q = cam.PixelToNormalized(px);
      bmin = bmin.cwiseMin(q);
      bmax = bmax.cwiseMax(q);
    }
  }
  const Vector2d centre = 0.5 * (bmin + bmax);
  Vector2d half = 0.5 * (bmax - bmin);
  Vector2d half_ext = 1.5 * half;  // 50 % margin on each side
  if (cam.intrinsics().HasDistortion()) {
    // Largest radius up to which r * radial(r) increases (the distortion is invertible).
    const auto& d = cam.intrinsics().distortion;
    auto f = [&](double r) {
      const double r2 = r * r;
      return r * (1 + r2 * (d[0] + r2 * (d[1] + r2 * d[4]))) / (1 + r2 * (d[5] + r2 * (d[6] + r2 * d[7])));
    };
    const double r_corner = (centre.cwiseAbs() + half_ext).norm();
    double r_mono = 4 * r_corner;
    double prev = 0;
    for (int i = 1; i <= 400; ++i) {
      const double r = 4 * r_corner * i / 400.0;
      const double v = f(r);
      if (v <= prev) {
        r_mono = r;
        break;
      }
      prev = v;
    }
    const double r_allowed = 0.9 * r_mono;
    if (r_corner > r_allowed) {
      const double r_border = (centre.cwiseAbs() + half).norm();
      const double s = std::max(r_border, r_allowed) / r_corner;
      half_ext = half + (half_ext - half) * std::max(0.0, (s * r_corner - r_border) / (r_corner - r_border));
    }
  }
  *lo = centre - half_ext;
  *hi = centre + half_ext;
}

struct Workspace {
  std::vector<Vector3d> pts_cam;
  std::vector<Vector2d> pts_norm;
  std::vector<Vector2d> hull;
  std::vector<std::pair<int, double>> crossings;
};

Workspace& ThreadWorkspace() {
  thread_local Workspace ws;
  return ws;
}

bool OutlineWithBox(const BodyModel& model, const KinematicsData& fk, int part, const calib::Camera& camera,
                    const Vector2d& box_lo, const Vector2d& box_hi, std::vector<Vector2d>* outline_px) {
  Workspace& ws = ThreadWorkspace();
  const Cone& cone = model.parts()[part].cone;
  const Eigen::Isometry3d cam_from_cone = camera.cam_from_world() * fk.world_from_part[part] * cone.part_from_cone;
  const double f = std::max(camera.intrinsics().fx, camera.intrinsics().fy);

  ws.pts_cam.clear();
  for (const double z : {cone.z1, cone.z2}) {
    const double s = 1.0 + cone.k * z;
    const Vector3d centre_cam = cam_from_cone * Vector3d(0, 0, z);
    const double depth = std::max(centre_cam.z(), kNearPlaneM);
    const double radius_px = f * std::max(cone.a, cone.b) * std::abs(s) / depth;
    int n = static_cast<int>(std::ceil(M_PI * std::sqrt(std::max(radius_px, 1.0) / (2 * kChordTolerancePx))));
    n = std::clamp(n, 12, 1024);
    for (int i = 0; i < n; ++i) {
      const double t = 2 * M_PI * i / n;
      ws.pts_cam.push_back(cam_from_cone * cone.SurfacePoint(t, z));
    }
  }

  // Clip the solid by the plane z = near: the clipped hull is the hull of the
  // points in front and of the crossings of every front-back segment.
  ws.pts_norm.clear();
  std::vector<int> front, back;
  for (int i = 0; i < static_cast<int>(ws.pts_cam.size()); ++i)
    (ws.pts_cam[i].z() >= kNearPlaneM ? front : back).push_back(i);
  if (front.empty()) return false;
  for (int i : front) ws.pts_norm.push_back(ws.pts_cam[i].head<2>() / ws.pts_cam[i].z());
  if (!back.empty()) {
    for (int i : front)
      for (int j : back) {
        const Vector3d& a = ws.pts_cam[i];
        const Vector3d& b = ws.pts_cam[j];
        const double t = (a.z() - kNearPlaneM) / (a.z() - b.z());
        const Vector3d c = a + t * (b - a);
        ws.pts_norm.push_back(c.head<2>() / kNearPlaneM);
      }
  }
  int hull_size = 0;
  ConvexHull(&ws.pts_norm, static_cast<int>(ws.pts_norm.size()), &ws.hull, &hull_size);
  ws.hull.resize(hull_size);
  ClipToBox(box_lo, box_hi, &ws.hull);
  if (ws.hull.size() < 3) return false;

  outline_px->clear();
  const bool distorted = camera.intrinsics().HasDistortion();
  const size_t n = ws.hull.size();
  for (size_t i = 0; i < n; ++i) {
    const Vector2d& a = ws.hull[i];
    const Vector2d& b = ws.hull[(i + 1) % n];
    int steps = 1;
    if (distorted) steps = std::max(1, static_cast<int>(std::ceil(f * (b - a).norm() / kResampleStepPx)));
    for (int s = 0; s < steps; ++s) {
      const Vector2d q = a + (b - a) * (static_cast<double>(s) / steps);
      outline_px->push_back(camera.NormalizedToPixel(q));
    }
  }
  return true;
}

}  // namespace

void FillPolygon(const std::vector<Vector2d>& poly, unsigned char value, cv::Mat* image) {
  assert(image->type() == CV_8UC1);
  const int H = image->rows, W = image->cols;
  const size_t n = poly.size();
  if (n < 3) return;
  auto& crossings = ThreadWorkspace().crossings;
  crossings.clear();
  for (size_t i = 0; i < n; ++i) {
    const Vector2d& p = poly[i];
    const Vector2d& q = poly[(i + 1) % n];
    if (p.y() == q.y()) continue;
    const double lo = std::min(p.y(), q.y()), hi = std::max(p.y(), q.y());
    // Rows j with lo <= j < hi (half-open: a vertex on a row is counted once).
    const int j0 = std::max(0, static_cast<int>(std::ceil(lo)));
    int j1 = static_cast<int>(std::ceil(hi)) - 1;
    j1 = std::min(j1, H - 1);
    const double slope = (q.x() - p.x()) / (q.y() - p.y());
    for (int j = j0; j <= j1; ++j) crossings.emplace_back(j, p.x() + (j - p.y()) * slope);
  }
  std::sort(crossings.begin(), crossings.end());
  for (size_t i = 0; i + 1 < crossings.size();) {
    const int row = crossings[i].first;
    if (crossings[i + 1].first != row) {  // odd count on a row (degenerate): skip its last crossing
      ++i;
      continue;
    }
    const int x0 = std::max(0, static_cast<int>(std::ceil(crossings[i].second)));
    const int x1 = std::min(W - 1, static_cast<int>(std::floor(crossings[i + 1].second)));
    if (x1 >= x0) std::memset(image->ptr<unsigned char>(row) + x0, value, x1 - x0 + 1);
    i += 2;
  }
}

bool PartOutlineInImage(const BodyModel& model, const KinematicsData& fk, int part, const calib::Camera& camera,
                        std::vector<Vector2d>* outline_px) {
  Vector2d lo, hi;
  ValidNormalizedBox(camera, &lo, &hi);
  return OutlineWithBox(model, fk, part, camera, lo, hi, outline_px);
}

void RenderSilhouette(const BodyModel& model, const KinematicsData& fk, const calib::Camera& camera,
                      cv::Mat* mask) {
  mask->create(camera.height(), camera.width(), CV_8UC1);
  mask->setTo(0);
  Vector2d lo, hi;
  ValidNormalizedBox(camera, &lo, &hi);
  std::vector<Vector2d> outline;
  for (int p = 0; p < model.num_parts(); ++p)
    if (OutlineWithBox(model, fk, p, camera, lo, hi, &outline)) FillPolygon(outline, 255, mask);
}

void RenderPartLabels(const BodyModel& model, const KinematicsData& fk, const calib::Camera& camera,
                      cv::Mat* labels) {
  assert(model.num_parts() < 255);
  labels->create(camera.height(), camera.width(), CV_8UC1);
  labels->setTo(0);
  Vector2d lo, hi;
  ValidNormalizedBox(camera, &lo, &hi);
  std::vector<std::pair<double, int>> order;
  for (int p = 0; p < model.num_parts(); ++p) {
    const Cone& c = model.parts()[p].cone;
    const Vector3d centre = fk.world_from_part[p] * (c.part_from_cone * Vector3d(0, 0, 0.5 * (c.z1 + c.z2)));
    order.emplace_back(-(centre - camera.center_in_world()).norm(), p);  // farthest first
  }
  std::sort(order.begin(), order.end());
  std::vector<Vector2d> outline;
  for (const auto& [neg_dist, p] : order)
    if (OutlineWithBox(model, fk, p, camera, lo, hi, &outline)) FillPolygon(outline, static_cast<unsigned char>(p + 1), labels);
}

}  // namespace conetrack::tracker
