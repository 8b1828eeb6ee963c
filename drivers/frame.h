// Frame metadata shared by every camera source.
//
// Purpose: a Frame is one image from one camera, as handed from a driver to the
// ring buffer, the synchroniser and the silhouette stage. The pixel data lives
// in a pooled buffer (see frame_pool.h); this header only describes it.
//
// Units and clocks:
//   - camera_timestamp_ns: the camera's own clock (GigE Vision timestamp, IIDC
//     cycle timer, video-file position, synthetic frame time), in nanoseconds.
//     Its origin and rate are the camera's; the synchroniser estimates the
//     mapping to the host clock (ClockMapping in synchronizer.h).
//   - host_timestamp_ns: CLOCK_MONOTONIC of the host when the driver received
//     the last byte of the frame (HostNowNs()).
//   - trigger_sequence: the number of the trigger pulse (GPIO or software) that
//     exposed this frame, or -1 when unknown (free run, no trigger log).
//
// Pixel layout: the pipeline always sees 8-bit grey, row-major, `stride` bytes
// per row (stride >= width). Bayer sources are debayered to grey by the driver;
// `source_pixel_format` says what came over the wire.
//
// Thread-safety: plain value type.
#pragma once

#include <cstdint>
#include <string>

namespace conetrack::drivers {

// Pixel formats a source may deliver on the wire. The pooled image is always
// kMono8 after conversion.
enum class PixelFormat {
  kMono8,
  kBayerRG8,
  kBayerGR8,
  kBayerGB8,
  kBayerBG8,
};

// "Mono8", "BayerRG8", ... (GenICam PixelFormat names).
const char* PixelFormatName(PixelFormat format);
// Parses a GenICam name (case-sensitive, as above). Returns false if unknown.
bool ParsePixelFormat(const std::string& name, PixelFormat* format);

// Completeness of a received frame. Hardware faults are status values, never
// exceptions: an incomplete frame still reaches the pipeline (with its pixels
// partly stale) so that it is counted and attributed, and consumers decide.
enum class FrameStatus {
  kComplete,    // every byte received
  kIncomplete,  // packets missing (GigE), truncated DMA buffer, short read
  kTimeout,     // the driver gave up waiting for the rest of the frame
  kError,       // any other driver-reported failure
};
const char* FrameStatusName(FrameStatus status);

struct FrameInfo {
  int camera_index = -1;           // index of the camera in the rig (0-based)
  uint64_t camera_frame_id = 0;    // the camera's own frame counter (GVSP block id, ...)
  int64_t camera_timestamp_ns = 0; // camera clock, see above
  int64_t host_timestamp_ns = 0;   // CLOCK_MONOTONIC at reception
  int64_t trigger_sequence = -1;   // trigger pulse number, -1 when unknown
  PixelFormat source_pixel_format = PixelFormat::kMono8;  // format on the wire
  int width = 0;                   // pixels
  int height = 0;                  // pixels
  int stride = 0;                  // bytes per row of the grey image
  FrameStatus status = FrameStatus::kComplete;
};

// CLOCK_MONOTONIC now, in nanoseconds (the host clock of every host_timestamp_ns).
int64_t HostNowNs();

}  // namespace conetrack::drivers
