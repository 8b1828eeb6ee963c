#include "drivers/trigger.h"

#include <gpiod.h>
#include <pthread.h>
#include <sched.h>
#include <time.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>

#include "drivers/frame.h"

namespace conetrack::drivers {

namespace {

timespec ToTimespec(int64_t ns) {
  timespec ts;
  ts.tv_sec = ns / 1000000000LL;
  ts.tv_nsec = ns % 1000000000LL;
  return ts;
}

void SleepUntil(int64_t deadline_ns) {
  const timespec ts = ToTimespec(deadline_ns);
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
  }
}

}  // namespace

bool RaiseThreadPriority(int priority, std::string* warning) {
  sched_param p{};
  p.sched_priority = priority;
  const int rc = pthread_setschedparam(pthread_self(), SCHED_FIFO, &p);
  if (rc != 0) {
    if (warning)
      *warning = std::string("cannot raise thread priority to SCHED_FIFO ") + std::to_string(priority) + ": " +
                 std::strerror(rc) + " (run with CAP_SYS_NICE or an rtprio limit); continuing at normal priority";
    return false;
  }
  return true;
}

// ------------------------------------------------------------ TriggerLog

TriggerLog::TriggerLog(int capacity) : pulses_(capacity) {}

void TriggerLog::Record(int64_t sequence, int64_t host_ns) {
  std::lock_guard<std::mutex> lock(mutex_);
  pulses_[next_] = {sequence, host_ns};
  next_ = (next_ + 1) % static_cast<int>(pulses_.size());
  ++count_;
}

int64_t TriggerLog::SequenceForArrival(int64_t arrival_host_ns, int64_t max_latency_ns) const {
  std::lock_guard<std::mutex> lock(mutex_);
  const int n = static_cast<int>(std::min<int64_t>(count_, pulses_.size()));
  const int cap = static_cast<int>(pulses_.size());
  for (int i = 0; i < n; ++i) {  // newest first
    const TriggerPulse& p = pulses_[(next_ - 1 - i + cap) % cap];
    if (p.host_ns <= arrival_host_ns) {
      return arrival_host_ns - p.host_ns <= max_latency_ns ? p.sequence : -1;
    }
  }
  return -1;
}

TriggerPulse TriggerLog::Last() const {
  std::lock_guard<std::mutex> lock(mutex_);
  if (count_ == 0) return TriggerPulse();
  const int cap = static_cast<int>(pulses_.size());
  return pulses_[(next_ - 1 + cap) % cap];
}

int64_t TriggerLog::count() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return count_;
}

std::vector<TriggerPulse> TriggerLog::Snapshot() const {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<TriggerPulse> out;
  const int n = static_cast<int>(std::min<int64_t>(count_, pulses_.size()));
  const int cap = static_cast<int>(pulses_.size());
  for (int i = n - 1; i >= 0; --i) out.push_back(pulses_[(next_ - 1 - i + cap) % cap]);
  return out;
}

bool TriggerOptions::IsValid(std::string* error) const {
  if (!(rate_hz > 0) || rate_hz > 10000 || !std::isfinite(rate_hz)) {
    if (error) *error = "trigger: rate_hz " + std::to_string(rate_hz) + " must be in (0, 10000]";
    return false;
  }
  if (!(pulse_width_us > 0) || pulse_width_us * 1e-6 >= 1.0 / rate_hz) {
    if (error)
      *error = "trigger: pulse_width_us " + std::to_string(pulse_width_us) + " must be > 0 and shorter than the period (" +
               std::to_string(1e6 / rate_hz) + " us)";
    return false;
  }
  return true;
}

// ------------------------------------------------------------ libgpiod lines

GpiodOutputLine::GpiodOutputLine(std::string chip_name, unsigned line_offset)
    : chip_name_(std::move(chip_name)), line_offset_(line_offset) {}

GpiodOutputLine::~GpiodOutputLine() { Close(); }

bool GpiodOutputLine::Open(std::string* error) {
  gpiod_chip* chip = gpiod_chip_open_by_name(chip_name_.c_str());
  if (!chip) {
    if (error)
      *error = "GPIO trigger: cannot open chip '" + chip_name_ + "': " + std::strerror(errno) +
               " (list chips with `gpiodetect`; is the GPIO driver loaded and /dev/" + chip_name_ +
               " accessible?)";
    return false;
  }
  gpiod_line* line = gpiod_chip_get_line(chip, line_offset_);
  if (!line) {
    if (error)
      *error = "GPIO trigger: chip '" + chip_name_ + "' has no line " + std::to_string(line_offset_) + ": " +
               std::strerror(errno) + " (see `gpioinfo " + chip_name_ + "`)";
    gpiod_chip_close(chip);
    return false;
  }
  if (gpiod_line_request_output(line, "conetrack-trigger", 0) != 0) {
    if (error)
      *error = "GPIO trigger: cannot request " + description() + " as output: " + std::strerror(errno) +
               " (is it used by another program? see `gpioinfo`)";
    gpiod_chip_close(chip);
    return false;
  }
  chip_ = chip;
  line_ = line;
  return true;
}

