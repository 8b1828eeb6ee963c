// Internal to drivers/: factories of the concrete sources and small helpers
// shared by their receive threads. Not part of the public interface.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "drivers/camera_source.h"

namespace conetrack::drivers::internal {

std::unique_ptr<CameraSource> CreateAravisSource(const CameraConfig& config, int camera_index);
std::unique_ptr<CameraSource> CreateVideoSource(const CameraConfig& config, int camera_index);
std::unique_ptr<CameraSource> CreateSyntheticSource(const CameraConfig& config, int camera_index,
                                                    const SourceOptions& options);
// Null (and *error set) when libdc1394 was not found at build time.
std::unique_ptr<CameraSource> CreateDc1394Source(const CameraConfig& config, int camera_index,
                                                 std::string* error);

// OpenCV colour-conversion code (cv::COLOR_Bayer*2GRAY) for a GenICam / IIDC
// Bayer format, or -1 for a non-Bayer format. OpenCV names a Bayer pattern by
// its second row, GenICam and IIDC by the first, hence the swapped names.
int BayerToGreyCode(PixelFormat f);

// Frames per second over a sliding ~1 s window of arrival times. Add() on the
// receive thread, Fps() from anywhere.
class FpsMeter {
 public:
  void Add(int64_t host_ns);
  double Fps(int64_t now_ns) const;

 private:
  static constexpr int kN = 512;
  mutable std::mutex mutex_;
  int64_t times_[kN] = {};
  int next_ = 0;
  int size_ = 0;
};

// Counts frames missing from a sequence of camera frame ids. GigE Vision 1.x
// block ids are 16 bits and skip 0 when they wrap; wider ids are taken as is.
class FrameIdGapCounter {
 public:
  // Returns the number of ids skipped before `id` (0 for the first frame or
  // for a reset, e.g. after reconnection: call Reset()).
  uint64_t Add(uint64_t id);
  void Reset() { have_last_ = false; }

 private:
  bool have_last_ = false;
  uint64_t last_ = 0;
};

// Common counters of every source (atomics: written by the receive thread,
// read by statistics()).
struct SourceCounters {
  std::atomic<uint64_t> received{0}, incomplete{0}, missing{0}, dropped_no_buffer{0};
  std::atomic<uint64_t> disconnects{0}, reconnects{0};
  std::atomic<int64_t> last_frame_host_ns{0};
  std::atomic<int> state{static_cast<int>(ConnectionState::kClosed)};
  FpsMeter fps;
  mutable std::mutex error_mutex;
  std::string last_error;
  void SetError(const std::string& e) {
    std::lock_guard<std::mutex> lock(error_mutex);
    last_error = e;
  }
  void SetState(ConnectionState s) { state.store(static_cast<int>(s)); }
  ConnectionState GetState() const { return static_cast<ConnectionState>(state.load()); }
  // Fills the common fields of `s`.
  void Fill(const CameraSource& source, CameraStatistics* s) const;
};

// Base of the sources whose frames come from one receive thread of their own
// (video files, the synthetic renderer, libdc1394's DMA ring): it owns that
// thread, the stop flag and the common counters, so that each source only
// writes Open(), info() and its ReceiveLoop().
// Start(): refused before a successful Open() (IsOpen()), then
// BeginStreaming() (e.g. start the camera's transmission), the ring is
// reopened, the state becomes streaming and ReceiveLoop() runs on the new
// thread until stop_ is set. Stop(): sets stop_, joins the thread, then
// EndStreaming(); the state goes back to open. A derived destructor must call
// Stop() itself (ReceiveLoop() uses the derived object's members).
// Thread-safety: Start()/Stop() from the owner's thread; statistics() and
// state() from any thread.
class ThreadedSource : public CameraSource {
 public:
  using CameraSource::CameraSource;
  bool Start(std::string* error) override;
  void Stop() override;
  CameraStatistics statistics() const override;
  ConnectionState state() const override { return counters_.GetState(); }

 protected:
  virtual bool IsOpen() const = 0;
  virtual bool BeginStreaming(std::string* /*error*/) { return true; }
  virtual void EndStreaming() {}
  virtual void ReceiveLoop() = 0;

  std::atomic<bool> stop_{false};
  SourceCounters counters_;

 private:
  std::thread thread_;
};

// Puts a filled frame into the ring (drop-oldest policy) and updates counters.
void PublishFrame(FrameRef frame, FrameRing* ring, SourceCounters* counters);

// Sources whose frames are numbered by their index k (video files, the
// synthetic rig), on the source's thread before producing frame k: paced,
// sleeps until *next_ns and advances it by period_ns; unpaced, waits until the
// ring has room (a file or a renderer can wait, unlike a camera) or `stop`.
void PaceIndexedSource(bool paced, int64_t period_ns, int64_t* next_ns, const FrameRing& ring,
                       const std::atomic<bool>& stop);

// The metadata of frame k of such a source: camera_frame_id = trigger_sequence
// = k, camera_timestamp_ns = k * period_ns (a perfect shared clock), host
// timestamp now, width x height Mono8 without padding, complete.
void FillIndexedFrameInfo(FrameInfo* info, int camera_index, int64_t index, int64_t period_ns, int width,
                          int height);

// Gets a writable buffer: a free one from the pool, else the oldest frame
// still waiting in the ring (dropped, counted by the ring), else none.
FrameRef AcquireWritable(FramePool* pool, FrameRing* ring);

}  // namespace conetrack::drivers::internal
