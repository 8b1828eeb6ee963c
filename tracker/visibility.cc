#include "tracker/visibility.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>

namespace conetrack::tracker {

double ConvexPolygon::Depth(const Eigen::Vector2d& p) const {
  double depth = 1e30;
  if (!valid()) return depth;  // no edges (MakeConvexPolygon leaves them unset)
  for (int i = 0; i < num_vertices; ++i) {
    const Eigen::Vector3d& e = edges[i];
    depth = std::min(depth, e.x() * p.x() + e.y() * p.y() - e.z());
  }
  return depth;
}

bool ConvexPolygon::DepthBelow(const Eigen::Vector2d& p, double t) const {
  if (!valid()) return false;
  for (int i = 0; i < num_vertices; ++i) {
    const Eigen::Vector3d& e = edges[i];
    if (e.x() * p.x() + e.y() * p.y() - e.z() < t) return true;
  }
  return false;
}

void MakeConvexPolygon(const std::vector<Eigen::Vector2d>& hull, int n, ConvexPolygon* poly) {
  poly->num_vertices = n;
  if (static_cast<int>(poly->vertices.size()) < n) {
    poly->vertices.resize(n);
    poly->edges.resize(n);
  }
  if (n < 3) return;
  poly->min_x = poly->min_y = 1e30;
  poly->max_x = poly->max_y = -1e30;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector2d& a = hull[i];
    const Eigen::Vector2d& b = hull[i + 1 < n ? i + 1 : 0];
    poly->vertices[i] = a;
    // Monotone chain gives counter-clockwise order in (x, y): the inside is to the left.
    Eigen::Vector2d nrm(-(b.y() - a.y()), b.x() - a.x());
    const double len = nrm.norm();
    if (len > 0) nrm /= len;
    poly->edges[i] = Eigen::Vector3d(nrm.x(), nrm.y(), nrm.dot(a));
    poly->min_x = std::min(poly->min_x, a.x());
    poly->max_x = std::max(poly->max_x, a.x());
    poly->min_y = std::min(poly->min_y, a.y());
    poly->max_y = std::max(poly->max_y, a.y());
  }
}

void PredictedSilhouettes::Compute(const BodyModel& model, const KinematicsData& fk, const calib::Rig& rig) {
  num_cameras_ = static_cast<int>(rig.cameras.size());
  num_parts_ = model.num_parts();
  const int total = num_cameras_ * num_parts_;
  if (static_cast<int>(hull_.size()) != total) {
    hull_.assign(total, ConvexPolygon());
    cap1_.assign(total, ConvexPolygon());
    cap2_.assign(total, ConvexPolygon());
  }
  const int S = samples_;
  scratch_.resize(2 * S);
  scratch_cap_.resize(S);
  sorted_.resize(2 * S);
  points_in_world_.resize(2 * S);
  auto& pts = points_in_world_;
  auto& cap = scratch_cap_;
  if (static_cast<int>(unit_circle_.size()) != S) {
    // Circumscribed polygon of the ellipse (scale 1/cos(pi/S)) so that the hull covers the ellipse.
    const double grow = 1.0 / std::cos(M_PI / S);
    unit_circle_.resize(S);
    for (int i = 0; i < S; ++i) {
      const double th = 2 * M_PI * i / S;
      unit_circle_[i] = grow * Eigen::Vector2d(std::cos(th), std::sin(th));
    }
  }
  for (int p = 0; p < num_parts_; ++p) {
    const Cone& cone = model.parts()[p].cone;
    const Eigen::Isometry3d world_from_cone = fk.world_from_part[p] * cone.part_from_cone;
    const double s1 = 1.0 + cone.k * cone.z1, s2 = 1.0 + cone.k * cone.z2;
    for (int i = 0; i < S; ++i) {  // Cone::SurfacePoint(theta_i, z) scaled by grow in x and y
      const Eigen::Vector2d& u = unit_circle_[i];
      pts[i] = world_from_cone * Eigen::Vector3d(cone.a * u.x() * s1, cone.b * u.y() * s1, cone.z1);
      pts[S + i] = world_from_cone * Eigen::Vector3d(cone.a * u.x() * s2, cone.b * u.y() * s2, cone.z2);
    }
    for (int c = 0; c < num_cameras_; ++c) {
      const calib::Camera& cam = rig.cameras[c];
      const int idx = Index(c, p);
      bool ok = true;
      for (int i = 0; i < 2 * S && ok; ++i) ok = cam.Project(pts[i], &scratch_[i]);
      if (!ok) {
        hull_[idx].num_vertices = cap1_[idx].num_vertices = cap2_[idx].num_vertices = 0;
        continue;
      }
      // The caps: an end ellipse's image is a convex loop, its hull and sorted points in O(S) (a sort and the
      // monotone chain when it is not, e.g. seen edge-on). Then the whole hull from the two sorted caps merged.
      int n = 0;
      for (int e = 0; e < 2; ++e) {
        const Eigen::Vector2d* loop = scratch_.data() + e * S;
        Eigen::Vector2d* sorted = sorted_.data() + e * S;
        if (!ConvexHullOfConvexLoop(loop, S, sorted, &scratch_hull_, &n)) {
          std::copy(loop, loop + S, cap.begin());
          ConvexHull(&cap, S, &scratch_hull_, &n);
          std::copy(cap.begin(), cap.begin() + S, sorted);
        }
        MakeConvexPolygon(scratch_hull_, n, e == 0 ? &cap1_[idx] : &cap2_[idx]);
      }
      std::merge(sorted_.begin(), sorted_.begin() + S, sorted_.begin() + S, sorted_.begin() + 2 * S, scratch_.begin(),
                 XThenY);
      ConvexHullOfSorted(scratch_, 2 * S, &scratch_hull_, &n);
      MakeConvexPolygon(scratch_hull_, n, &hull_[idx]);
    }
  }
  BuildGrids();
}

