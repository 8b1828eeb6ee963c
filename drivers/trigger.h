// Trigger generation and trigger-pulse bookkeeping.
//
// A Trigger emits numbered pulses (sequence 0, 1, 2, ...) at a fixed rate and
// records each one in its TriggerLog with the host time (CLOCK_MONOTONIC ns) at
// which it was emitted. Camera sources that are triggered consult the log to
// give every frame its trigger_sequence (TriggerLog::SequenceForArrival), which
// is what the synchroniser groups on.
//
// Kinds:
//   - GpioTrigger: drives one output line with a pulse train (rate_hz,
//     pulse_width_us) through a GpioOutputLine. GpiodOutputLine is the real
//     libgpiod 1.6 implementation (gpiod_chip_open_by_name,
//     gpiod_line_request_output, gpiod_line_set_value); FakeGpioOutputLine
//     records the transitions for tests (this machine has no GPIO chip and no
//     gpio-mockup / gpio-sim module).
//   - GpiodEdgeMonitor (optional): timestamps the real edges on an input line
//     (gpiod_line_request_both_edges_events, gpiod_line_event_wait/read) so
//     that the synchronisation of the pulse train can be checked.
//   - SoftwareTrigger: calls a list of fire functions (one per camera, e.g.
//     CameraSource::FireSoftwareTrigger, which executes GenICam TriggerSoftware)
//     for every pulse, each from its own worker thread so that one slow
//     control channel does not delay the others; numbered the same way. A
//     worker that is still busy when the next pulse comes skips the missed
//     pulse and counts it in fire_errors(). Stop() lets every worker fire
//     the last recorded pulse first, so that every pulse in the log reached
//     every camera or was counted.
//   - FreeRunTrigger: emits nothing; cameras run on their own clocks and frames
//     carry trigger_sequence -1 (the synchroniser then groups by timestamp).
//
// Timing: pulses are scheduled on absolute CLOCK_MONOTONIC deadlines
// (clock_nanosleep TIMER_ABSTIME), so the rate does not drift; the pulse thread
// asks for SCHED_FIFO when allowed and degrades to a warning.
//
// Thread-safety: Start/Stop from one controlling thread; the log may be read
// from any thread at any time.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace conetrack::drivers {

struct TriggerPulse {
  int64_t sequence = -1;
  int64_t host_ns = 0;  // CLOCK_MONOTONIC when the pulse's rising edge was emitted
};

// Bounded record of recent pulses (the last `capacity`).
class TriggerLog {
 public:
  explicit TriggerLog(int capacity = 4096);
  void Record(int64_t sequence, int64_t host_ns);
  // The sequence of the latest pulse emitted at or before arrival_host_ns and
  // no more than max_latency_ns before it; -1 if none. A frame arrives after
  // its pulse by exposure + readout + transfer, which must stay below one
  // trigger period for this association to be unambiguous.
  int64_t SequenceForArrival(int64_t arrival_host_ns, int64_t max_latency_ns) const;
  // Latest pulse (sequence -1 if none yet).
  TriggerPulse Last() const;
  int64_t count() const;
  std::vector<TriggerPulse> Snapshot() const;

 private:
  mutable std::mutex mutex_;
  std::vector<TriggerPulse> pulses_;  // circular
  int next_ = 0;
  int64_t count_ = 0;
};

struct TriggerOptions {
  double rate_hz = 30.0;
  double pulse_width_us = 1000.0;  // GPIO only; must be < period
  bool realtime_priority = true;   // SCHED_FIFO for the pulse thread, if allowed
  // Returns true if the options are usable; otherwise explains which field.
  bool IsValid(std::string* error) const;
};

class Trigger {
 public:
  virtual ~Trigger() = default;
  virtual const char* kind() const = 0;  // "gpio", "software", "free-run"
  // Starts emitting pulses. Returns false with a message (what, which device,
  // what to do) when it cannot.
  virtual bool Start(std::string* error) = 0;
  virtual void Stop() = 0;
  virtual bool running() const = 0;
  // Pulses emitted since construction.
  int64_t pulses_emitted() const { return log_->count(); }
  std::shared_ptr<const TriggerLog> log() const { return log_; }
  // Frames of a triggered camera should have arrived within this of a pulse.
  virtual int64_t period_ns() const = 0;

 protected:
  std::shared_ptr<TriggerLog> log_ = std::make_shared<TriggerLog>();
};

// One GPIO output line.
class GpioOutputLine {
 public:
  virtual ~GpioOutputLine() = default;
  virtual bool Open(std::string* error) = 0;
  virtual bool SetValue(int value) = 0;  // false on an I/O error
  virtual void Close() = 0;
  virtual std::string description() const = 0;  // "gpiochip0 line 17"
};

