// A rig of fake GigE Vision cameras on loopback (tool `conetrack fake-rig` and
// the integration-test fixture).
//
// Each camera is an ArvGvFakeCamera from libaravis, bound to its own loopback
// address 127.0.0.<first_host + i> (added to `lo` with `ip addr add ... dev lo`
// when missing, which needs CAP_NET_ADMIN; addresses this object added are
// removed again on destruction). The cameras speak real GVCP/GVSP.
//
// Image content: through arv_fake_camera_set_fill_pattern. Without a render
// function, a test pattern with the frame counter burnt in: the counter (the
// number of frames this fake camera has generated since it was created, 32
// bits) and the camera index are drawn as binary blocks along the top rows
// (DecodeFramePattern reads them back), over a mid-grey background with a
// moving ramp. With a render function, its image (the synthetic rig view of
// that camera) and the counter blocks in the top rows.
//
// Limits of ArvGvFakeCamera (libaravis 0.8): it sends frames free-running or
// on TriggerSoftware only; when TriggerSource is Line0 it sends nothing, so the
// hardware-trigger path is tested with the fake GPIO line instead. Packet loss
// is emulated with its "gvsp-lost-ratio" property (leader, data and trailer
// packets are dropped at random with that probability).
//
// Stalled triggers: ArvGvFakeCamera's thread (Aravis 0.8.26) computes its
// g_poll timeout as (next_timestamp_us - g_get_real_time ()) / 1000 with an
// unsigned next_timestamp_us; when the thread reaches that line just after
// the boundary it was waiting for, the difference wraps and the thread sleeps
// the full 100 ms clamp, with a TriggerSoftware already written to its
// register, until some GVCP packet wakes it (measured: register 1 for 56 ms,
// cleared 0.35 ms after the next trigger's write, one frame for the two). The
// rig's waker thread reads each camera's TriggerSoftware register every
// millisecond and, when it has been pending for 1.5 poll intervals, sends
// the camera one GVCP READREG packet, which ends its g_poll.
//
// Thread-safety: control methods from one thread. The fill callback runs on
// the fake camera's thread; the waker on its own.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <thread>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "drivers/camera_source.h"

namespace conetrack::drivers {

struct FakeRigOptions {
  int num_cameras = 6;
  int first_host = 2;       // camera i listens on 127.0.0.(first_host + i)
  int width = 800;          // image size set on the fake cameras
  int height = 600;
  std::string serial_prefix = "CT";  // serial = prefix + index ("CT0", "CT1", ...)
  RenderFn render;          // optional synthetic images
  // SCHED_FIFO for the fake cameras' threads when allowed. Off by default:
  // ArvGvFakeCamera's thread polls for triggers, and six of them at SCHED_FIFO
  // starve the receivers' stream threads on a 2-core host (measured: 0 of
  // ~300 frames per camera received).
  bool realtime_priority = false;
  // Nice value for the fake cameras' threads when realtime_priority is off
  // (applied to the thread the first time it builds a frame; needs root for
  // < 0, silently kept at 0 otherwise). The fake cameras stand in for cameras
  // that have processors of their own: at nice 0 they compete with every
  // other job on the host, and a fake camera thread stalled for 40-60 ms (a
  // build on the other core) acts on a trigger late or merges two.
  int nice = -10;
  // How often a fake camera in trigger mode looks at its TriggerSoftware
  // register (arv_fake_camera_set_trigger_frequency). ArvGvFakeCamera's
  // thread waits for the next 1/trigger_poll_hz boundary with g_poll and a
  // timeout in whole milliseconds, so it busy-polls the last millisecond of
  // every interval: at 1000 Hz each fake camera spins a whole core (six of
  // them starved everything else on a 2-core host and stalled their own
  // threads for 40-60 ms, which made them merge triggers). At 100 Hz a camera
  // spins ~10 % of the time and answers a trigger within 10 ms. Must exceed
  // the trigger rate (Aravis's default, 25 Hz, merges triggers at 30 Hz).
  double trigger_poll_hz = 100.0;
  // Wake a fake camera that sits on a pending software trigger (see
  // FakeGigeRig: Aravis 0.8.26's ArvGvFakeCamera sometimes sleeps 100 ms in
  // g_poll with a trigger pending, and then merges it with the next one).
  bool wake_stalled_triggers = true;
};

// What one fake camera did (read from its side, for tests and the CLI).
struct FakeCameraStats {
  uint64_t frames_generated = 0;  // fill-pattern calls (frames the camera built)
  // Shortest host-clock interval between two consecutive frames built since
  // the last ResetTimingStats() (0: fewer than two). With a trigger period T,
  // a value well below T means the camera's thread was delayed and then built
  // two frames close together: its timestamps no longer tell its triggers apart.
  int64_t min_build_interval_ns = 0;
  // Times the rig woke this camera because a software trigger had been
  // pending for more than 1.5 poll intervals (FakeRigOptions::wake_stalled_triggers).
  uint64_t trigger_wakeups = 0;
};

class FakeGigeRig {
 public:
  explicit FakeGigeRig(FakeRigOptions options);
  ~FakeGigeRig();

  // Adds the loopback addresses if needed and starts every camera. Errors say
  // which address could not be added or bound, and what to do (run as root).
  bool Start(std::string* error);
  void StopAll();

  // Kills camera i (its GVCP/GVSP sockets close; the receiver hears nothing).
  void Kill(int i);
  // Starts camera i again on the same address with the same serial.
  bool Revive(int i, std::string* error);
  bool alive(int i) const;

  // Fraction of GVSP packets dropped on camera i (0..1). Applies immediately.
  void SetLostPacketRatio(int i, double ratio);

  std::string address(int i) const;  // "127.0.0.N"
  std::string serial(int i) const;
  int num_cameras() const { return options_.num_cameras; }
  FakeCameraStats stats(int i) const;
  void ResetTimingStats();  // restarts min_build_interval_ns of every camera
  // Reads one register of fake camera i as the camera sees it (the
  // ARV_FAKE_CAMERA_REGISTER_* addresses of arvfakecamera.h: width, x offset,
  // exposure, trigger mode, ...), to check what a client configured. False
  // when the camera is not running.
  bool ReadRegister(int i, uint32_t address, uint32_t* value) const;

  // Camera configs for this rig (driver aravis, id = address, Mono8, full
  // width x height ROI), ready for Acquisition.
  std::vector<CameraConfig> CameraConfigs(double frame_rate_hz, TriggerMode mode) const;

  struct Impl;

 private:
  FakeRigOptions options_;
  std::vector<std::unique_ptr<Impl>> cameras_;
  std::vector<std::string> added_addresses_;
  void WakeLoop();
  std::thread waker_;
  std::atomic<bool> waker_stop_{false};
};

// Writes the counter blocks into a grey image (used by the fill pattern and by
// tests): 32 counter bits + 8 camera-index bits, each an 8x8 block (255 = 1,
// 0 = 0) starting at (8, 8), then a checksum row. Needs width >= 8 + 40*8.
void DrawFramePattern(uint32_t counter, int camera_index, uint8_t* data, int width, int height,
                      int stride);
// Reads them back; false when the blocks are not a valid pattern (e.g. a frame
// with missing packets over the top rows).
bool DecodeFramePattern(const uint8_t* data, int width, int height, int stride, uint32_t* counter,
                        int* camera_index);

// Adds / removes a /32 address on lo with `ip`. Returns false with a message.
bool AddLoopbackAddress(const std::string& address, bool* added, std::string* error);
bool RemoveLoopbackAddress(const std::string& address, std::string* error);

}  // namespace conetrack::drivers
