// Frame-set synchroniser: groups one frame per camera into a FrameSet.
//
// Grouping key:
//   - kByTriggerSequence: frames with the same trigger_sequence form a set
//     (hardware or software trigger). Frames with sequence -1 are refused and
//     counted as dropped.
//   - kByTimestamp: free-running cameras. A frame joins the open set whose
//     reference time is within timestamp_tolerance_ns of the frame's time,
//     else opens a new set. The frame's time is its camera timestamp mapped to
//     the host clock (ClockMapping) when use_camera_clock is set and the
//     mapping is established, else its host arrival time.
//   - kAuto: by trigger sequence when the frame has one, else by timestamp.
//
// Delivery: a set is delivered as soon as it is complete; sets are delivered
// in increasing key order. A set still incomplete set_timeout_ns after its
// first frame arrived (or when max_open_sets newer sets are open) is delivered
// as partial (missing cameras have an empty FrameRef) or dropped, according to
// partial_policy. A frame for a set already delivered or dropped is "late" and
// discarded; a second frame from the same camera for an open set is a
// duplicate and discarded (counted as dropped).
//
// Counters per camera: missing (absent from a delivered or dropped set), late,
// dropped. Plus sets complete / partial / dropped and the receive-to-set
// latency (host arrival of each frame -> delivery of its set).
//
// Clock mapping: for every camera, host_ns ~= offset_ns + (1 + drift) *
// (camera_ns - camera_ref_ns), estimated from (camera_timestamp_ns,
// host_timestamp_ns) pairs by a robust linear fit (least squares, then refit on
// samples within 3 MAD of the line, over the last `clock_window` frames).
// Transport latency makes host - camera noisy and biased positive; the offset
// therefore includes the median transport latency (documented, not removed).
//
// Thread-safety: AddFrame may be called from several threads; Poll/Next from
// one consumer thread; statistics()/clock_mapping() from any thread.
#pragma once

#include <cstdint>
#include <deque>
#include <functional>
#include <mutex>
#include <string>
#include <vector>

#include "drivers/frame_pool.h"
#include "drivers/latency_stats.h"

namespace conetrack::drivers {

struct FrameSet {
  int64_t key = -1;              // trigger sequence, or timestamp-set number
  bool by_trigger = false;       // key is a trigger sequence
  int64_t reference_host_ns = 0; // time of the first frame of the set (host clock)
  int64_t delivered_host_ns = 0; // when the synchroniser released it
  std::vector<FrameRef> frames;  // one slot per camera; empty when missing
  int num_present() const;
  bool complete() const { return num_present() == static_cast<int>(frames.size()); }
};

enum class GroupingMode { kByTriggerSequence, kByTimestamp, kAuto };
enum class PartialPolicy { kDeliverPartial, kDrop };

struct SynchronizerOptions {
  int num_cameras = 0;
  GroupingMode grouping = GroupingMode::kAuto;
  int64_t timestamp_tolerance_ns = 5'000'000;  // kByTimestamp: half a period is a good choice
  bool use_camera_clock = false;               // kByTimestamp: group on mapped camera time
  int64_t set_timeout_ns = 200'000'000;        // incomplete set waits at most this long
  PartialPolicy partial_policy = PartialPolicy::kDeliverPartial;
  int max_open_sets = 16;                      // older sets are forced out beyond this
  int clock_window = 256;                      // samples per camera for the clock fit
  bool IsValid(std::string* error) const;
};

// host_ns = offset_ns + (1 + drift) * (camera_ns - camera_ref_ns)
struct ClockMapping {
  bool valid = false;
  int64_t camera_ref_ns = 0;
  double offset_ns = 0;  // host time at camera_ref_ns
  double drift = 0;      // dimensionless (ppm * 1e-6)
  double residual_rms_ns = 0;
  int num_samples = 0;
  int64_t CameraToHost(int64_t camera_ns) const;
};

struct SynchronizerCameraCounters {
  uint64_t frames_in = 0;
  uint64_t missing = 0;
  uint64_t late = 0;
  uint64_t dropped = 0;
};

struct SynchronizerStatistics {
  uint64_t sets_complete = 0;
  uint64_t sets_partial = 0;   // delivered incomplete
  uint64_t sets_dropped = 0;   // incomplete and dropped by policy
  std::vector<SynchronizerCameraCounters> cameras;
  LatencySummary receive_to_set;  // frame host arrival -> set delivery
  int open_sets = 0;
};

// Robust line fit of host time against camera time (exposed for tests and
// for other clock pairs, e.g. GPIO edge timestamps).
ClockMapping FitClockMapping(const std::vector<int64_t>& camera_ns, const std::vector<int64_t>& host_ns);

class FrameSynchronizer {
 public:
  explicit FrameSynchronizer(SynchronizerOptions options);

  // Takes a frame (from any camera). Completed sets become available to Next().
  void AddFrame(FrameRef frame);
  // Applies timeouts at time now_ns (host clock); call regularly.
  void Poll(int64_t now_ns);
  // Pops the next deliverable set (in key order). False if none.
  bool Next(FrameSet* set);
  // Delivers or drops (policy) every open set, e.g. at shutdown.
  void Flush();

  SynchronizerStatistics statistics() const;
  ClockMapping clock_mapping(int camera) const;
  const SynchronizerOptions& options() const { return options_; }

 private:
  struct OpenSet {
    FrameSet set;
    int64_t first_arrival_ns = 0;
    int present = 0;
  };
  void AddLocked(FrameRef frame);
  void CloseLocked(size_t index, bool timed_out);
  void UpdateClockLocked(const FrameInfo& info);
  int64_t FrameTimeLocked(const FrameInfo& info) const;

  SynchronizerOptions options_;
  mutable std::mutex mutex_;
  std::deque<OpenSet> open_;       // sorted by key
  std::deque<FrameSet> ready_;
  int64_t last_closed_trigger_key_ = -1;
  int64_t last_closed_time_ns_ = INT64_MIN;  // timestamp mode: reference of last closed set
  int64_t next_time_key_ = 0;
  SynchronizerStatistics stats_;
  LatencyWindow latency_;
  struct ClockSamples {
    std::vector<int64_t> camera_ns, host_ns;  // circular, clock_window
    int next = 0;
    int count = 0;
    ClockMapping mapping;
    int since_fit = 0;
  };
  std::vector<ClockSamples> clocks_;
};

}  // namespace conetrack::drivers
