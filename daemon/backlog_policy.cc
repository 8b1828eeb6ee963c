#include "daemon/backlog_policy.h"

#include <algorithm>

namespace conetrack::daemon {

BacklogPolicy::BacklogPolicy(int depth, double fps)
    : depth_(std::max(1, depth)),
      period_ms_(1000.0 / std::max(1.0, fps)),
      stall_ms_(3 * period_ms_),
      // One second of sets: the cores are shared with a running recovery, the silhouette stage and, in
      // simulation, the renderer.
      grow_slack_(std::max(2, static_cast<int>(fps))) {}

bool BacklogPolicy::ShouldTrim(int queue_size, int64_t now_ns, bool stopping, bool* cut_back) {
  if (cut_back) *cut_back = false;
  if (stopping) {  // what is still queued is not waited for (counted as dropped, not as a cut-back)
    draining_ = false;
    return true;
  }
  if (draining_ && (queue_size <= depth_ || queue_size > drain_start_size_ + grow_slack_ ||
                    now_ns > drain_deadline_ns_)) {
    draining_ = false;
    if (cut_back) *cut_back = queue_size > depth_;
  }
  return !draining_;
}

bool BacklogPolicy::OnFit(double fit_ms, bool tracking, int queue_size, int64_t now_ns) {
  const bool stall = fit_ms > stall_ms_;
  const bool slow = stall || (fit_ms > period_ms_ && recent_ms_ >= 0 && recent_ms_ < 0.5 * period_ms_);
  if (tracking && !stall) recent_ms_ = recent_ms_ < 0 ? fit_ms : recent_ms_ + (fit_ms - recent_ms_) / 16;
  // Only a slow fit that ends tracking is bridged (a failed initialisation is retried on the newest set, not on
  // the sets queued behind it), and only the first of a drain.
  if (draining_ || !slow || !tracking || queue_size <= depth_) return false;
  draining_ = true;
  drain_start_size_ = queue_size;
  // A drain may last twice as long as the fit it follows (at least 2 s): a tracker faster than the frame rate
  // drains the sets of a stall in a fraction of it (idle: 36 sets of a 1.2 s initialisation in ~0.35 s), but
  // hand-overs (their catch-up waits) and recoveries share the cores.
  drain_deadline_ns_ = now_ns + static_cast<int64_t>(std::max(2 * fit_ms, 2000.0) * 1e6);
  return true;
}

}  // namespace conetrack::daemon
