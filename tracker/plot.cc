#include "tracker/plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/imgproc.hpp>

namespace conetrack::tracker {
namespace {

std::string FormatTick(double v, double step) {
  char buf[32];
  const int decimals = step >= 1 ? 0 : std::min(6, static_cast<int>(std::ceil(-std::log10(step) - 1e-9)));
  std::snprintf(buf, sizeof(buf), "%.*f", decimals, std::abs(v) < 1e-12 * std::max(1.0, step) ? 0.0 : v);
  return buf;
}

void DashedLine(cv::Mat* img, cv::Point2d a, cv::Point2d b, const cv::Scalar& color, int thickness, double* phase) {
  constexpr double kOn = 9, kOff = 6;
  const double len = cv::norm(b - a);
  if (len < 1e-9) return;
  const cv::Point2d d = (b - a) / len;
  double s = 0;
  while (s < len) {
    const double period_pos = std::fmod(*phase + s, kOn + kOff);
    const bool on = period_pos < kOn;
    const double seg = std::min(len - s, on ? kOn - period_pos : kOn + kOff - period_pos);
    if (on) cv::line(*img, a + d * s, a + d * (s + seg), color, thickness, cv::LINE_AA);
    s += seg;
  }
  *phase = std::fmod(*phase + len, kOn + kOff);
}

}  // namespace

std::vector<double> NiceTicks(double lo, double hi, int target) {
  std::vector<double> ticks;
  if (!(hi > lo) || !std::isfinite(lo) || !std::isfinite(hi)) return ticks;
  const double raw = (hi - lo) / std::max(1, target);
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  double step = mag;
  for (const double m : {1.0, 2.0, 5.0, 10.0})
    if (m * mag >= raw) {
      step = m * mag;
      break;
    }
  for (double v = std::ceil(lo / step - 1e-9) * step; v <= hi + 1e-9 * step; v += step) ticks.push_back(v);
  return ticks;
}

cv::Mat PlotLines(const std::vector<PlotSeries>& series, const PlotOptions& o) {
  cv::Mat img(o.height, o.width, CV_8UC3, cv::Scalar(255, 255, 255));
  const int left = 70, right = 20, top = 34, bottom = 46;
  const cv::Rect area(left, top, o.width - left - right, o.height - top - bottom);

  double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
  for (const auto& s : series)
    for (size_t i = 0; i < s.x.size() && i < s.y.size(); ++i) {
      if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) continue;
      x0 = std::min(x0, s.x[i]);
      x1 = std::max(x1, s.x[i]);
      y0 = std::min(y0, s.y[i]);
      y1 = std::max(y1, s.y[i]);
    }
  if (x0 > x1) x0 = 0, x1 = 1, y0 = 0, y1 = 1;
  if (o.y_from_zero) y0 = std::min(y0, 0.0), y1 = std::max(y1, 0.0);
  if (o.y_max > o.y_min) y0 = o.y_min, y1 = o.y_max;
  if (x1 - x0 < 1e-12) x1 = x0 + 1;
  if (y1 - y0 < 1e-12) y0 -= 0.5, y1 += 0.5;
  if (!(o.y_max > o.y_min)) {  // 4 % headroom
    const double pad = 0.04 * (y1 - y0);
    y1 += pad;
    if (!(o.y_from_zero && y0 == 0.0)) y0 -= pad;
  }
  auto px = [&](double x, double y) {
    return cv::Point2d(area.x + (x - x0) / (x1 - x0) * area.width, area.y + area.height - (y - y0) / (y1 - y0) * area.height);
  };