// Real libgpiod 1.6 output line: gpiod_chip_open_by_name(chip) then
// gpiod_line_request_output(line_offset, consumer "conetrack-trigger").
class GpiodOutputLine : public GpioOutputLine {
 public:
  GpiodOutputLine(std::string chip_name, unsigned line_offset);
  ~GpiodOutputLine() override;
  bool Open(std::string* error) override;
  bool SetValue(int value) override;
  void Close() override;
  std::string description() const override;

 private:
  std::string chip_name_;
  unsigned line_offset_;
  void* chip_ = nullptr;  // gpiod_chip*
  void* line_ = nullptr;  // gpiod_line*
};

// Test double: records every transition (value, host_ns). Optionally forwards
// rising edges to a FakeGpioEdgeSink to emulate the input-edge monitor.
class FakeGpioOutputLine : public GpioOutputLine {
 public:
  struct Transition {
    int value;
    int64_t host_ns;
  };
  bool Open(std::string* error) override;
  bool SetValue(int value) override;
  void Close() override;
  std::string description() const override { return "fake GPIO line"; }
  std::vector<Transition> transitions() const;
  bool is_open() const { return open_; }
  // Make SetValue fail (I/O error emulation).
  void set_fail(bool fail) { fail_ = fail; }
  // Called on every transition (from the pulse thread).
  void set_on_transition(std::function<void(int value, int64_t host_ns)> fn);

 private:
  mutable std::mutex mutex_;
  std::vector<Transition> transitions_;
  std::function<void(int, int64_t)> on_transition_;
  std::atomic<bool> open_{false};
  std::atomic<bool> fail_{false};
};

class GpioTrigger : public Trigger {
 public:
  GpioTrigger(std::unique_ptr<GpioOutputLine> line, TriggerOptions options);
  ~GpioTrigger() override;
  const char* kind() const override { return "gpio"; }
  bool Start(std::string* error) override;
  void Stop() override;
  bool running() const override { return running_; }
  int64_t period_ns() const override;
  // Write errors on the line since Start (a hardware fault, counted not thrown).
  int64_t line_errors() const { return line_errors_; }
  GpioOutputLine* line() { return line_.get(); }

 private:
  void Run();
  std::unique_ptr<GpioOutputLine> line_;
  TriggerOptions options_;
  std::thread thread_;
  std::atomic<bool> running_{false};
  std::atomic<bool> stop_{false};
  std::atomic<int64_t> line_errors_{0};
};

// Timestamps edges on an input line. The real one uses libgpiod 1.6 events.
struct GpioEdge {
  bool rising = true;
  int64_t event_ns = 0;  // timestamp reported by the kernel (CLOCK_MONOTONIC in 1.6)
  int64_t host_ns = 0;   // when we read it
};
class GpiodEdgeMonitor {
 public:
  GpiodEdgeMonitor(std::string chip_name, unsigned line_offset);
  ~GpiodEdgeMonitor();
  bool Start(std::string* error);
  void Stop();
  std::vector<GpioEdge> edges() const;  // the last 4096

 private:
  void Run();
  std::string chip_name_;
  unsigned line_offset_;
  void* chip_ = nullptr;
  void* line_ = nullptr;
  std::thread thread_;
  std::atomic<bool> stop_{false};
  mutable std::mutex mutex_;
  std::vector<GpioEdge> edges_;
};

class SoftwareTrigger : public Trigger {
 public:
  // fire(sequence) is called for every pulse, once per function, in order.
  // A function returning false counts a fire error for that index.
  using FireFn = std::function<bool(int64_t sequence)>;
  SoftwareTrigger(std::vector<FireFn> fire, TriggerOptions options);
  ~SoftwareTrigger() override;
  const char* kind() const override { return "software"; }
  bool Start(std::string* error) override;
  void Stop() override;
  bool running() const override { return running_; }
  int64_t period_ns() const override;
  int64_t fire_errors(int index) const;

 private:
  void Run();
  void Worker(size_t index);
  std::vector<FireFn> fire_;
  TriggerOptions options_;
  std::thread thread_;
  std::vector<std::thread> workers_;  // one per fire function: cameras are triggered in parallel
  std::mutex mutex_;
  std::condition_variable cv_;
  int64_t pending_ = -1;  // latest pulse to fire
  std::atomic<bool> running_{false};
  std::atomic<bool> stop_{false};
  std::unique_ptr<std::atomic<int64_t>[]> fire_errors_;
};

class FreeRunTrigger : public Trigger {
 public:
  const char* kind() const override { return "free-run"; }
  bool Start(std::string*) override {
    running_ = true;
    return true;
  }
  void Stop() override { running_ = false; }
  bool running() const override { return running_; }
  int64_t period_ns() const override { return 0; }

 private:
  bool running_ = false;
};

// Tries SCHED_FIFO at `priority` for the calling thread; on EPERM returns false
// and fills *warning (the caller logs it and carries on).
bool RaiseThreadPriority(int priority, std::string* warning);

}  // namespace conetrack::drivers
