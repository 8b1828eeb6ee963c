// Fixed-size latency sample window with percentiles.
//
// Purpose: per-camera and per-synchroniser latency statistics that are cheap to
// record on a hot thread (no allocation: a preallocated circular window of the
// most recent samples) and can be read at any time from another thread.
// Units: nanoseconds in, microseconds out.
//
// Thread-safety: Add() and Percentile()/Summary() may be called concurrently
// (internally locked; Add is O(1)).
#pragma once

#include <cstdint>
#include <mutex>
#include <vector>

namespace conetrack::drivers {

struct LatencySummary {
  uint64_t count = 0;   // samples ever added
  double median_us = 0; // over the current window
  double p99_us = 0;
  double max_us = 0;
};

class LatencyWindow {
 public:
  explicit LatencyWindow(int window = 2048);
  void Add(int64_t latency_ns);
  LatencySummary Summary() const;
  void Clear();

 private:
  mutable std::mutex mutex_;
  std::vector<int64_t> samples_;
  int next_ = 0;
  int size_ = 0;
  uint64_t count_ = 0;
};

}  // namespace conetrack::drivers