bool GpiodOutputLine::SetValue(int value) {
  if (!line_) return false;
  return gpiod_line_set_value(static_cast<gpiod_line*>(line_), value) == 0;
}

void GpiodOutputLine::Close() {
  if (line_) gpiod_line_release(static_cast<gpiod_line*>(line_));
  if (chip_) gpiod_chip_close(static_cast<gpiod_chip*>(chip_));
  line_ = chip_ = nullptr;
}

std::string GpiodOutputLine::description() const {
  return chip_name_ + " line " + std::to_string(line_offset_);
}

bool FakeGpioOutputLine::Open(std::string*) {
  open_ = true;
  return true;
}

bool FakeGpioOutputLine::SetValue(int value) {
  if (!open_ || fail_) return false;
  const int64_t t = HostNowNs();
  std::function<void(int, int64_t)> fn;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    transitions_.push_back({value, t});
    fn = on_transition_;
  }
  if (fn) fn(value, t);
  return true;
}

void FakeGpioOutputLine::Close() { open_ = false; }

std::vector<FakeGpioOutputLine::Transition> FakeGpioOutputLine::transitions() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return transitions_;
}

void FakeGpioOutputLine::set_on_transition(std::function<void(int, int64_t)> fn) {
  std::lock_guard<std::mutex> lock(mutex_);
  on_transition_ = std::move(fn);
}

// ------------------------------------------------------------ GpioTrigger

GpioTrigger::GpioTrigger(std::unique_ptr<GpioOutputLine> line, TriggerOptions options)
    : line_(std::move(line)), options_(options) {}

GpioTrigger::~GpioTrigger() {
  Stop();
  if (line_) line_->Close();
}

int64_t GpioTrigger::period_ns() const { return static_cast<int64_t>(1e9 / options_.rate_hz); }

bool GpioTrigger::Start(std::string* error) {
  if (running_) return true;
  if (!options_.IsValid(error)) return false;
  if (!line_->Open(error)) return false;
  if (!line_->SetValue(0)) {
    if (error) *error = "GPIO trigger: cannot drive " + line_->description() + " low";
    return false;
  }
  stop_ = false;
  running_ = true;
  thread_ = std::thread(&GpioTrigger::Run, this);
  return true;
}

void GpioTrigger::Stop() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
  running_ = false;
}

void GpioTrigger::Run() {
  if (options_.realtime_priority) RaiseThreadPriority(20, nullptr);
  const int64_t period = period_ns();
  const int64_t width = static_cast<int64_t>(options_.pulse_width_us * 1000);
  int64_t sequence = log_->count();
  int64_t next = HostNowNs() + period;
  while (!stop_) {
    SleepUntil(next);
    if (stop_) break;
    const int64_t rise = HostNowNs();
    if (!line_->SetValue(1)) line_errors_++;
    log_->Record(sequence++, rise);
    SleepUntil(next + width);
    if (!line_->SetValue(0)) line_errors_++;
    next += period;
    // If we fell behind by more than a period (host overloaded), skip the
    // missed pulses instead of bursting; they are not numbered.
    const int64_t now = HostNowNs();
    if (now > next + period) next += ((now - next) / period) * period;
  }
  line_->SetValue(0);
}

// ------------------------------------------------------------ GpiodEdgeMonitor

GpiodEdgeMonitor::GpiodEdgeMonitor(std::string chip_name, unsigned line_offset)
    : chip_name_(std::move(chip_name)), line_offset_(line_offset) {}

GpiodEdgeMonitor::~GpiodEdgeMonitor() { Stop(); }

bool GpiodEdgeMonitor::Start(std::string* error) {
  gpiod_chip* chip = gpiod_chip_open_by_name(chip_name_.c_str());
  if (!chip) {
    if (error) *error = "GPIO edge monitor: cannot open chip '" + chip_name_ + "': " + std::strerror(errno);
    return false;
  }
  gpiod_line* line = gpiod_chip_get_line(chip, line_offset_);
  if (!line || gpiod_line_request_both_edges_events(line, "conetrack-trigger-monitor") != 0) {
    if (error)
      *error = "GPIO edge monitor: cannot request edge events on " + chip_name_ + " line " +
               std::to_string(line_offset_) + ": " + std::strerror(errno);
    gpiod_chip_close(chip);
    return false;
  }
  chip_ = chip;
  line_ = line;
  stop_ = false;
  thread_ = std::thread(&GpiodEdgeMonitor::Run, this);
  return true;
}

