// One interface for every camera source: Aravis (GigE Vision / USB3 Vision),
// libdc1394 (IIDC FireWire), video files / image sequences, synthetic rig.
//
// Life cycle: construct with a CameraConfig (CreateCameraSource) -> Open()
// (finds the device, applies and checks the configuration) -> Start() (receive
// thread runs, frames flow into ring()) -> Stop() -> destroy. Open/Start/Stop
// are called from one controlling thread. Frames are consumed from ring() by
// one consumer thread (normally the Acquisition's collector). statistics() and
// state() may be read from any thread at any time.
//
// Faults: a camera that goes silent (no frame for stall timeout while frames
// are expected) or loses its control channel moves to ConnectionState::kLost;
// with auto_reconnect the source re-opens the same device (same id) on its
// own, counting disconnects/reconnects. Nothing throws on hardware faults.
//
// Configuration errors name the camera and the setting, e.g.
//   camera 'cam2' (aravis id '127.0.0.3'): pixel_format 'RGB8' is not supported
//   (supported: Mono8, BayerRG8, BayerGR8, BayerGB8, BayerBG8)
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>
#include <opencv2/core.hpp>

#include "drivers/frame.h"
#include "drivers/frame_pool.h"
#include "drivers/latency_stats.h"
#include "drivers/trigger.h"

namespace conetrack::drivers {

enum class DriverKind { kAravis, kDc1394, kVideo, kSynthetic };
const char* DriverKindName(DriverKind kind);  // "aravis", "dc1394", "video", "synthetic"
bool ParseDriverKind(const std::string& name, DriverKind* kind);

enum class TriggerMode {
  kFreeRun,   // the camera's own frame rate
  kSoftware,  // GenICam TriggerSoftware, sent by a SoftwareTrigger
  kHardware,  // an input line (trigger_source, e.g. "Line0") fed by a GpioTrigger
};
const char* TriggerModeName(TriggerMode mode);  // "free-run", "software", "hardware"
bool ParseTriggerMode(const std::string& name, TriggerMode* mode);

struct RegionOfInterest {
  int x = 0, y = 0;
  int width = 0, height = 0;  // 0: full sensor (minus x/y)
};

struct CameraConfig {
  std::string name;  // label used in messages and statistics, e.g. "cam0"
  DriverKind driver = DriverKind::kAravis;
  // Which device:
  //   aravis: an Aravis device id ("Aravis-Fake-GV01"), a serial number, a
  //           user-defined name or an IPv4 address ("192.168.1.20");
  //   dc1394: the camera GUID in hex ("0x00b09d0100a1b2c3") or "" for the first;
  //   video:  a video file, or an image-sequence pattern ("img_%04d.png");
  //   synthetic: ignored (the index in the rig is the camera index).
  std::string id;
  PixelFormat pixel_format = PixelFormat::kMono8;
  RegionOfInterest roi;
  double exposure_us = -1;      // < 0: leave the camera's value
  double gain_db = -1;          // < 0: leave the camera's value
  double frame_rate_hz = 30.0;  // free-run rate; expected trigger rate otherwise
  TriggerMode trigger_mode = TriggerMode::kFreeRun;
  std::string trigger_source = "Line0";  // hardware trigger input line
  int packet_size_bytes = 0;    // GigE: 0 = let Aravis negotiate
  int socket_buffer_bytes = 0;  // GigE: 0 = Aravis automatic
  int ring_capacity = 8;        // frames queued before dropping the oldest
  int stream_buffers = 8;       // buffers lent to the driver (Aravis/DMA ring)
  // Pooled buffers allowed to be held downstream of the ring (synchroniser
  // open sets, output queue, consumer). Pool size = stream_buffers +
  // ring_capacity + downstream_buffers.
  int downstream_buffers = 24;
  int pool_size() const { return stream_buffers + ring_capacity + downstream_buffers; }
  // A camera is declared lost after this long without a frame while frames are
  // expected; 0 = automatic: max(500 ms, 6 frame periods) (250 ms gave false
  // alarms on a loaded 2-core host).
  double stall_timeout_ms = 0;
  // Software trigger hand-shake (CameraSource::AwaitOutstandingFrame): the
  // fire for pulse k+1 waits at most this long for pulse k's frame; < 0:
  // automatic, 3/4 of the trigger period; 0: never wait (a camera whose
  // frames take longer than a period to arrive, e.g. a large sensor on a
  // slow link). Fires sent with a frame still outstanding are numbered by
  // the camera-clock match.
  double software_trigger_hold_ms = -1;
  bool auto_reconnect = true;
  double reconnect_interval_ms = 250;
  bool realtime_priority = true;  // raise the receive/stream thread priority if allowed
  bool loop = false;              // video: restart at the end
  bool paced = true;              // video/synthetic: deliver at frame_rate_hz (else as fast as consumed)

