#include "drivers/synchronizer.h"

#include <algorithm>
#include <cassert>
#include <climits>
#include <cmath>

namespace conetrack::drivers {

int FrameSet::num_present() const {
  int n = 0;
  for (const auto& f : frames) n += f ? 1 : 0;
  return n;
}

bool SynchronizerOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = "synchronizer: " + m;
    return false;
  };
  if (num_cameras < 1) return fail("num_cameras must be >= 1");
  if (timestamp_tolerance_ns <= 0) return fail("timestamp_tolerance_ns must be > 0");
  if (set_timeout_ns <= 0) return fail("set_timeout_ns must be > 0");
  if (max_open_sets < 1) return fail("max_open_sets must be >= 1");
  if (clock_window < 8) return fail("clock_window must be >= 8");
  return true;
}

int64_t ClockMapping::CameraToHost(int64_t camera_ns) const {
  return static_cast<int64_t>(std::llround(offset_ns + (1.0 + drift) * static_cast<double>(camera_ns - camera_ref_ns)));
}

namespace {

// Least squares y = a + b x over the samples with keep[i].
bool FitLine(const std::vector<double>& x, const std::vector<double>& y, const std::vector<char>& keep, double* a,
             double* b) {
  double n = 0, sx = 0, sy = 0;
  for (size_t i = 0; i < x.size(); ++i)
    if (keep[i]) {
      n += 1;
      sx += x[i];
      sy += y[i];
    }
  if (n < 2) return false;
  const double mx = sx / n, my = sy / n;
  double sxx = 0, sxy = 0;
  for (size_t i = 0; i < x.size(); ++i)
    if (keep[i]) {
      sxx += (x[i] - mx) * (x[i] - mx);
      sxy += (x[i] - mx) * (y[i] - my);
    }
  if (sxx <= 0) return false;
  *b = sxy / sxx;
  *a = my - *b * mx;
  return true;
}

}  // namespace

ClockMapping FitClockMapping(const std::vector<int64_t>& camera_ns, const std::vector<int64_t>& host_ns) {
  ClockMapping m;
  const size_t n = std::min(camera_ns.size(), host_ns.size());
  if (n < 2) return m;
  const int64_t cref = camera_ns[0], href = host_ns[0];
  std::vector<double> x(n), y(n);
  for (size_t i = 0; i < n; ++i) {
    x[i] = static_cast<double>(camera_ns[i] - cref);
    y[i] = static_cast<double>(host_ns[i] - href);
  }
  std::vector<char> keep(n, 1);
  double a = 0, b = 1;
  if (!FitLine(x, y, keep, &a, &b)) return m;
  // Reject outliers (transport hiccups) beyond 3 robust sigmas, twice.
  for (int iter = 0; iter < 2; ++iter) {
    std::vector<double> r(n);
    for (size_t i = 0; i < n; ++i) r[i] = y[i] - (a + b * x[i]);
    std::vector<double> sorted = r;
    std::nth_element(sorted.begin(), sorted.begin() + n / 2, sorted.end());
    const double med = sorted[n / 2];
    for (auto& v : sorted) v = std::fabs(v - med);
    std::nth_element(sorted.begin(), sorted.begin() + n / 2, sorted.end());
    const double sigma = 1.4826 * sorted[n / 2] + 1000.0;  // 1 us floor
    for (size_t i = 0; i < n; ++i) keep[i] = std::fabs(r[i] - med) <= 3 * sigma;
    double a2 = a, b2 = b;
    if (!FitLine(x, y, keep, &a2, &b2)) break;
    a = a2;
    b = b2;
  }
  double ss = 0;
  int k = 0;
  for (size_t i = 0; i < n; ++i)
    if (keep[i]) {
      const double r = y[i] - (a + b * x[i]);
      ss += r * r;
      ++k;
    }
  m.valid = true;
  m.camera_ref_ns = cref;
  m.offset_ns = static_cast<double>(href) + a;
  m.drift = b - 1.0;
  m.residual_rms_ns = k ? std::sqrt(ss / k) : 0;
  m.num_samples = k;
  return m;
}