void GpiodEdgeMonitor::Stop() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
  if (line_) gpiod_line_release(static_cast<gpiod_line*>(line_));
  if (chip_) gpiod_chip_close(static_cast<gpiod_chip*>(chip_));
  line_ = chip_ = nullptr;
}

void GpiodEdgeMonitor::Run() {
  auto* line = static_cast<gpiod_line*>(line_);
  while (!stop_) {
    timespec timeout{0, 100 * 1000 * 1000};
    const int rc = gpiod_line_event_wait(line, &timeout);
    if (rc <= 0) continue;  // timeout or error: poll the stop flag again
    gpiod_line_event event;
    if (gpiod_line_event_read(line, &event) != 0) continue;
    GpioEdge e;
    e.rising = event.event_type == GPIOD_LINE_EVENT_RISING_EDGE;
    e.event_ns = static_cast<int64_t>(event.ts.tv_sec) * 1000000000LL + event.ts.tv_nsec;
    e.host_ns = HostNowNs();
    std::lock_guard<std::mutex> lock(mutex_);
    if (edges_.size() >= 4096) edges_.erase(edges_.begin());
    edges_.push_back(e);
  }
}

std::vector<GpioEdge> GpiodEdgeMonitor::edges() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return edges_;
}

// ------------------------------------------------------------ SoftwareTrigger

SoftwareTrigger::SoftwareTrigger(std::vector<FireFn> fire, TriggerOptions options)
    : fire_(std::move(fire)), options_(options),
      fire_errors_(new std::atomic<int64_t>[fire_.size() + 1]) {
  for (size_t i = 0; i <= fire_.size(); ++i) fire_errors_[i] = 0;
}

SoftwareTrigger::~SoftwareTrigger() { Stop(); }

int64_t SoftwareTrigger::period_ns() const { return static_cast<int64_t>(1e9 / options_.rate_hz); }

bool SoftwareTrigger::Start(std::string* error) {
  if (running_) return true;
  if (!options_.IsValid(error)) return false;
  stop_ = false;
  running_ = true;
  pending_ = log_->count() - 1;
  for (size_t i = 0; i < fire_.size(); ++i) workers_.emplace_back(&SoftwareTrigger::Worker, this, i);
  thread_ = std::thread(&SoftwareTrigger::Run, this);
  return true;
}

void SoftwareTrigger::Stop() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
  {
    // Take the mutex so that a worker between its predicate check and its
    // wait cannot miss this notification.
    std::lock_guard<std::mutex> lock(mutex_);
  }
  cv_.notify_all();
  for (auto& w : workers_)
    if (w.joinable()) w.join();
  workers_.clear();
  running_ = false;
}

int64_t SoftwareTrigger::fire_errors(int index) const { return fire_errors_[index].load(); }

void SoftwareTrigger::Worker(size_t index) {
  if (options_.realtime_priority) RaiseThreadPriority(19, nullptr);
  int64_t done;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    done = pending_;
  }
  while (true) {
    int64_t sequence;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      cv_.wait(lock, [&] { return stop_ || pending_ > done; });
      // At Stop, the pulse already recorded in the log is still fired: every
      // numbered pulse reaches every camera or is counted in fire_errors.
      if (pending_ <= done) return;
      sequence = pending_;
    }
    if (sequence > done + 1) fire_errors_[index] += sequence - done - 1;  // missed while busy
    if (!fire_[index](sequence)) fire_errors_[index]++;
    done = sequence;
  }
}

void SoftwareTrigger::Run() {
  if (options_.realtime_priority) RaiseThreadPriority(20, nullptr);
  const int64_t period = period_ns();
  int64_t sequence = log_->count();
  int64_t next = HostNowNs() + period;
  while (!stop_) {
    SleepUntil(next);
    if (stop_) break;
    log_->Record(sequence, HostNowNs());
    {
      std::lock_guard<std::mutex> lock(mutex_);
      pending_ = sequence;
    }
    cv_.notify_all();
    ++sequence;
    next += period;
    const int64_t now = HostNowNs();
    if (now > next + period) next += ((now - next) / period) * period;
  }
}

}  // namespace conetrack::drivers
