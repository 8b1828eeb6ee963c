#include "drivers/acquisition.h"

#include <algorithm>
#include <chrono>

namespace conetrack::drivers {

bool AcquisitionOptions::IsValid(std::string* error) const {
  if (cameras.empty()) {
    if (error) *error = "acquisition: no cameras configured";
    return false;
  }
  for (size_t i = 0; i < cameras.size(); ++i) {
    if (!cameras[i].IsValid(error)) return false;
    for (size_t j = 0; j < i; ++j)
      if (cameras[j].name == cameras[i].name) {
        if (error) *error = "acquisition: two cameras are named '" + cameras[i].name + "'";
        return false;
      }
  }
  if (trigger != TriggerKind::kNone && !trigger_options.IsValid(error)) return false;
  if (output_queue_capacity < 1) {
    if (error) *error = "acquisition: output_queue_capacity must be >= 1";
    return false;
  }
  return true;
}

Acquisition::Acquisition(AcquisitionOptions options) : options_(std::move(options)) {
  options_.synchronizer.num_cameras = static_cast<int>(options_.cameras.size());
}

Acquisition::~Acquisition() { Stop(); }

void Acquisition::SetTrigger(std::unique_ptr<Trigger> trigger) { trigger_ = std::move(trigger); }

void Acquisition::SetHotplugSource(std::unique_ptr<HotplugEventSource> source) { hotplug_ = std::move(source); }

void Acquisition::StartHotplug() {
  if (!hotplug_) {
    bool aravis = false;
    for (const auto& c : options_.cameras) aravis |= c.driver == DriverKind::kAravis;
    if (!options_.usb_hotplug || !aravis) return;
    hotplug_ = std::make_unique<UsbHotplugMonitor>();
  }
  std::string error;
  const bool ok = hotplug_->Start(
      [this](const UsbHotplugEvent& e) {
        if (!e.arrived) {
          hotplug_departures_++;
          return;  // the silent-camera watchdog notices the loss
        }
        hotplug_arrivals_++;
        for (auto& s : sources_) s->RequestRescan();
      },
      &error);
  std::lock_guard<std::mutex> lock(hotplug_mutex_);
  hotplug_status_ = ok ? hotplug_->kind() : error;
}

bool Acquisition::Open(std::string* error) {
  if (!options_.IsValid(error)) return false;
  if (!options_.synchronizer.IsValid(error)) return false;
  sources_.clear();
  for (size_t i = 0; i < options_.cameras.size(); ++i) {
    auto source = CreateCameraSource(options_.cameras[i], static_cast<int>(i), options_.source_options, error);
    if (!source || !source->Open(error)) {
      sources_.clear();
      return false;
    }
    sources_.push_back(std::move(source));
  }
  synchronizer_ = std::make_unique<FrameSynchronizer>(options_.synchronizer);
  if (!trigger_) {
    switch (options_.trigger) {
      case TriggerKind::kNone: trigger_ = std::make_unique<FreeRunTrigger>(); break;
      case TriggerKind::kSoftware: {
        std::vector<SoftwareTrigger::FireFn> fire;
        for (auto& s : sources_) {
          CameraSource* p = s.get();
          fire.push_back([p](int64_t seq) { return p->FireSoftwareTrigger(seq); });
        }
        trigger_ = std::make_unique<SoftwareTrigger>(std::move(fire), options_.trigger_options);
        break;
      }
      case TriggerKind::kGpio:
        trigger_ = std::make_unique<GpioTrigger>(
            std::make_unique<GpiodOutputLine>(options_.gpio_chip, options_.gpio_line), options_.trigger_options);
        break;
    }
  }
  for (auto& s : sources_) {
    if (s->config().trigger_mode != TriggerMode::kFreeRun) s->SetTriggerLog(trigger_->log(), trigger_->period_ns());
    s->ring().SetPushNotifier([this] {
      {
        std::lock_guard<std::mutex> lock(wake_mutex_);
        wake_pending_ = true;
      }
      wake_cv_.notify_one();
    });
  }
  return true;
}

bool Acquisition::Start(std::string* error) {
  if (sources_.empty()) {
    if (error) *error = "acquisition: Start() before a successful Open()";
    return false;
  }
  for (auto& s : sources_)
    if (!s->Start(error)) {
      Stop();
      return false;
    }
  StartHotplug();
  if (options_.trigger == TriggerKind::kSoftware) PrimeSoftwareTriggered();
  stop_ = false;
  collector_ = std::thread(&Acquisition::CollectorLoop, this);
  if (!trigger_->Start(error)) {
    Stop();
    return false;
  }
  return true;
}

void Acquisition::PrimeSoftwareTriggered() {
  // A camera may ignore or merge the first triggers after AcquisitionStart
  // (ArvGvFakeCamera polls for them only every 100 ms until it has sent a
  // frame). Send unnumbered triggers to each camera until it has delivered
  // one frame, then discard those frames, so that numbered pulse 0 is the
  // first trigger every camera really acts on.
  const int n = static_cast<int>(sources_.size());
  std::vector<bool> ready(n, false);
  const int64_t deadline = HostNowNs() + options_.trigger_settle_ns;
  int remaining = n;
  while (remaining > 0 && HostNowNs() < deadline) {
    for (int i = 0; i < n; ++i) {
      if (ready[i]) continue;
      if (sources_[i]->ring().size() > 0) {
        ready[i] = true;
        --remaining;
      } else {
        sources_[i]->FireSoftwareTrigger(-1);
      }
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(40));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(40));
  FrameRef f;
  for (auto& s : sources_) {
    while (s->ring().Pop(&f, 0)) primed_frames_++;
    s->ResetTriggerAssociation();
  }
}

void Acquisition::Stop() {
  if (hotplug_) hotplug_->Stop();
  if (trigger_) trigger_->Stop();
  stop_ = true;
  {
    std::lock_guard<std::mutex> lock(wake_mutex_);
    wake_pending_ = true;
  }
  wake_cv_.notify_all();
  {
    std::lock_guard<std::mutex> lock(out_mutex_);  // a collector waiting for room sees stop_
  }
  out_room_cv_.notify_all();
  for (auto& s : sources_) s->ring().Close();
  if (collector_.joinable()) collector_.join();
  for (auto& s : sources_) s->Stop();
  out_cv_.notify_all();
}

void Acquisition::CollectorLoop() {
  bool realtime = false;
  for (const auto& c : options_.cameras) realtime |= c.realtime_priority;
  if (realtime) RaiseThreadPriority(3, nullptr);  // below the receive threads; a warning at most
  FrameRef frame;
  FrameSet set;
  while (!stop_) {
    bool any = false;
    if (options_.wait_for_consumer) {
      // Sources that wait (files): one frame from every camera per pass, once every camera has one (a camera
      // whose source ended is left out). A faster camera's frames would otherwise open more sets than the
      // synchroniser keeps open (max_open_sets) while a slower one lags, and those would close partial.
      const bool ready = std::none_of(sources_.begin(), sources_.end(), [](const auto& src) {
        return src->ring().size() == 0 && src->statistics().state != ConnectionState::kClosed;
      });
      for (auto& s : sources_) {
        if (!ready || !s->ring().Pop(&frame, 0)) continue;
        s->NotePopped(frame);
        synchronizer_->AddFrame(std::move(frame));
        any = true;
      }
    } else {
      for (auto& s : sources_) {
        while (s->ring().Pop(&frame, 0)) {
          s->NotePopped(frame);
          synchronizer_->AddFrame(std::move(frame));
          any = true;
        }
      }
    }
    // Waiting for the consumer, a set's frames can sit in the rings far longer than the set timeout while the
    // collector waits: sets close when complete (or beyond max_open_sets) and time out only once the sources
    // have all ended (a shorter file's missing frames).
    bool poll = !options_.wait_for_consumer;
    if (!poll && !any)
      poll = std::all_of(sources_.begin(), sources_.end(),
                         [](const auto& src) { return src->statistics().state == ConnectionState::kClosed; });
    if (poll) synchronizer_->Poll(HostNowNs());
    while (synchronizer_->Next(&set)) {
      std::unique_lock<std::mutex> lock(out_mutex_);
      if (options_.wait_for_consumer)
        out_room_cv_.wait(lock, [this] {
          return static_cast<int>(out_.size()) < options_.output_queue_capacity || stop_;
        });
      if (stop_) break;
      if (static_cast<int>(out_.size()) >= options_.output_queue_capacity) {
        out_.pop_front();
        ++sets_dropped_output_;
      }
      out_.push_back(std::move(set));
      ++sets_output_;
      out_cv_.notify_one();
    }
    if (!any) {
      // Sleep until any ring gets a frame (push notifier), or 2 ms for the
      // synchroniser's timeouts.
      std::unique_lock<std::mutex> lock(wake_mutex_);
      wake_cv_.wait_for(lock, std::chrono::milliseconds(2), [this] { return wake_pending_ || stop_.load(); });
      wake_pending_ = false;
    }
  }
}

bool Acquisition::WaitFrameSet(FrameSet* set, int64_t timeout_ns) {
  std::unique_lock<std::mutex> lock(out_mutex_);
  out_cv_.wait_for(lock, std::chrono::nanoseconds(timeout_ns), [this] { return !out_.empty() || stop_; });
  if (out_.empty()) return false;
  *set = std::move(out_.front());
  out_.pop_front();
  out_room_cv_.notify_one();
  return true;
}

AcquisitionStatistics Acquisition::statistics() const {
  AcquisitionStatistics s;
  for (const auto& src : sources_) s.cameras.push_back(src->statistics());
  if (synchronizer_) s.synchronizer = synchronizer_->statistics();
  {
    std::lock_guard<std::mutex> lock(out_mutex_);
    s.sets_output = sets_output_;
    s.sets_dropped_output = sets_dropped_output_;
  }
  s.trigger_pulses = trigger_ ? trigger_->pulses_emitted() : 0;
  s.primed_frames = primed_frames_;
  s.hotplug_arrivals = hotplug_arrivals_;
  s.hotplug_departures = hotplug_departures_;
  {
    std::lock_guard<std::mutex> lock(hotplug_mutex_);
    s.hotplug_status = hotplug_status_;
  }
  return s;
}

}  // namespace conetrack::drivers