FrameSynchronizer::FrameSynchronizer(SynchronizerOptions options) : options_(options) {
  std::string e;
  assert(options_.IsValid(&e));
  stats_.cameras.resize(options_.num_cameras);
  clocks_.resize(options_.num_cameras);
  for (auto& c : clocks_) {
    c.camera_ns.resize(options_.clock_window);
    c.host_ns.resize(options_.clock_window);
  }
}

void FrameSynchronizer::AddFrame(FrameRef frame) {
  if (!frame) return;
  std::lock_guard<std::mutex> lock(mutex_);
  AddLocked(std::move(frame));
}

void FrameSynchronizer::UpdateClockLocked(const FrameInfo& info) {
  if (info.camera_timestamp_ns == 0) return;
  ClockSamples& c = clocks_[info.camera_index];
  const int w = options_.clock_window;
  c.camera_ns[c.next] = info.camera_timestamp_ns;
  c.host_ns[c.next] = info.host_timestamp_ns;
  c.next = (c.next + 1) % w;
  c.count = std::min(c.count + 1, w);
  if (++c.since_fit >= 16 || !c.mapping.valid) {
    c.since_fit = 0;
    if (c.count >= 8) {
      std::vector<int64_t> cam, host;
      cam.reserve(c.count);
      host.reserve(c.count);
      for (int i = 0; i < c.count; ++i) {
        const int j = (c.next - c.count + i + w) % w;
        cam.push_back(c.camera_ns[j]);
        host.push_back(c.host_ns[j]);
      }
      c.mapping = FitClockMapping(cam, host);
    }
  }
}

int64_t FrameSynchronizer::FrameTimeLocked(const FrameInfo& info) const {
  if (options_.use_camera_clock) {
    const ClockMapping& m = clocks_[info.camera_index].mapping;
    if (m.valid) return m.CameraToHost(info.camera_timestamp_ns);
  }
  return info.host_timestamp_ns;
}

void FrameSynchronizer::AddLocked(FrameRef frame) {
  const FrameInfo& info = frame.info();
  const int cam = info.camera_index;
  if (cam < 0 || cam >= options_.num_cameras) return;  // not ours: ignore
  stats_.cameras[cam].frames_in++;
  UpdateClockLocked(info);
  const int64_t now = HostNowNs();

  const bool by_trigger = options_.grouping == GroupingMode::kByTriggerSequence ||
                          (options_.grouping == GroupingMode::kAuto && info.trigger_sequence >= 0);
  if (by_trigger && info.trigger_sequence < 0) {
    stats_.cameras[cam].dropped++;
    return;
  }
  size_t index = open_.size();
  if (by_trigger) {
    const int64_t key = info.trigger_sequence;
    if (key <= last_closed_trigger_key_) {
      stats_.cameras[cam].late++;
      return;
    }
    size_t pos = 0;
    for (; pos < open_.size(); ++pos) {
      if (!open_[pos].set.by_trigger) continue;
      if (open_[pos].set.key >= key) break;
    }
    if (pos < open_.size() && open_[pos].set.by_trigger && open_[pos].set.key == key) {
      index = pos;
    } else {
      OpenSet s;
      s.set.key = key;
      s.set.by_trigger = true;
      s.set.reference_host_ns = info.host_timestamp_ns;
      s.set.frames.resize(options_.num_cameras);
      s.first_arrival_ns = now;
      index = pos;
      open_.insert(open_.begin() + pos, std::move(s));
    }
  } else {
    const int64_t t = FrameTimeLocked(info);
    if (last_closed_time_ns_ != INT64_MIN && t <= last_closed_time_ns_ + options_.timestamp_tolerance_ns) {
      stats_.cameras[cam].late++;
      return;
    }
    size_t best = open_.size();
    int64_t best_d = INT64_MAX;
    for (size_t i = 0; i < open_.size(); ++i) {
      if (open_[i].set.by_trigger) continue;
      const int64_t d = std::llabs(open_[i].set.reference_host_ns - t);
      if (d <= options_.timestamp_tolerance_ns && d < best_d && !open_[i].set.frames[cam]) {
        best = i;
        best_d = d;
      }
    }
    if (best < open_.size()) {
      index = best;
    } else {
      size_t pos = 0;
      for (; pos < open_.size(); ++pos)
        if (!open_[pos].set.by_trigger && open_[pos].set.reference_host_ns > t) break;
      OpenSet s;
      s.set.key = -1;  // numbered at delivery
      s.set.by_trigger = false;
      s.set.reference_host_ns = t;
      s.set.frames.resize(options_.num_cameras);
      s.first_arrival_ns = now;
      index = pos;
      open_.insert(open_.begin() + pos, std::move(s));
    }
  }
  OpenSet& s = open_[index];
  if (s.set.frames[cam]) {
    stats_.cameras[cam].dropped++;  // duplicate for this set
    return;
  }
  s.set.frames[cam] = std::move(frame);
  s.present++;
  if (s.present == options_.num_cameras) {
    // Every camera delivers in order, so an older set still open now can only
    // be missing frames that will never come: close those first (in order).
    const bool trig = s.set.by_trigger;
    size_t i = 0;
    while (i < open_.size()) {
      if (open_[i].set.by_trigger == trig &&
          (trig ? open_[i].set.key <= open_[index].set.key
                : open_[i].set.reference_host_ns <= open_[index].set.reference_host_ns)) {
        const bool is_target = (i == index);
        CloseLocked(i, false);
        if (is_target) break;
        --index;
      } else {
        ++i;
      }
    }
  }
  while (static_cast<int>(open_.size()) > options_.max_open_sets) CloseLocked(0, true);
}