void PredictedSilhouettes::BuildGrids() {
  grid_on_ = num_parts_ <= 64;
  if (!grid_on_) return;
  grids_.resize(num_cameras_);
  size_t total = 0;
  // Parts spread over more than this (a part near a camera's plane) or with a non-finite box: no grid for that
  // camera, Hidden tests every part (at most 256 x 256 cells per camera).
  constexpr double kMaxExtentPx = 4096;
  for (int c = 0; c < num_cameras_; ++c) {
    double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
    bool finite = true;
    for (int q = 0; q < num_parts_; ++q) {
      const ConvexPolygon& h = hull_[Index(c, q)];
      if (!h.valid()) continue;
      finite = finite && std::isfinite(h.min_x) && std::isfinite(h.min_y) && std::isfinite(h.max_x) &&
               std::isfinite(h.max_y);
      x0 = std::min(x0, h.min_x), y0 = std::min(y0, h.min_y);
      x1 = std::max(x1, h.max_x), y1 = std::max(y1, h.max_y);
    }
    PartGrid& g = grids_[c];
    g.first = total;
    g.width = g.height = 0;
    if (!finite || x1 - x0 > kMaxExtentPx || y1 - y0 > kMaxExtentPx) {
      g.width = -1;  // Hidden tests every part
      continue;
    }
    if (!(x1 >= x0 && y1 >= y0)) continue;  // no part: an empty grid, no point is hidden by another part
    g.x0 = x0 - kGridSlackPx, g.y0 = y0 - kGridSlackPx;
    // One cell more than needed on the far side: rounding can never put a point of a grown box outside the grid.
    g.width = static_cast<int>((x1 - x0 + 2 * kGridSlackPx) / kGridCellPx) + 2;
    g.height = static_cast<int>((y1 - y0 + 2 * kGridSlackPx) / kGridCellPx) + 2;
    total += static_cast<size_t>(g.width) * g.height;
  }
  cells_.assign(total, 0);
  for (int c = 0; c < num_cameras_; ++c) {
    const PartGrid& g = grids_[c];
    if (g.width <= 0) continue;
    const double inv = kInvGridCellPx;
    for (int q = 0; q < num_parts_; ++q) {
      const ConvexPolygon& h = hull_[Index(c, q)];
      if (!h.valid()) continue;
      // The same cell function as Hidden's lookup, on the grown box's corners (monotone: every cell between).
      const int i0 = static_cast<int>((h.min_x - kGridSlackPx - g.x0) * inv);
      const int i1 = std::min(static_cast<int>((h.max_x + kGridSlackPx - g.x0) * inv), g.width - 1);
      const int j0 = static_cast<int>((h.min_y - kGridSlackPx - g.y0) * inv);
      const int j1 = std::min(static_cast<int>((h.max_y + kGridSlackPx - g.y0) * inv), g.height - 1);
      const uint64_t bit = uint64_t{1} << q;
      for (int j = std::max(j0, 0); j <= j1; ++j)
        for (int i = std::max(i0, 0); i <= i1; ++i) cells_[g.first + static_cast<size_t>(j) * g.width + i] |= bit;
    }
  }
}

