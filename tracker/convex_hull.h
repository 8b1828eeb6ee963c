// Convex hull of 2-D points (Andrew's monotone chain), shared by the
// renderer (render.h: the silhouette of a cone) and the visibility test
// (visibility.h: the predicted part polygons).
//
// Output order: counter-clockwise for y up, i.e. clockwise on screen (image
// y down); collinear points are dropped; the first vertex is not repeated.
// Units: whatever the points are in (pixels, normalised coordinates).
// Thread-safety: pure functions on the caller's buffers.
#pragma once

#include <Eigen/Core>
#include <vector>

namespace conetrack::tracker {

// The order the chain needs: by x, then y.
inline bool XThenY(const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return a.x() < b.x() || (a.x() == b.x() && a.y() < b.y());
}

// Hull of the first n points, which are sorted in place (XThenY). Writes *hull_size vertices to hull[0 ..)
// (hull grows to 2 n + 1 when smaller; fewer than 3 vertices when the points are degenerate).
void ConvexHull(std::vector<Eigen::Vector2d>* points, int n, std::vector<Eigen::Vector2d>* hull, int* hull_size);
// The same for points already sorted by XThenY (the first n of P).
void ConvexHullOfSorted(const std::vector<Eigen::Vector2d>& P, int n, std::vector<Eigen::Vector2d>* hull,
                        int* hull_size);

}  // namespace conetrack::tracker
