// Multi-camera acquisition: sources + trigger + synchroniser + collector thread.
//
// Purpose: the top of the pipeline (ENGINEERING.md): N CameraSources feed their
// rings; one collector thread pops every ring (never blocking a receive
// thread), feeds the FrameSynchronizer, applies its timeouts and queues the
// resulting FrameSets in a bounded output queue (drop oldest, counted). The
// daemon calls WaitFrameSet() from its processing thread.
//
// Start(): sources first; with a software trigger, each camera is then primed
// with unnumbered triggers until it has delivered one frame (discarded, and
// counted in primed_frames), because cameras may ignore or merge the first
// triggers after AcquisitionStart; then the collector and the trigger.
//
// The trigger (GPIO / software / free-run) is created from AcquisitionOptions
// unless the caller passes one (e.g. a GpioTrigger on a FakeGpioOutputLine in
// tests). Triggered sources get the trigger's log so that every frame carries
// its trigger sequence.
//
// Thread-safety: Open/Start/Stop from one controlling thread; WaitFrameSet
// from one consumer thread; statistics() from any thread.
#pragma once

#include <atomic>
#include <condition_variable>
#include <deque>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "drivers/camera_source.h"
#include "drivers/synchronizer.h"
#include "drivers/trigger.h"
#include "drivers/usb_hotplug.h"

namespace conetrack::drivers {

enum class TriggerKind { kNone, kSoftware, kGpio };

struct AcquisitionOptions {
  std::vector<CameraConfig> cameras;
  SourceOptions source_options;
  SynchronizerOptions synchronizer;  // num_cameras is filled in from cameras
  TriggerKind trigger = TriggerKind::kNone;
  TriggerOptions trigger_options;
  std::string gpio_chip = "gpiochip0";  // TriggerKind::kGpio
  unsigned gpio_line = 0;
  int output_queue_capacity = 4;        // frame sets waiting for the consumer
  // Full output queue: drop its oldest set (cameras cannot wait), or, when true, stop collecting until the
  // consumer takes one, so that the rings fill and sources that can wait (unpaced video files, CameraConfig::
  // paced false) wait too: every frame of the files reaches the consumer, at the consumer's speed.
  bool wait_for_consumer = false;
  // Watch USB hot-plug (libusb) while any camera uses the aravis driver; an
  // arrival makes every lost camera re-scan and re-open at once (usb_hotplug.h).
  // No hot-plug support is not an error: statistics().hotplug_status says why.
  bool usb_hotplug = true;
  // Software trigger: at most this long is spent priming the cameras (see
  // Acquisition::Start) before the first numbered pulse.
  int64_t trigger_settle_ns = 2'000'000'000;
  bool IsValid(std::string* error) const;
};

struct AcquisitionStatistics {
  std::vector<CameraStatistics> cameras;
  SynchronizerStatistics synchronizer;
  uint64_t sets_output = 0;          // sets queued for the consumer
  uint64_t sets_dropped_output = 0;  // dropped oldest because the consumer was slow
  int64_t trigger_pulses = 0;
  uint64_t primed_frames = 0;  // frames discarded while priming software-triggered cameras
  uint64_t hotplug_arrivals = 0;   // USB arrivals seen (each made the lost cameras re-scan)
  uint64_t hotplug_departures = 0;
  std::string hotplug_status;      // "libusb", "fake", "off", or why the monitor could not start
};

class Acquisition {
 public:
  explicit Acquisition(AcquisitionOptions options);
  // Use this trigger instead of creating one from options.trigger.
  void SetTrigger(std::unique_ptr<Trigger> trigger);
  // Use this hot-plug event source instead of a UsbHotplugMonitor (tests).
  void SetHotplugSource(std::unique_ptr<HotplugEventSource> source);
  ~Acquisition();

  // Creates and opens every source. On failure nothing is left open and
  // *error names the camera and the setting.
  bool Open(std::string* error);
  bool Start(std::string* error);
  void Stop();

  // Waits up to timeout_ns for the next frame set.
  bool WaitFrameSet(FrameSet* set, int64_t timeout_ns);

  AcquisitionStatistics statistics() const;
  int num_cameras() const { return static_cast<int>(sources_.size()); }
  CameraSource& source(int i) { return *sources_[i]; }
  FrameSynchronizer& synchronizer() { return *synchronizer_; }
  Trigger* trigger() { return trigger_.get(); }

 private:
  void CollectorLoop();
  void PrimeSoftwareTriggered();
  void StartHotplug();
  std::unique_ptr<HotplugEventSource> hotplug_;
  std::atomic<uint64_t> hotplug_arrivals_{0}, hotplug_departures_{0};
  mutable std::mutex hotplug_mutex_;
  std::string hotplug_status_ = "off";
  uint64_t primed_frames_ = 0;

  AcquisitionOptions options_;
  std::vector<std::unique_ptr<CameraSource>> sources_;
  std::unique_ptr<FrameSynchronizer> synchronizer_;
  std::unique_ptr<Trigger> trigger_;
  std::thread collector_;
  std::atomic<bool> stop_{false};
  mutable std::mutex out_mutex_;
  std::condition_variable out_cv_;
  std::condition_variable out_room_cv_;  // wait_for_consumer: the collector waits here for room
  // Collector wake-up: every ring's push notifier sets pending_ and notifies.
  std::mutex wake_mutex_;
  std::condition_variable wake_cv_;
  bool wake_pending_ = false;
  std::deque<FrameSet> out_;
  uint64_t sets_output_ = 0;
  uint64_t sets_dropped_output_ = 0;
};

}  // namespace conetrack::drivers
