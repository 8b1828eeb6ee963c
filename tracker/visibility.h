// Predicted silhouettes of the body parts, for the visibility test of the
// tracker (ENGINEERING.md: "a predicted contour point that falls inside
// another part's predicted silhouette cannot be observed").
//
// Purpose: for every camera and part, the image of the solid truncated cone
// as a convex polygon: the convex hull of the projections of its two end
// ellipses (a pinhole image of a convex solid is convex; with lens
// distortion the polygon is an approximation within a fraction of a pixel
// for moderate distortion), and the polygons of its two end caps. A contour
// point of part p is hidden when it lies inside another (occluding) part's
// polygon, or inside one of p's own end caps, by more than a margin.
// Also gives each camera's bounding box of the predicted body (the region of
// interest of the distance transforms) and a rasteriser of the predicted
// silhouette (initialisation scores).
//
// Units: pixels. Thread-safety: a value; Compute() reuses its buffers.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <cstdint>
#include <vector>

#include "calib/camera.h"
#include "tracker/body_model.h"
#include "tracker/chamfer.h"
#include "tracker/convex_hull.h"
#include "tracker/kinematics.h"

namespace conetrack::tracker {

// A convex polygon as half-planes n . p >= d (n unit, pointing inwards) plus its box.
struct ConvexPolygon {
  int num_vertices = 0;
  std::vector<Eigen::Vector2d> vertices;  // counter-clockwise in image coordinates (y down)
  std::vector<Eigen::Vector3d> edges;     // (nx, ny, d)
  double min_x = 0, min_y = 0, max_x = -1, max_y = -1;
  bool valid() const { return num_vertices >= 3; }
  // Smallest signed distance to the edges: > 0 inside (pixels); 1e30 for a polygon that is not valid().
  double Depth(const Eigen::Vector2d& p) const;
  // Depth(p) < t, stopping at the first edge that tells.
  bool DepthBelow(const Eigen::Vector2d& p, double t) const;
  bool InsideBy(const Eigen::Vector2d& p, double margin) const {  // inline: the visibility test's inner loop
    if (num_vertices < 3) return false;
    if (p.x() < min_x + margin || p.x() > max_x - margin || p.y() < min_y + margin || p.y() > max_y - margin)
      return false;
    for (int i = 0; i < num_vertices; ++i) {
      const Eigen::Vector3d& e = edges[i];
      if (e.x() * p.x() + e.y() * p.y() - e.z() <= margin) return false;
    }
    return true;
  }
  // InsideBy(p, lo), and *inside_hi = InsideBy(p, hi), in one pass over the edges (lo <= hi: an edge at depth
  // <= lo is at depth <= hi too, and a box test that fails at lo fails at hi).
  bool InsideByTwoMargins(const Eigen::Vector2d& p, double lo, double hi, bool* inside_hi) const {
    *inside_hi = false;
    if (num_vertices < 3) return false;
    if (p.x() < min_x + lo || p.x() > max_x - lo || p.y() < min_y + lo || p.y() > max_y - lo) return false;
    bool in_hi = !(p.x() < min_x + hi || p.x() > max_x - hi || p.y() < min_y + hi || p.y() > max_y - hi);
    for (int i = 0; i < num_vertices; ++i) {
      const Eigen::Vector3d& e = edges[i];
      const double depth = e.x() * p.x() + e.y() * p.y() - e.z();
      if (depth <= lo) return false;
      if (depth <= hi) in_hi = false;
    }
    *inside_hi = in_hi;
    return true;
  }
};

class PredictedSilhouettes {
 public:
  explicit PredictedSilhouettes(int samples_per_ellipse = 12) : samples_(samples_per_ellipse) {}
  void Compute(const BodyModel& model, const KinematicsData& fk, const calib::Rig& rig);