  // Checks the values that do not need the device (names the camera and the
  // field). Device-dependent checks happen in Open().
  bool IsValid(std::string* error) const;
  double effective_stall_timeout_ms() const;
};

// Parses one camera entry, e.g.
//   {"name": "cam0", "driver": "aravis", "id": "127.0.0.2", "pixel_format": "Mono8",
//    "roi": [0, 0, 800, 600], "exposure_us": 5000, "gain_db": 0, "frame_rate_hz": 30,
//    "trigger": "software", "trigger_source": "Line0", "packet_size": 1500,
//    "socket_buffer": 0, "ring_capacity": 8}
// Unknown keys are errors. `where` prefixes messages (e.g. "rig.json: cameras[2]").
bool ParseCameraConfig(const nlohmann::json& j, const std::string& where, CameraConfig* config,
                       std::string* error);

// The video driver's conversion of a decoded image (cv::VideoCapture: 8-bit BGR, BGRA or grey) to the 8-bit grey
// frames every source delivers; `out` keeps its buffer when it has in's size and type CV_8UC1.
void DecodedToGrey(const cv::Mat& in, cv::Mat& out);

enum class ConnectionState { kClosed, kOpen, kStreaming, kLost, kReconnecting };
const char* ConnectionStateName(ConnectionState state);

struct CameraStatistics {
  int camera_index = -1;
  std::string name;
  ConnectionState state = ConnectionState::kClosed;
  uint64_t frames_received = 0;     // frames handed to the ring (complete or not)
  uint64_t frames_incomplete = 0;   // of which status != kComplete
  uint64_t frames_missing = 0;      // gaps in camera_frame_id (frames the camera sent but we never got)
  uint64_t frames_dropped_ring = 0; // dropped oldest by the ring (slow consumer)
  uint64_t frames_dropped_no_buffer = 0;  // arrived with no free pooled buffer
  uint64_t disconnects = 0;         // times the camera was declared lost
  uint64_t reconnects = 0;          // successful automatic re-opens
  uint64_t rescans = 0;             // device-list re-scans on a hot-plug arrival (aravis)
  double fps = 0;                   // received frames per second over the last ~1 s
  int queue_fill = 0;               // frames waiting in the ring
  int queue_capacity = 0;
  LatencySummary arrival_to_pop;    // host reception -> consumer pop
  int64_t last_frame_host_ns = 0;
  // Driver-reported (Aravis ArvStream statistics; 0 when not applicable).
  uint64_t driver_completed = 0;
  uint64_t driver_failures = 0;
  uint64_t driver_underruns = 0;
  uint64_t driver_missing_packets = 0;
  uint64_t driver_resent_packets = 0;
  // Software trigger hand-shake (CameraSource::AwaitOutstandingFrame).
  uint64_t trigger_fires_held = 0;        // fires that waited for the previous frame
  uint64_t trigger_fires_overlapped = 0;  // fires sent with the previous frame still missing
  std::string last_error;           // the most recent fault, human-readable
};

struct CameraInfo {
  std::string vendor, model, serial, device_id;
  int sensor_width = 0, sensor_height = 0;
};

class CameraSource {
 public:
  virtual ~CameraSource() = default;

  // Finds the device and applies the configuration. On failure returns false
  // with a message naming the camera and the setting (or listing the devices
  // that were found when the camera is unknown).
  virtual bool Open(std::string* error) = 0;
  virtual bool Start(std::string* error) = 0;
  virtual void Stop() = 0;

  // Queue of received frames (one consumer).
  FrameRing& ring() { return *ring_; }
  virtual CameraStatistics statistics() const = 0;
  virtual ConnectionState state() const = 0;
  virtual CameraInfo info() const = 0;
  const CameraConfig& config() const { return config_; }
  int camera_index() const { return camera_index_; }

  // A device appeared on a bus (USB hot-plug arrival, see usb_hotplug.h): a
  // source whose camera is lost re-scans and tries to re-open it now rather
  // than at its next periodic retry. Any thread; returns at once.
  virtual void RequestRescan() {}
  // Software trigger (GenICam TriggerSoftware) for pulse `sequence`; false
  // when not supported or on a communication error. Safe to call from the
  // trigger thread. A successful fire is remembered so that the frame it
  // produces gets exactly this trigger_sequence (see TriggerSequenceFor).
  virtual bool FireSoftwareTrigger(int64_t sequence) { return false; }
  // Frames get trigger_sequence from this log (software/hardware trigger).
  void SetTriggerLog(std::shared_ptr<const TriggerLog> log, int64_t trigger_period_ns) {
    std::atomic_store(&trigger_log_, std::move(log));
    trigger_period_ns_ = trigger_period_ns;
  }
  // Forget recorded fires and the frame-counter continuity (after a
  // reconnection, or after priming a software-triggered camera).
  void ResetTriggerAssociation();
  // Software-trigger hand-shake counters (see AwaitOutstandingFrame): fires
  // held back until the previous fire's frame had arrived, and fires sent
  // anyway because that frame was still missing after the hold limit.
  uint64_t trigger_fires_held() const { return fires_held_.load(); }
  uint64_t trigger_fires_overlapped() const { return fires_overlapped_.load(); }
  // Called by the consumer after each ring pop (latency bookkeeping).
  void NotePopped(const FrameRef& frame);
  LatencySummary pop_latency() const { return pop_latency_.Summary(); }

