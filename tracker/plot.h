// LinePlot: small line charts drawn with OpenCV, for evaluation reports.
//
// Purpose: the PNG figures of `conetrack eval` in the manner of the paper's
// Figs. 5, 6, 7 and 13 (error per frame before/after fitting, estimated
// against true joint-angle trajectories, iterations with and without the
// sliding term) without a plotting dependency. A plot has axes with "nice"
// tick values (1, 2, 5 x 10^k), a title, axis labels, a legend, and any
// number of series drawn solid or dashed.
//
// Units: whatever the data carry (the labels say); pixels for the canvas.
// Thread-safety: pure functions.
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace conetrack::tracker {

struct PlotSeries {
  std::string label;
  std::vector<double> x, y;            // same length; non-finite y values break the line
  cv::Scalar color{200, 60, 0};        // BGR
  bool dashed = false;
  int thickness = 2;
};

struct PlotOptions {
  std::string title, x_label, y_label;
  int width = 900, height = 360;       // canvas (px)
  bool y_from_zero = false;            // include 0 in the y range
  double y_min = 0, y_max = 0;         // fixed y range when y_max > y_min
};

// Renders the chart as CV_8UC3 (white background).
cv::Mat PlotLines(const std::vector<PlotSeries>& series, const PlotOptions& options);

// Stacks images vertically (widths padded with white to the widest).
cv::Mat StackVertically(const std::vector<cv::Mat>& images);

// "Nice" tick values covering [lo, hi] with about `target` ticks (exposed for tests).
std::vector<double> NiceTicks(double lo, double hi, int target = 6);

}  // namespace conetrack::tracker