  // Whether a contour point of `part` at `pixel` in camera `cam` is hidden: inside an occluding
  // part's polygon (occluders[q], or every other part when occluders is null) by more than margin_px
  // (a negative margin hides points that are within -margin_px OUTSIDE it: near a contact the two
  // outlines merge in the observed silhouette), or inside one of the part's own end caps by more
  // than cap_margin_px.
  bool Hidden(int cam, int part, const Eigen::Vector2d& pixel, double margin_px,
              const std::vector<bool>* occluders = nullptr, double cap_margin_px = 1.0) const;
  // Hidden() at two margins in one pass, margin_lo_px <= margin_hi_px: returns Hidden(..., margin_lo_px, ...) and
  // sets *hidden_hi to Hidden(..., margin_hi_px, ...) (the same occluders and cap margin). Hidden at the larger
  // margin implies hidden at the smaller one, so the polygons are scanned once for both.
  bool HiddenAtTwoMargins(int cam, int part, const Eigen::Vector2d& pixel, double margin_lo_px, double margin_hi_px,
                          const std::vector<bool>* occluders, bool* hidden_hi, double cap_margin_px = 1.0) const;
  const ConvexPolygon& PartPolygon(int cam, int part) const { return hull_[Index(cam, part)]; }
  // The polygon of the part's end cap at z1 (end 0) or z2 (end 1).
  const ConvexPolygon& CapPolygon(int cam, int part, int end) const {
    return end == 0 ? cap1_[Index(cam, part)] : cap2_[Index(cam, part)];
  }
  // Bounding box of the predicted body in a camera (integer pixels, may be empty), parts where use[part].
  cv::Rect BoundingBox(int cam, const std::vector<bool>* use = nullptr) const;
  // How Rasterise covers a grid pixel: kCentres when the polygon holds its centre (the silhouette's area, exactly);
  // kCentresAndEdges also when a polygon edge passes through it (cv::fillConvexPoly: about half a grid pixel more
  // all round; 8.9 % more area on body silhouettes over steps 1-3). The coverage test's tolerance band and the
  // initializer's silhouette disagreement were tuned on kCentresAndEdges (tracker/BENCHMARKS.md, session 18, AE5).
  enum class RasterMode { kCentres, kCentresAndEdges };
  // Fills 255 where the predicted silhouette (parts where use[part]) covers the grid pixel (see RasterMode); *mask
  // is CV_8UC1 of `size` whose pixel (i, j) is image pixel (offset.x + i * step, offset.y + j * step).
  void Rasterise(int cam, const std::vector<bool>* use, cv::Point offset, int step, cv::Size size, cv::Mat* mask,
                 RasterMode mode = RasterMode::kCentres) const;
  int num_cameras() const { return num_cameras_; }
  int num_parts() const { return num_parts_; }

 private:
  int Index(int cam, int part) const { return cam * num_parts_ + part; }
  // Hidden()'s candidate occluders: per camera a grid of kGridCellPx cells over the parts' boxes grown by
  // kGridSlackPx, each cell a bit set of the parts whose grown box touches it. A polygon can hold a point by a
  // margin >= -kGridSlackPx only inside its box grown by kGridSlackPx, so for those margins the parts outside the
  // point's cell (or every part, for a point outside the grid) cannot hide it: the same answer as testing them all.
  static constexpr double kGridCellPx = 16.0, kGridSlackPx = 4.0, kInvGridCellPx = 1.0 / kGridCellPx;
  struct PartGrid {
    double x0 = 0, y0 = 0;  // image position of cell (0, 0)'s corner
    int width = 0, height = 0;  // width -1: no grid, Hidden tests every part
    size_t first = 0;  // cell (i, j) is cells_[first + j * width + i]
  };
  void BuildGrids();
  // Hidden()'s own-cap test: the pixel inside one of the part's end caps by more than cap_margin_px.
  bool InOwnCap(int cam, int part, const Eigen::Vector2d& pixel, double cap_margin_px) const {
    const int i = Index(cam, part);
    return cap1_[i].InsideBy(pixel, cap_margin_px) || cap2_[i].InsideBy(pixel, cap_margin_px);
  }
  // Calls fn(q) for the candidate occluders of `part`'s point at `pixel` in camera `cam` that the occluder list
  // allows, for margins >= margin_px (the grid's cell, or every other part), until fn returns true; returns
  // whether it did.
  template <typename Fn>
  bool ForEachCandidateOccluder(int cam, int part, const Eigen::Vector2d& pixel, double margin_px,
                                const std::vector<bool>* occluders, Fn&& fn) const;
  int samples_;
  int num_cameras_ = 0, num_parts_ = 0;
  std::vector<ConvexPolygon> hull_, cap1_, cap2_;
  bool grid_on_ = false;  // num_parts_ <= 64
  std::vector<PartGrid> grids_;
  std::vector<uint64_t> cells_;
  std::vector<Eigen::Vector2d> scratch_, scratch_hull_, scratch_cap_;
  std::vector<Eigen::Vector2d> sorted_;       // the caps' samples, each cap sorted (convex_hull.h)
  std::vector<Eigen::Vector2d> unit_circle_;  // grow * (cos, sin) of the S sample angles
  std::vector<Eigen::Vector3d> points_in_world_;
};

// Builds the half-planes of a convex polygon given by its hull vertices.
void MakeConvexPolygon(const std::vector<Eigen::Vector2d>& hull, int n, ConvexPolygon* polygon);

// The distance images of the observed masks (chamfer.h) inside each camera's predicted body box grown by
// margin_px on every side (the region a fit from this pose can reach), clipped to the image; a camera
// where the body is not seen gets a 2x2 region. images is resized to masks.size().
void ComputeDistanceImagesAroundBody(const PredictedSilhouettes& silhouettes, const std::vector<cv::Mat>& masks,
                                     int margin_px, bool signed_distance, std::vector<DistanceImage>* images);

}  // namespace conetrack::tracker
