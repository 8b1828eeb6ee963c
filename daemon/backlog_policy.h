// BacklogPolicy: when the tracker stage keeps the frame sets queued behind a
// slow fit ("draining") and when it drops them (daemon/pipeline.cc).
//
// Purpose: the daemon's queues hold queue_depth sets (default 1), so a stage
// always takes the newest set and latency stays bounded; a full queue drops
// its oldest set. The tracker's input queue may hold more (the backlog,
// pipeline.tracker_backlog) to bridge *stalls*, not sustained overload:
//   - A fit that ended tracking and took longer than three frame periods (the
//     start-up initialisation, a recovery) starts a drain: the sets queued
//     behind it are tracked in order instead of trimmed.
//   - So does a fit of more than one period when the recent fits average under
//     half a period (an exponential mean over the fits of at most three
//     periods that ended tracking, weight 1/16 per fit): a tracker with room
//     to spare catches up the one or two sets that arrived behind it, which a
//     depth-1 queue would drop. A sustained overload (fits of about a period
//     or more) keeps that mean high and is not queued.
//   - A drain ends when the backlog is down to queue_depth; it is cut back
//     (the oldest sets dropped down to queue_depth) when the backlog grows by
//     more than one second of sets beyond its size at the slow fit, when it
//     is not drained after twice the slow fit's duration (at least 2 s), or
//     when the pipeline stops.
//   - Only the first slow fit of a drain sets its limits: repeated slow fits
//     must not hold the backlog full.
//
// Units: milliseconds (fit costs), nanoseconds of a monotonic clock (now_ns).
// Thread-safety: none; one instance per tracker thread.
#pragma once

#include <cstdint>

namespace conetrack::daemon {

class BacklogPolicy {
 public:
  // depth: pipeline.queue_depth (>= 1); fps: the trigger rate (frame period = 1000 / fps ms).
  BacklogPolicy(int depth, double fps);

  // Before each pop: whether the queue is to be trimmed to depth() (not draining). Ends a drain that is done or
  // must be cut back; *cut_back (may be null) is set when a drain ends with sets beyond depth() to be dropped.
  // Stopping ends any drain (not counted as a cut-back).
  bool ShouldTrim(int queue_size, int64_t now_ns, bool stopping, bool* cut_back = nullptr);

  // After each fit: its cost, whether it ended tracking, the queue's size now. Returns true when it starts a drain.
  bool OnFit(double fit_ms, bool tracking, int queue_size, int64_t now_ns);

  bool draining() const { return draining_; }
  int drain_start_size() const { return drain_start_size_; }
  int depth() const { return depth_; }
  double recent_fit_ms() const { return recent_ms_; }  // < 0: no fit yet

 private:
  int depth_;
  double period_ms_, stall_ms_;
  int grow_slack_;
  double recent_ms_ = -1;
  bool draining_ = false;
  int drain_start_size_ = 0;
  int64_t drain_deadline_ns_ = 0;
};

}  // namespace conetrack::daemon
