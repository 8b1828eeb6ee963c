#include "drivers/latency_stats.h"

#include <algorithm>

namespace conetrack::drivers {

LatencyWindow::LatencyWindow(int window) : samples_(window) {}

void LatencyWindow::Add(int64_t latency_ns) {
  std::lock_guard<std::mutex> lock(mutex_);
  samples_[next_] = latency_ns;
  next_ = (next_ + 1) % static_cast<int>(samples_.size());
  size_ = std::min<int>(size_ + 1, samples_.size());
  ++count_;
}

LatencySummary LatencyWindow::Summary() const {
  std::vector<int64_t> copy;
  LatencySummary s;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    s.count = count_;
    copy.assign(samples_.begin(), samples_.begin() + size_);
  }
  if (copy.empty()) return s;
  std::sort(copy.begin(), copy.end());
  auto at = [&](double q) {
    size_t i = static_cast<size_t>(q * (copy.size() - 1) + 0.5);
    return copy[std::min(i, copy.size() - 1)] / 1000.0;
  };
  s.median_us = at(0.5);
  s.p99_us = at(0.99);
  s.max_us = copy.back() / 1000.0;
  return s;
}

void LatencyWindow::Clear() {
  std::lock_guard<std::mutex> lock(mutex_);
  next_ = size_ = 0;
  count_ = 0;
}

}  // namespace conetrack::drivers