void FrameSynchronizer::CloseLocked(size_t index, bool timed_out) {
  OpenSet s = std::move(open_[index]);
  open_.erase(open_.begin() + index);
  const int64_t now = HostNowNs();
  if (s.set.by_trigger)
    last_closed_trigger_key_ = std::max(last_closed_trigger_key_, s.set.key);
  else
    last_closed_time_ns_ = std::max(last_closed_time_ns_, s.set.reference_host_ns);
  const bool complete = s.present == options_.num_cameras;
  if (!complete)
    for (int c = 0; c < options_.num_cameras; ++c)
      if (!s.set.frames[c]) stats_.cameras[c].missing++;
  if (complete) {
    stats_.sets_complete++;
  } else if (options_.partial_policy == PartialPolicy::kDeliverPartial) {
    stats_.sets_partial++;
  } else {
    stats_.sets_dropped++;
    return;  // frames released here
  }
  if (!s.set.by_trigger) s.set.key = next_time_key_++;
  s.set.delivered_host_ns = now;
  for (const auto& f : s.set.frames)
    if (f) latency_.Add(now - f.info().host_timestamp_ns);
  ready_.push_back(std::move(s.set));
  (void)timed_out;
}

void FrameSynchronizer::Poll(int64_t now_ns) {
  std::lock_guard<std::mutex> lock(mutex_);
  // Sets are closed oldest first; a timed-out set forces out older ones.
  size_t last_timed_out = open_.size();
  for (size_t i = 0; i < open_.size(); ++i)
    if (now_ns - open_[i].first_arrival_ns >= options_.set_timeout_ns) last_timed_out = i;
  if (last_timed_out == open_.size()) return;
  for (size_t k = 0; k <= last_timed_out; ++k) CloseLocked(0, true);
}

bool FrameSynchronizer::Next(FrameSet* set) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (ready_.empty()) return false;
  *set = std::move(ready_.front());
  ready_.pop_front();
  return true;
}

void FrameSynchronizer::Flush() {
  std::lock_guard<std::mutex> lock(mutex_);
  while (!open_.empty()) CloseLocked(0, true);
}

SynchronizerStatistics FrameSynchronizer::statistics() const {
  std::lock_guard<std::mutex> lock(mutex_);
  SynchronizerStatistics s = stats_;
  s.receive_to_set = latency_.Summary();
  s.open_sets = static_cast<int>(open_.size());
  return s;
}

ClockMapping FrameSynchronizer::clock_mapping(int camera) const {
  std::lock_guard<std::mutex> lock(mutex_);
  return clocks_.at(camera).mapping;
}

}  // namespace conetrack::drivers