template <typename Fn>
bool PredictedSilhouettes::ForEachCandidateOccluder(int cam, int part, const Eigen::Vector2d& pixel, double margin,
                                                    const std::vector<bool>* occluders, Fn&& fn) const {
  auto visit = [&](int q) { return (!occluders || (*occluders)[q]) && fn(q); };
  const PartGrid* g = grid_on_ ? &grids_[cam] : nullptr;
  // The grid answers for margins >= -kGridSlackPx and finite pixels (a NaN pixel passes every test of InsideBy).
  if (g && g->width >= 0 && margin >= -kGridSlackPx && std::isfinite(pixel.x()) && std::isfinite(pixel.y())) {
    // The same cell function as BuildGrids' (a product with the same factor: monotone in the pixel).
    const double fx = (pixel.x() - g->x0) * kInvGridCellPx, fy = (pixel.y() - g->y0) * kInvGridCellPx;
    if (fx >= 0 && fy >= 0 && fx < g->width && fy < g->height) {
      uint64_t set = cells_[g->first + static_cast<size_t>(fy) * g->width + static_cast<size_t>(fx)];
      for (set &= ~(uint64_t{1} << part); set; set &= set - 1)
        if (visit(__builtin_ctzll(set))) return true;
    }
  } else {
    for (int q = 0; q < num_parts_; ++q)
      if (q != part && visit(q)) return true;
  }
  return false;
}

bool PredictedSilhouettes::Hidden(int cam, int part, const Eigen::Vector2d& pixel, double margin,
                                  const std::vector<bool>* occluders, double cap_margin) const {
  const int base = cam * num_parts_;
  // Whether another part q (an occluder, when a list is given) holds the pixel by more than the margin.
  if (ForEachCandidateOccluder(cam, part, pixel, margin, occluders,
                               [&](int q) { return hull_[base + q].InsideBy(pixel, margin); }))
    return true;
  return InOwnCap(cam, part, pixel, cap_margin);
}

bool PredictedSilhouettes::HiddenAtTwoMargins(int cam, int part, const Eigen::Vector2d& pixel, double lo, double hi,
                                              const std::vector<bool>* occluders, bool* hidden_hi,
                                              double cap_margin) const {
  const int base = cam * num_parts_;
  bool hidden_lo = false;
  // Each candidate polygon at both margins in one pass; once the smaller margin is decided, at the larger one
  // alone. Stops at a polygon that holds the pixel by more than hi: both are decided.
  *hidden_hi = ForEachCandidateOccluder(cam, part, pixel, lo, occluders, [&](int q) {
    const ConvexPolygon& h = hull_[base + q];
    if (hidden_lo) return h.InsideBy(pixel, hi);
    bool in_hi;
    hidden_lo = h.InsideByTwoMargins(pixel, lo, hi, &in_hi);
    return in_hi;
  });
  if (*hidden_hi) return true;
  if (InOwnCap(cam, part, pixel, cap_margin)) return *hidden_hi = true;
  return hidden_lo;
}

cv::Rect PredictedSilhouettes::BoundingBox(int cam, const std::vector<bool>* use) const {
  double x0 = 1e30, y0 = 1e30, x1 = -1e30, y1 = -1e30;
  for (int p = 0; p < num_parts_; ++p) {
    if (use && !(*use)[p]) continue;
    const ConvexPolygon& h = hull_[Index(cam, p)];
    if (!h.valid()) continue;
    x0 = std::min(x0, h.min_x), y0 = std::min(y0, h.min_y);
    x1 = std::max(x1, h.max_x), y1 = std::max(y1, h.max_y);
  }
  if (x1 < x0) return cv::Rect();
  x0 = std::clamp(x0, -1e6, 1e6), y0 = std::clamp(y0, -1e6, 1e6);
  x1 = std::clamp(x1, -1e6, 1e6), y1 = std::clamp(y1, -1e6, 1e6);
  const int ix = static_cast<int>(std::floor(x0)), iy = static_cast<int>(std::floor(y0));
  return cv::Rect(ix, iy, static_cast<int>(std::ceil(x1)) - ix + 1, static_cast<int>(std::ceil(y1)) - iy + 1);
}