 protected:
  CameraSource(CameraConfig config, int camera_index)
      : config_(std::move(config)), camera_index_(camera_index),
        ring_(std::make_unique<FrameRing>(config_.ring_capacity)) {}
  // trigger_sequence for the next frame, which arrived at host_ns after
  // `skipped` frames the camera sent but we never received (frame-id gap).
  // Software trigger: the sequence of the matching fire (the camera makes one
  // frame per trigger, in order). With the hand-shake (AwaitOutstandingFrame)
  // only one fire is queued and it is the match; with several queued (a fire
  // sent after the hold limit), see the camera-clock match below; without a
  // camera timestamp, fires older than one trigger period at the frame's
  // arrival produced no frame (the camera missed them) and are discarded, so
  // a frame must arrive within one period of its trigger. Hardware trigger: the
  // first frame is matched by time to the trigger log, the following ones by
  // continuity of the camera's frame counter (checked against the log).
  // Free run: -1. Called from the receive thread only.
  //
  // With the frame's camera timestamp (camera_ns != 0), the software-trigger
  // match does not depend on the transport latency: the fire chosen is the
  // queued one whose time since the previously matched fire best equals the
  // camera-clock time since the previous frame, so a fire the camera merged or
  // ignored is skipped even when frames arrive more than a period late.
  int64_t TriggerSequenceFor(int64_t host_ns, uint64_t skipped) { return TriggerSequenceFor(host_ns, skipped, 0); }
  int64_t TriggerSequenceFor(int64_t host_ns, uint64_t skipped, int64_t camera_ns);
  // Records a software trigger about to be sent (from the trigger thread,
  // before sending: the frame may arrive before the command returns), and
  // withdraws it when the command failed and the record is still unused.
  void NoteTriggerFired(int64_t sequence);
  void WithdrawTriggerFired(int64_t sequence);
  // Software-trigger hand-shake, called by FireSoftwareTrigger before it
  // sends the command: waits up to timeout_ns until every fire recorded so
  // far has been matched to a frame. With at most one fire outstanding per
  // camera, the frame that arrives next can only answer that fire, so the
  // association needs no timing at all, and a camera never receives a trigger
  // while it has not yet acted on the previous one (ArvGvFakeCamera merges
  // such triggers; a real camera may ignore them). Returns false (counted in
  // trigger_fires_overlapped) when the limit passed with a fire outstanding:
  // the fire is then sent anyway, and TriggerSequenceFor falls back to the
  // camera-clock match.
  bool AwaitOutstandingFrame(int64_t timeout_ns);

  CameraConfig config_;
  int camera_index_;
  std::unique_ptr<FrameRing> ring_;
  std::shared_ptr<const TriggerLog> trigger_log_;
  std::atomic<int64_t> trigger_period_ns_{0};
  LatencyWindow pop_latency_;

 private:
  std::mutex fired_mutex_;
  std::condition_variable fired_cv_;  // a recorded fire was matched, withdrawn or forgotten
  std::atomic<uint64_t> fires_held_{0}, fires_overlapped_{0};
  struct Fired {
    int64_t sequence = -1;
    int64_t host_ns = 0;
  };
  std::vector<Fired> fired_ = std::vector<Fired>(256);  // circular FIFO of fired triggers
  int fired_head_ = 0, fired_count_ = 0;
  int64_t last_sequence_ = -1;
  int64_t last_camera_ns_ = 0;     // camera timestamp of the last software-triggered frame
  int64_t last_fire_host_ns_ = 0;  // host time of the fire it was matched to
};

// Synthetic source: renders frame `frame_index` of camera `camera` into
// grey_out (CV_8UC1, preallocated to the configured size; write into it, do
// not reallocate). Called from the source's own thread.
using RenderFn = std::function<void(int camera, int64_t frame_index, cv::Mat& grey_out)>;

struct SourceOptions {
  RenderFn render;           // required for DriverKind::kSynthetic
  int synthetic_width = 0;   // synthetic image size (0: roi or 640x480)
  int synthetic_height = 0;
};

// Creates the source for config.driver (after config.IsValid()). Returns null
// with a message when the driver is not built in (e.g. libdc1394 missing) or
// the config is invalid.
std::unique_ptr<CameraSource> CreateCameraSource(const CameraConfig& config, int camera_index,
                                                 const SourceOptions& options, std::string* error);

// Human-readable list of visible Aravis devices ("id (vendor model serial addr)").
std::vector<std::string> ListAravisDevices();

}  // namespace conetrack::drivers