  const cv::Scalar grid(225, 225, 225), ink(40, 40, 40);
  const int font = cv::FONT_HERSHEY_SIMPLEX;
  const auto xt = NiceTicks(x0, x1, 10), yt = NiceTicks(y0, y1, 6);
  const double xs = xt.size() > 1 ? xt[1] - xt[0] : 1, ys = yt.size() > 1 ? yt[1] - yt[0] : 1;
  for (double v : xt) {
    const cv::Point2d p = px(v, y0);
    cv::line(img, cv::Point2d(p.x, area.y), cv::Point2d(p.x, area.y + area.height), grid, 1);
    const std::string t = FormatTick(v, xs);
    const cv::Size ts = cv::getTextSize(t, font, 0.42, 1, nullptr);
    cv::putText(img, t, cv::Point2d(p.x - ts.width / 2.0, area.y + area.height + 17), font, 0.42, ink, 1, cv::LINE_AA);
  }
  for (double v : yt) {
    const cv::Point2d p = px(x0, v);
    cv::line(img, cv::Point2d(area.x, p.y), cv::Point2d(area.x + area.width, p.y), grid, 1);
    const std::string t = FormatTick(v, ys);
    const cv::Size ts = cv::getTextSize(t, font, 0.42, 1, nullptr);
    cv::putText(img, t, cv::Point2d(area.x - 6 - ts.width, p.y + 5), font, 0.42, ink, 1, cv::LINE_AA);
  }
  cv::rectangle(img, area, ink, 1);
  cv::putText(img, o.title, cv::Point(left, 22), font, 0.55, ink, 1, cv::LINE_AA);
  if (!o.x_label.empty()) {
    const cv::Size ts = cv::getTextSize(o.x_label, font, 0.45, 1, nullptr);
    cv::putText(img, o.x_label, cv::Point(area.x + area.width / 2 - ts.width / 2, o.height - 8), font, 0.45, ink, 1,
                cv::LINE_AA);
  }
  if (!o.y_label.empty()) {  // rotated label on the left
    const cv::Size ts = cv::getTextSize(o.y_label, font, 0.45, 1, nullptr);
    cv::Mat lab(ts.height + 8, ts.width + 4, CV_8UC3, cv::Scalar(255, 255, 255));
    cv::putText(lab, o.y_label, cv::Point(2, ts.height + 2), font, 0.45, ink, 1, cv::LINE_AA);
    cv::Mat rot;
    cv::rotate(lab, rot, cv::ROTATE_90_COUNTERCLOCKWISE);
    const int y = std::max(0, area.y + area.height / 2 - rot.rows / 2);
    const cv::Rect dst(2, y, rot.cols, std::min(rot.rows, img.rows - y));
    rot(cv::Rect(0, 0, dst.width, dst.height)).copyTo(img(dst));
  }

  // Series, clipped to the plot area.
  cv::Mat plot = img(area);
  for (const auto& s : series) {
    double phase = 0;
    bool have = false;
    cv::Point2d prev;
    for (size_t i = 0; i < s.x.size() && i < s.y.size(); ++i) {
      if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) {
        have = false;
        continue;
      }
      const cv::Point2d p = px(s.x[i], s.y[i]) - cv::Point2d(area.x, area.y);
      if (have) {
        if (s.dashed)
          DashedLine(&plot, prev, p, s.color, s.thickness, &phase);
        else
          cv::line(plot, prev, p, s.color, s.thickness, cv::LINE_AA);
      } else if (i + 1 >= s.x.size() || !std::isfinite(s.y[i + 1])) {
        cv::circle(plot, p, s.thickness, s.color, cv::FILLED, cv::LINE_AA);  // isolated point
      }
      prev = p;
      have = true;
    }
  }
  // Legend (top right, inside the area).
  int ly = area.y + 16;
  for (const auto& s : series) {
    if (s.label.empty()) continue;
    const cv::Size ts = cv::getTextSize(s.label, font, 0.42, 1, nullptr);
    const int lx = area.x + area.width - ts.width - 44;
    cv::rectangle(img, cv::Rect(lx - 4, ly - 12, ts.width + 48, 17), cv::Scalar(255, 255, 255), cv::FILLED);
    double phase = 0;
    if (s.dashed)
      DashedLine(&img, cv::Point2d(lx, ly - 4), cv::Point2d(lx + 30, ly - 4), s.color, s.thickness, &phase);
    else
      cv::line(img, cv::Point(lx, ly - 4), cv::Point(lx + 30, ly - 4), s.color, s.thickness, cv::LINE_AA);
    cv::putText(img, s.label, cv::Point(lx + 36, ly), font, 0.42, ink, 1, cv::LINE_AA);
    ly += 18;
  }
  return img;
}

cv::Mat StackVertically(const std::vector<cv::Mat>& images) {
  int w = 0, h = 0;
  for (const auto& m : images) w = std::max(w, m.cols), h += m.rows;
  cv::Mat out(std::max(1, h), std::max(1, w), CV_8UC3, cv::Scalar(255, 255, 255));
  int y = 0;
  for (const auto& m : images) {
    cv::Mat c;
    if (m.channels() == 1)
      cv::cvtColor(m, c, cv::COLOR_GRAY2BGR);
    else
      c = m;
    c.copyTo(out(cv::Rect(0, y, c.cols, c.rows)));
    y += c.rows;
  }
  return out;
}

}  // namespace conetrack::tracker