void PredictedSilhouettes::Rasterise(int cam, const std::vector<bool>* use, cv::Point offset, int step, cv::Size size,
                                     cv::Mat* mask, RasterMode mode) const {
  mask->create(size, CV_8UC1);
  mask->setTo(0);
  if (mode == RasterMode::kCentresAndEdges) {
    std::vector<cv::Point> poly;
    constexpr int kShift = 4;  // sub-pixel vertices for fillConvexPoly
    for (int p = 0; p < num_parts_; ++p) {
      if (use && !(*use)[p]) continue;
      const ConvexPolygon& h = hull_[Index(cam, p)];
      if (!h.valid()) continue;
      poly.resize(h.num_vertices);
      for (int i = 0; i < h.num_vertices; ++i) {
        const double x = (h.vertices[i].x() - offset.x) / step, y = (h.vertices[i].y() - offset.y) / step;
        poly[i] = cv::Point(static_cast<int>(std::lround(std::clamp(x, -1e4, 1e4) * (1 << kShift))),
                            static_cast<int>(std::lround(std::clamp(y, -1e4, 1e4) * (1 << kShift))));
      }
      cv::fillConvexPoly(*mask, poly.data(), h.num_vertices, cv::Scalar(255), cv::LINE_8, kShift);
    }
    return;
  }
  // kCentres, by scanlines: on row j (centre y = offset.y + step j) a convex polygon n . p >= d covers the x where
  // every edge holds: x >= (d - ny y) / nx for nx > 0, x <= (d - ny y) / nx for nx < 0, and ny y >= d for nx = 0.
  // Grid indices are clamped as doubles before the casts (far or non-finite vertices cover nothing beyond the grid).
  auto first_index = [step](double v, double origin, int n) {
    return static_cast<int>(std::clamp(std::ceil((v - origin) / step), 0.0, static_cast<double>(n)));
  };
  auto last_index = [step](double v, double origin, int n) {
    return static_cast<int>(std::clamp(std::floor((v - origin) / step), -1.0, n - 1.0));
  };
  for (int p = 0; p < num_parts_; ++p) {
    if (use && !(*use)[p]) continue;
    const ConvexPolygon& h = hull_[Index(cam, p)];
    if (!h.valid() || !(h.min_y <= h.max_y)) continue;
    const int j1 = last_index(h.max_y, offset.y, size.height);
    for (int j = first_index(h.min_y, offset.y, size.height); j <= j1; ++j) {
      const double y = offset.y + static_cast<double>(step) * j;
      double x_lo = h.min_x, x_hi = h.max_x;
      bool empty = false;
      for (int e = 0; e < h.num_vertices && !empty; ++e) {
        const Eigen::Vector3d& n = h.edges[e];
        const double c = n.z() - n.y() * y;  // the edge holds where nx x >= c
        if (n.x() > 0) x_lo = std::max(x_lo, c / n.x());
        else if (n.x() < 0) x_hi = std::min(x_hi, c / n.x());
        else empty = c > 0;
      }
      if (empty || !(x_lo <= x_hi)) continue;
      const int i0 = first_index(x_lo, offset.x, size.width), i1 = last_index(x_hi, offset.x, size.width);
      if (i0 <= i1) std::memset(mask->ptr<unsigned char>(j) + i0, 255, static_cast<size_t>(i1 - i0 + 1));
    }
  }
}

void ComputeDistanceImagesAroundBody(const PredictedSilhouettes& silhouettes, const std::vector<cv::Mat>& masks,
                                     int margin_px, bool signed_distance, std::vector<DistanceImage>* images) {
  images->resize(masks.size());
  for (size_t c = 0; c < masks.size(); ++c) {
    cv::Rect box = silhouettes.BoundingBox(static_cast<int>(c));
    const int m = margin_px;
    if (box.area() > 0) box = cv::Rect(box.x - m, box.y - m, box.width + 2 * m, box.height + 2 * m);
    box &= cv::Rect(0, 0, masks[c].cols, masks[c].rows);
    if (box.area() == 0) box = cv::Rect(0, 0, 2, 2);
    (*images)[c].Compute(masks[c], box, signed_distance);
  }
}

}  // namespace conetrack::tracker
