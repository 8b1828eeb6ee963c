#include "tracker/convex_hull.h"

#include <algorithm>

namespace conetrack::tracker {

static double Cross(const Eigen::Vector2d& o, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return (a.x() - o.x()) * (b.y() - o.y()) - (a.y() - o.y()) * (b.x() - o.x());
}

void ConvexHull(std::vector<Eigen::Vector2d>* points, int n, std::vector<Eigen::Vector2d>* hull, int* hull_size) {
  std::sort(points->begin(), points->begin() + n, XThenY);
  ConvexHullOfSorted(*points, n, hull, hull_size);
}

void ConvexHullOfSorted(const std::vector<Eigen::Vector2d>& P, int n, std::vector<Eigen::Vector2d>* hull,
                        int* hull_size) {
  if (static_cast<int>(hull->size()) < 2 * n + 1) hull->resize(2 * n + 1);
  auto& H = *hull;
  int k = 0;
  for (int i = 0; i < n; ++i) {
    while (k >= 2 && Cross(H[k - 2], H[k - 1], P[i]) <= 0) --k;
    H[k++] = P[i];
  }
  for (int i = n - 2, t = k + 1; i >= 0; --i) {
    while (k >= t && Cross(H[k - 2], H[k - 1], P[i]) <= 0) --k;
    H[k++] = P[i];
  }
  *hull_size = std::max(0, k - 1);
}

}  // namespace conetrack::tracker
