// Daemon-side frame sets: what flows from acquisition (or replay) through the
// silhouette stage and the tracker to the outputs and the recorder.
//
// Purpose: a self-contained copy of one synchronised set (one grey image per
// camera plus its metadata), independent of the drivers' pooled buffers so
// that a slow stage or the recorder never starves a camera's frame pool, and
// so that a recorded session re-enters the pipeline exactly as live sets did.
//
// Units: nanoseconds on the host's CLOCK_MONOTONIC (drivers::HostNowNs) for
// host times, the camera's clock for camera_time_ns. Images are CV_8UC1.
// Thread-safety: immutable once published (passed as shared_ptr<const>).
#pragma once

#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <vector>

namespace conetrack::daemon {

struct CameraFrame {
  bool present = false;          // false: the camera delivered nothing for this set
  int status = 0;                // drivers::FrameStatus as int (0 complete)
  uint64_t camera_frame_id = 0;  // the camera's own counter
  int64_t camera_time_ns = 0;    // camera clock
  int64_t host_time_ns = 0;      // reception, host clock
  int64_t trigger = -1;          // trigger pulse number, -1 unknown
  cv::Mat grey;                  // CV_8UC1, empty when !present
};

struct FrameSet {
  uint64_t number = 0;           // frame set number, 0-based, assigned at acquisition
  int64_t trigger = -1;          // trigger pulse number of the set (-1 unknown)
  int64_t trigger_time_ns = 0;   // host time of the trigger (or first frame's arrival)
  int64_t acquired_time_ns = 0;  // host time the set left the synchroniser
  std::vector<CameraFrame> cameras;   // one per rig camera, rig order
  std::vector<double> ground_truth;   // simulation only: the true 54 parameters (else empty)
  uint64_t camera_frames_dropped = 0; // cumulative frames lost before synchronisation (drivers)
  int num_present() const {
    int n = 0;
    for (const auto& c : cameras) n += c.present;
    return n;
  }
};
using FrameSetPtr = std::shared_ptr<const FrameSet>;

}  // namespace conetrack::daemon
