// Aravis camera source (GigE Vision and USB3 Vision).
//
// Buffer flow (Aravis's push-empty / pop-filled model, zero-copy for Mono8):
// every pooled buffer is wrapped once in an ArvBuffer that points at the pool
// memory. The receive thread lends free pool buffers to the stream
// (arv_stream_push_buffer), pops filled ones (arv_stream_timeout_pop_buffer),
// fills in the FrameInfo and publishes the very same bytes to the ring. When
// the pipeline releases the frame, the buffer is back in the pool and is lent
// to the stream again. Bayer frames arrive in Aravis-owned buffers and are
// converted to grey into a pooled buffer by the receive thread (never in the
// stream thread). The stream callback is used only to raise the stream
// thread's priority (ARV_STREAM_CALLBACK_TYPE_INIT); it never touches frames.
//
// Silent cameras: the receive thread declares the camera lost when no frame
// arrived for the stall timeout while frames are expected (free run, or
// trigger pulses still being emitted), or when Aravis reports control-lost.
// It then tears the stream down and re-opens the same device id every
// reconnect_interval_ms until it answers again, or at once (after
// arv_update_device_list) when a USB hot-plug arrival is reported
// (RequestRescan, wired by Acquisition to usb_hotplug.h).
#include <arv.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <mutex>
#include <thread>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "drivers/sources_internal.h"

namespace conetrack::drivers::internal {
namespace {

// arv_update_device_list rebuilds Aravis's global interface lists, which are
// not meant to be updated by several threads at once (each receive thread may
// re-scan while reconnecting).
std::mutex& DeviceListMutex() {
  static std::mutex m;
  return m;
}

std::string Describe(const CameraConfig& c) {
  return "camera '" + c.name + "' (aravis id '" + c.id + "')";
}

std::string TakeError(GError** error) {
  std::string m = (*error && (*error)->message) ? (*error)->message : "unknown Aravis error";
  g_clear_error(error);
  return m;
}

ArvPixelFormat ToArv(PixelFormat f) {
  switch (f) {
    case PixelFormat::kMono8: return ARV_PIXEL_FORMAT_MONO_8;
    case PixelFormat::kBayerRG8: return ARV_PIXEL_FORMAT_BAYER_RG_8;
    case PixelFormat::kBayerGR8: return ARV_PIXEL_FORMAT_BAYER_GR_8;
    case PixelFormat::kBayerGB8: return ARV_PIXEL_FORMAT_BAYER_GB_8;
    case PixelFormat::kBayerBG8: return ARV_PIXEL_FORMAT_BAYER_BG_8;
  }
  return ARV_PIXEL_FORMAT_MONO_8;
}

FrameStatus ToStatus(ArvBufferStatus s) {
  switch (s) {
    case ARV_BUFFER_STATUS_SUCCESS: return FrameStatus::kComplete;
    case ARV_BUFFER_STATUS_MISSING_PACKETS: return FrameStatus::kIncomplete;
    case ARV_BUFFER_STATUS_TIMEOUT: return FrameStatus::kTimeout;
    default: return FrameStatus::kError;
  }
}

class AravisSource : public CameraSource {
 public:
  AravisSource(const CameraConfig& config, int index) : CameraSource(config, index) {}
  ~AravisSource() override {
    Stop();
    CloseDevice();
    if (reaper_.joinable()) reaper_.join();
    ReleaseArvBuffers();
  }

  bool Open(std::string* error) override {
    std::string e;
    if (!OpenDevice(&e)) {
      if (error) *error = e;
      counters_.SetError(e);
      return false;
    }
    counters_.SetState(ConnectionState::kOpen);
    return true;
  }

  bool Start(std::string* error) override {
    if (!camera_) {
      if (error) *error = Describe(config_) + ": Start() before a successful Open()";
      return false;
    }
    std::string e;
    if (!StartStream(&e)) {
      if (error) *error = e;
      return false;
    }
    ring_->Reopen();
    stop_ = false;
    thread_ = std::thread(&AravisSource::ReceiveLoop, this);
    return true;
  }

  void Stop() override {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
    StopStream();
    if (camera_) counters_.SetState(ConnectionState::kOpen);
  }

  CameraStatistics statistics() const override {
    CameraStatistics s;
    counters_.Fill(*this, &s);
    s.driver_completed = completed_;
    s.driver_failures = failures_;
    s.driver_underruns = underruns_;
    s.driver_missing_packets = missing_packets_;
    s.driver_resent_packets = resent_packets_;
    s.rescans = rescans_;
    return s;
  }
  ConnectionState state() const override { return counters_.GetState(); }
  CameraInfo info() const override {
    std::lock_guard<std::mutex> lock(info_mutex_);
    return info_;
  }

  void RequestRescan() override { rescan_requested_ = true; }

  bool FireSoftwareTrigger(int64_t sequence) override {
    if (counters_.GetState() != ConnectionState::kStreaming) return false;
    // One numbered fire outstanding at a time (see AwaitOutstandingFrame):
    // hold this one until the previous fire's frame arrived, for at most
    // software_trigger_hold_ms (3/4 period by default). Unnumbered priming
    // fires (Acquisition::Start) are not held.
    const int64_t hold_ns = config_.software_trigger_hold_ms < 0
                                ? trigger_period_ns_.load() * 3 / 4
                                : static_cast<int64_t>(config_.software_trigger_hold_ms * 1e6);
    if (sequence >= 0 && hold_ns > 0) AwaitOutstandingFrame(hold_ns);
    // The command is sent on our own reference to the camera, without
    // holding control_mutex_: to a camera that has just vanished it blocks
    // for Aravis's GVCP retries (seconds), and the receive thread must be
    // able to tear the stream down and reconnect meanwhile.
    ArvCamera* camera = nullptr;
    {
      std::unique_lock<std::mutex> lock(control_mutex_, std::try_to_lock);
      if (!lock.owns_lock() || !camera_ || counters_.GetState() != ConnectionState::kStreaming) return false;
      camera = ARV_CAMERA(g_object_ref(camera_));
      NoteTriggerFired(sequence);
    }
    GError* err = nullptr;
    arv_camera_software_trigger(camera, &err);
    g_object_unref(camera);
    if (err) {
      g_clear_error(&err);
      WithdrawTriggerFired(sequence);
      return false;
    }
    return true;
  }

 private:
  // ------------------------------------------------------------ device

  bool OpenDevice(std::string* error) {
    std::lock_guard<std::mutex> lock(control_mutex_);
    GError* err = nullptr;
    // Aravis matches the id against device ids ("Aravis-Fake-CT0"),
    // vendor-serial, user-defined names, physical ids and addresses, but not
    // the bare serial number: resolve a serial through the device list.
    ArvCamera* camera = arv_camera_new(config_.id.c_str(), &err);
    if (!camera) {
      const std::string by_serial = DeviceIdForSerial(config_.id);
      if (!by_serial.empty()) {
        g_clear_error(&err);
        camera = arv_camera_new(by_serial.c_str(), &err);
      }
    }
    if (!camera) {
      std::string m = err ? TakeError(&err) : "not found";
      std::string found;
      for (const auto& d : ListAravisDevices()) found += "\n  " + d;
      *error = Describe(config_) + ": id: no such camera (" + m + "). Cameras found:" +
               (found.empty() ? std::string(" none") : found) +
               "\nCheck the id (device id, serial, user name or IP address), cabling and network.";
      return false;
    }
    camera_ = camera;
    control_lost_ = false;
    ArvDevice* device = arv_camera_get_device(camera_);
    control_lost_handler_ = g_signal_connect(device, "control-lost", G_CALLBACK(&OnControlLost), this);
    if (!Configure(error)) {
      CloseDeviceLocked();
      return false;
    }
    return true;
  }

  static std::string DeviceIdForSerial(const std::string& serial) {
    std::lock_guard<std::mutex> lock(DeviceListMutex());
    arv_update_device_list();
    const unsigned n = arv_get_n_devices();
    for (unsigned i = 0; i < n; ++i) {
      const char* s = arv_get_device_serial_nbr(i);
      const char* id = arv_get_device_id(i);
      if (s && id && serial == s) return id;
    }
    return "";
  }

  void CloseDevice() {
    std::lock_guard<std::mutex> lock(control_mutex_);
    CloseDeviceLocked();
  }
  void CloseDeviceLocked() {
    if (camera_) {
      if (control_lost_handler_)
        g_signal_handler_disconnect(arv_camera_get_device(camera_), control_lost_handler_);
      control_lost_handler_ = 0;
      g_object_unref(camera_);
      camera_ = nullptr;
    }
  }

  // Stream and device teardown of a camera that does not answer. Destroying
  // the ArvGvStream and the ArvCamera still talks to it (the stream channel
  // is closed and control given up with GVCP retries: 4.5 s measured for a
  // vanished fake camera, blocking the reconnection that long), so both are
  // destroyed on a reaper thread, together with the pooled buffers the stream
  // still holds (returned to the pool once the stream thread has stopped),
  // and the reconnection attempts start at once.
  void AbandonDevice() {
    std::lock_guard<std::mutex> lock(control_mutex_);
    if (stream_) UpdateDriverStats(true);
    ArvStream* stream = stream_;
    stream_ = nullptr;
    auto held = std::make_shared<std::vector<FrameRef>>(std::move(lent_));
    lent_.assign(held->size(), FrameRef());
    lent_count_ = 0;
    ArvCamera* camera = camera_;
    if (camera_ && control_lost_handler_)
      g_signal_handler_disconnect(arv_camera_get_device(camera_), control_lost_handler_);
    control_lost_handler_ = 0;
    camera_ = nullptr;
    if (reaper_.joinable()) reaper_.join();  // the previous one (two losses within seconds)
    reaper_ = std::thread([stream, camera, held] {
      if (stream) g_object_unref(stream);  // joins the stream thread
      if (camera) g_object_unref(camera);
      held->clear();
    });
  }

  static void OnControlLost(ArvDevice*, gpointer user) {
    // Called from an Aravis thread: only set a flag.
    static_cast<AravisSource*>(user)->control_lost_ = true;
  }

  bool Configure(std::string* error) {
    GError* err = nullptr;
    const std::string who = Describe(config_);
    {
      std::lock_guard<std::mutex> lock(info_mutex_);
      info_.vendor = Str(arv_camera_get_vendor_name(camera_, nullptr));
      info_.model = Str(arv_camera_get_model_name(camera_, nullptr));
      info_.serial = Str(arv_camera_get_device_serial_number(camera_, nullptr));
      info_.device_id = Str(arv_camera_get_device_id(camera_, nullptr));
      arv_camera_get_sensor_size(camera_, &info_.sensor_width, &info_.sensor_height, nullptr);
    }
    // Stop anything a previous owner left running.
    arv_camera_stop_acquisition(camera_, nullptr);

    // Pixel format.
    guint n = 0;
    gint64* formats = arv_camera_dup_available_pixel_formats(camera_, &n, nullptr);
    const char** names = arv_camera_dup_available_pixel_formats_as_strings(camera_, &n, nullptr);
    bool offered = false;
    std::string offered_names;
    for (guint i = 0; i < n; ++i) {
      if (formats && static_cast<ArvPixelFormat>(formats[i]) == ToArv(config_.pixel_format)) offered = true;
      if (names && names[i]) offered_names += std::string(offered_names.empty() ? "" : ", ") + names[i];
    }
    g_free(formats);
    g_free(names);
    if (!offered && n > 0) {
      *error = who + ": pixel_format '" + PixelFormatName(config_.pixel_format) +
               "' is not offered by the device (it offers: " + offered_names + ")";
      return false;
    }
    arv_camera_set_pixel_format(camera_, ToArv(config_.pixel_format), &err);
    if (err) {
      *error = who + ": pixel_format '" + PixelFormatName(config_.pixel_format) + "': " + TakeError(&err);
      return false;
    }

    // Region of interest.
    gint wmin = 0, wmax = 0, hmin = 0, hmax = 0;
    arv_camera_get_width_bounds(camera_, &wmin, &wmax, nullptr);
    arv_camera_get_height_bounds(camera_, &hmin, &hmax, nullptr);
    int sw = info_.sensor_width, sh = info_.sensor_height;
    int w = config_.roi.width > 0 ? config_.roi.width : sw - config_.roi.x;
    int h = config_.roi.height > 0 ? config_.roi.height : sh - config_.roi.y;
    if (w < wmin || w > wmax || h < hmin || h > hmax || config_.roi.x + w > sw || config_.roi.y + h > sh) {
      *error = who + ": roi [" + std::to_string(config_.roi.x) + ", " + std::to_string(config_.roi.y) +
               ", " + std::to_string(w) + ", " + std::to_string(h) + "] does not fit the sensor " +
               std::to_string(sw) + "x" + std::to_string(sh) + " (width " + std::to_string(wmin) +
               ".." + std::to_string(wmax) + ", height " + std::to_string(hmin) + ".." +
               std::to_string(hmax) + ")";
      return false;
    }
    arv_camera_set_region(camera_, config_.roi.x, config_.roi.y, w, h, &err);
    if (err) {
      *error = who + ": roi: " + TakeError(&err);
      return false;
    }
    gint rx, ry, rw, rh;
    arv_camera_get_region(camera_, &rx, &ry, &rw, &rh, nullptr);
    width_ = rw;
    height_ = rh;

    // Exposure and gain (left alone when < 0).
    if (config_.exposure_us >= 0) {
      double lo = 0, hi = 0;
      arv_camera_get_exposure_time_bounds(camera_, &lo, &hi, nullptr);
      if (config_.exposure_us < lo || config_.exposure_us > hi) {
        *error = who + ": exposure_us " + std::to_string(config_.exposure_us) + " outside the device range " +
                 std::to_string(lo) + ".." + std::to_string(hi);
        return false;
      }
      arv_camera_set_exposure_time(camera_, config_.exposure_us, &err);
      if (err) {
        *error = who + ": exposure_us: " + TakeError(&err);
        return false;
      }
    }
    if (config_.gain_db >= 0) {
      double lo = 0, hi = 0;
      arv_camera_get_gain_bounds(camera_, &lo, &hi, nullptr);
      if (config_.gain_db < lo || config_.gain_db > hi) {
        *error = who + ": gain_db " + std::to_string(config_.gain_db) + " outside the device range " +
                 std::to_string(lo) + ".." + std::to_string(hi);
        return false;
      }
      arv_camera_set_gain(camera_, config_.gain_db, &err);
      if (err) {
        *error = who + ": gain_db: " + TakeError(&err);
        return false;
      }
    }

    // Frame rate and trigger.
    double fmin = 0, fmax = 0;
    const bool rate_available = arv_camera_is_frame_rate_available(camera_, nullptr);
    if (rate_available) arv_camera_get_frame_rate_bounds(camera_, &fmin, &fmax, nullptr);
    if (rate_available && (config_.frame_rate_hz < fmin || config_.frame_rate_hz > fmax)) {
      *error = who + ": frame_rate_hz " + std::to_string(config_.frame_rate_hz) +
               " is impossible for this device (range " + std::to_string(fmin) + ".." +
               std::to_string(fmax) + " Hz at this ROI and pixel format)";
      return false;
    }
    switch (config_.trigger_mode) {
      case TriggerMode::kFreeRun:
        arv_camera_clear_triggers(camera_, nullptr);
        if (rate_available) arv_camera_set_frame_rate(camera_, config_.frame_rate_hz, &err);
        break;
      case TriggerMode::kSoftware:
        if (!arv_camera_is_software_trigger_supported(camera_, nullptr)) {
          *error = who + ": trigger 'software': the device has no TriggerSoftware command";
          return false;
        }
        // The acquisition rate caps the trigger rate: open it fully.
        if (rate_available) arv_camera_set_frame_rate(camera_, fmax, nullptr);
        arv_camera_set_trigger(camera_, "Software", &err);
        break;
      case TriggerMode::kHardware:
        if (rate_available) arv_camera_set_frame_rate(camera_, fmax, nullptr);
        arv_camera_set_trigger(camera_, config_.trigger_source.c_str(), &err);
        break;
    }
    if (err) {
      *error = who + ": trigger '" + TriggerModeName(config_.trigger_mode) + "' source '" +
               config_.trigger_source + "': " + TakeError(&err);
      return false;
    }

    // GigE transport.
    if (arv_camera_is_gv_device(camera_)) {
      if (config_.packet_size_bytes > 0) {
        arv_camera_gv_set_packet_size(camera_, config_.packet_size_bytes, &err);
        if (err) {
          *error = who + ": packet_size " + std::to_string(config_.packet_size_bytes) + ": " + TakeError(&err);
          return false;
        }
      } else {
        arv_camera_gv_auto_packet_size(camera_, nullptr);
      }
    }
    payload_ = arv_camera_get_payload(camera_, nullptr);
    if (payload_ < static_cast<size_t>(width_) * height_) payload_ = static_cast<size_t>(width_) * height_;
    return true;
  }

  static std::string Str(const char* s) { return s ? s : ""; }

  // ------------------------------------------------------------ stream

  bool StartStream(std::string* error) {
    std::lock_guard<std::mutex> lock(control_mutex_);
    GError* err = nullptr;
    stream_ = arv_camera_create_stream(camera_, &AravisSource::StreamCallback, this, &err);
    if (!stream_) {
      *error = Describe(config_) + ": cannot create the stream: " + (err ? TakeError(&err) : "?");
      return false;
    }
    if (ARV_IS_GV_STREAM(stream_)) {
      if (config_.socket_buffer_bytes > 0)
        g_object_set(stream_, "socket-buffer", ARV_GV_STREAM_SOCKET_BUFFER_FIXED, "socket-buffer-size",
                     config_.socket_buffer_bytes, nullptr);
      else
        g_object_set(stream_, "socket-buffer", ARV_GV_STREAM_SOCKET_BUFFER_AUTO, nullptr);
    }
    zero_copy_ = config_.pixel_format == PixelFormat::kMono8;
    const int lend = std::max(2, config_.stream_buffers);
    const int num_pool = lend + config_.ring_capacity + config_.downstream_buffers;
    const size_t bytes = zero_copy_ ? payload_ : static_cast<size_t>(width_) * height_;
    if (!pool_ || pool_->num_buffers() != num_pool || pool_->bytes_per_buffer() != bytes) {
      pool_ = FramePool::Create(num_pool, bytes);
      arv_buffers_.assign(num_pool, nullptr);
    }
    lent_.assign(pool_->num_buffers(), FrameRef());
    lent_count_ = 0;
    if (zero_copy_) {
      for (int i = 0; i < pool_->num_buffers(); ++i) {
        if (arv_buffers_[i]) g_object_unref(arv_buffers_[i]);
        arv_buffers_[i] = arv_buffer_new_full(bytes, pool_->slot_data(i),
                                              reinterpret_cast<void*>(static_cast<intptr_t>(i)), nullptr);
      }
      LendBuffers();
    } else {
      for (int i = 0; i < lend; ++i) arv_stream_push_buffer(stream_, arv_buffer_new(payload_, nullptr));
    }
    frames_expected_since_ns_ = HostNowNs();
    gap_.Reset();
    ResetTriggerAssociation();
    arv_camera_start_acquisition(camera_, &err);
    if (err) {
      *error = Describe(config_) + ": cannot start acquisition: " + TakeError(&err);
      return false;
    }
    counters_.SetState(ConnectionState::kStreaming);
    return true;
  }

  static void StreamCallback(void* user, ArvStreamCallbackType type, ArvBuffer*) {
    // Runs in Aravis's stream thread. Only the priority is touched here.
    auto* self = static_cast<AravisSource*>(user);
    if (type == ARV_STREAM_CALLBACK_TYPE_INIT && self->config_.realtime_priority) {
      if (!RaiseThreadPriority(10, nullptr) && !arv_make_thread_realtime(10)) arv_make_thread_high_priority(-10);
    }
  }

  void LendBuffers() {
    const int lend = std::max(2, config_.stream_buffers);
    while (lent_count_ < lend) {
      FrameRef ref = AcquireWritable(pool_.get(), ring_.get());
      if (!ref) break;
      const int slot = ref.slot();
      lent_[slot] = std::move(ref);
      ++lent_count_;
      g_object_ref(arv_buffers_[slot]);  // the stream's reference
      arv_stream_push_buffer(stream_, arv_buffers_[slot]);
    }
  }

  void StopStream() {
    std::lock_guard<std::mutex> lock(control_mutex_);
    if (camera_ && stream_) arv_camera_stop_acquisition(camera_, nullptr);
    if (stream_) {
      UpdateDriverStats(true);
      g_object_unref(stream_);  // stops the stream thread, unrefs queued buffers
      stream_ = nullptr;
    }
    for (auto& r : lent_) r.Reset();
    lent_count_ = 0;
  }

  void UpdateDriverStats(bool final_update) {
    if (!stream_) return;
    guint64 c = 0, f = 0, u = 0;
    arv_stream_get_statistics(stream_, &c, &f, &u);
    const uint64_t mp = arv_stream_get_info_uint64_by_name(stream_, "n_missing_packets");
    const uint64_t rp = arv_stream_get_info_uint64_by_name(stream_, "n_resent_packets");
    completed_ = base_completed_ + c;
    failures_ = base_failures_ + f;
    underruns_ = base_underruns_ + u;
    missing_packets_ = base_missing_ + mp;
    resent_packets_ = base_resent_ + rp;
    if (final_update) {
      base_completed_ = completed_;
      base_failures_ = failures_;
      base_underruns_ = underruns_;
      base_missing_ = missing_packets_;
      base_resent_ = resent_packets_;
    }
  }

  // ------------------------------------------------------------ receive thread

  void ReceiveLoop() {
    if (config_.realtime_priority) {
      std::string warning;
      RaiseThreadPriority(5, &warning);  // failure is fine: a warning only
    }
    const int64_t stall_ns = static_cast<int64_t>(config_.effective_stall_timeout_ms() * 1e6);
    int64_t last_stats_ns = 0;
    while (!stop_) {
      if (counters_.GetState() == ConnectionState::kStreaming) {
        if (zero_copy_) LendBuffers();
        ArvBuffer* buffer = arv_stream_timeout_pop_buffer(stream_, 20000);
        const int64_t now = HostNowNs();
        if (buffer) {
          HandleBuffer(buffer, now);
        } else if (zero_copy_ && lent_count_ == 0) {
          // Every pooled buffer is held downstream: the frames the camera is
          // sending now are lost (counted by Aravis as underruns).
        }
        if (now - last_stats_ns > 100'000'000) {
          UpdateDriverStats(false);
          last_stats_ns = now;
        }
        if (control_lost_ || Stalled(now, stall_ns)) {
          const std::string why = control_lost_ ? "control channel lost"
                                                : "no frame for " + std::to_string(stall_ns / 1000000) + " ms";
          counters_.SetError(Describe(config_) + ": " + why);
          counters_.disconnects++;
          counters_.SetState(ConnectionState::kLost);
          AbandonDevice();
          next_reconnect_ns_ = now;
        }
      } else {
        if (!config_.auto_reconnect) {
          std::this_thread::sleep_for(std::chrono::milliseconds(20));
          continue;
        }
        const int64_t now = HostNowNs();
        // A hot-plug arrival (RequestRescan) retries at once; otherwise every
        // reconnect_interval_ms.
        const bool rescan = rescan_requested_.exchange(false);
        if (!rescan && now < next_reconnect_ns_) {
          std::this_thread::sleep_for(std::chrono::milliseconds(10));
          continue;
        }
        next_reconnect_ns_ = now + static_cast<int64_t>(config_.reconnect_interval_ms * 1e6);
        counters_.SetState(ConnectionState::kReconnecting);
        if (rescan) {
          // A re-plugged USB3 Vision camera is a new libusb device: Aravis
          // finds it only after its device list is rebuilt.
          rescans_++;
          std::lock_guard<std::mutex> lock(DeviceListMutex());
          arv_update_device_list();
        }
        std::string e;
        if (OpenDevice(&e) && StartStream(&e)) {
          counters_.reconnects++;
        } else {
          counters_.SetError(e);
          StopStream();
          CloseDevice();
          counters_.SetState(ConnectionState::kLost);
        }
      }
    }
  }

  bool Stalled(int64_t now, int64_t stall_ns) const {
    const int64_t last = std::max(counters_.last_frame_host_ns.load(), frames_expected_since_ns_);
    if (now - last < stall_ns) return false;
    if (config_.trigger_mode == TriggerMode::kFreeRun) return true;
    // Triggered: only a stall if pulses kept coming after the last frame.
    auto log = std::atomic_load(&trigger_log_);
    if (!log) return false;
    const TriggerPulse p = log->Last();
    return p.sequence >= 0 && p.host_ns > last + stall_ns / 2;
  }

  void HandleBuffer(ArvBuffer* buffer, int64_t now) {
    const ArvBufferStatus status = arv_buffer_get_status(buffer);
    FrameRef frame;
    if (zero_copy_) {
      const int slot = static_cast<int>(reinterpret_cast<intptr_t>(arv_buffer_get_user_data(buffer)));
      g_object_unref(buffer);  // the stream's reference
      if (slot < 0 || slot >= static_cast<int>(lent_.size()) || !lent_[slot]) return;
      frame = std::move(lent_[slot]);
      --lent_count_;
    } else {
      frame = AcquireWritable(pool_.get(), ring_.get());
      if (!frame) {
        counters_.dropped_no_buffer++;
        arv_stream_push_buffer(stream_, buffer);
        return;
      }
      size_t size = 0;
      const void* data = arv_buffer_get_data(buffer, &size);
      if (status == ARV_BUFFER_STATUS_SUCCESS && size >= static_cast<size_t>(width_) * height_) {
        cv::Mat bayer(height_, width_, CV_8UC1, const_cast<void*>(data));
        cv::Mat grey(height_, width_, CV_8UC1, frame.mutable_data());
        cv::cvtColor(bayer, grey, internal::BayerToGreyCode(config_.pixel_format));
      }
    }
    FrameInfo* info = frame.mutable_info();
    info->camera_index = camera_index_;
    info->camera_frame_id = arv_buffer_get_frame_id(buffer);
    info->camera_timestamp_ns = static_cast<int64_t>(arv_buffer_get_timestamp(buffer));
    info->host_timestamp_ns = now;
    info->source_pixel_format = config_.pixel_format;
    info->width = width_;
    info->height = height_;
    info->stride = width_;
    info->status = ToStatus(status);
    if (!zero_copy_) arv_stream_push_buffer(stream_, buffer);
    // Buffers that failed before the leader was parsed carry no valid id.
    const uint64_t gap = (status == ARV_BUFFER_STATUS_SUCCESS || status == ARV_BUFFER_STATUS_MISSING_PACKETS) &&
                                 info->camera_frame_id != 0
                             ? gap_.Add(info->camera_frame_id)
                             : 0;
    counters_.missing += gap;
    info->trigger_sequence = TriggerSequenceFor(now, gap, info->camera_timestamp_ns);
    PublishFrame(std::move(frame), ring_.get(), &counters_);
  }

  ArvCamera* camera_ = nullptr;
  ArvStream* stream_ = nullptr;
  gulong control_lost_handler_ = 0;
  std::atomic<bool> control_lost_{false};
  std::atomic<bool> rescan_requested_{false};
  std::atomic<uint64_t> rescans_{0};
  std::mutex control_mutex_;  // camera_/stream_ creation and destruction vs. trigger
  mutable std::mutex info_mutex_;
  CameraInfo info_;
  int width_ = 0, height_ = 0;
  size_t payload_ = 0;
  bool zero_copy_ = true;
  std::shared_ptr<FramePool> pool_;
  std::vector<ArvBuffer*> arv_buffers_;
  std::vector<FrameRef> lent_;  // pooled buffers currently lent to the stream
  int lent_count_ = 0;
  std::thread thread_;
  std::thread reaper_;  // destroys the stream and camera of a lost camera (AbandonDevice)
  std::atomic<bool> stop_{false};
  int64_t frames_expected_since_ns_ = 0;
  int64_t next_reconnect_ns_ = 0;
  FrameIdGapCounter gap_;
  SourceCounters counters_;
  std::atomic<uint64_t> completed_{0}, failures_{0}, underruns_{0}, missing_packets_{0}, resent_packets_{0};
  uint64_t base_completed_ = 0, base_failures_ = 0, base_underruns_ = 0, base_missing_ = 0, base_resent_ = 0;

 public:
  void ReleaseArvBuffers() {
    for (auto*& b : arv_buffers_)
      if (b) {
        g_object_unref(b);
        b = nullptr;
      }
  }
};

}  // namespace

std::unique_ptr<CameraSource> CreateAravisSource(const CameraConfig& config, int camera_index) {
  return std::make_unique<AravisSource>(config, camera_index);
}

}  // namespace conetrack::drivers::internal

namespace conetrack::drivers {

std::vector<std::string> ListAravisDevices() {
  std::vector<std::string> out;
  std::lock_guard<std::mutex> lock(internal::DeviceListMutex());
  arv_update_device_list();
  const unsigned n = arv_get_n_devices();
  for (unsigned i = 0; i < n; ++i) {
    auto s = [](const char* p) { return std::string(p ? p : "?"); };
    out.push_back(s(arv_get_device_id(i)) + " (" + s(arv_get_device_vendor(i)) + " " + s(arv_get_device_model(i)) +
                  ", serial " + s(arv_get_device_serial_nbr(i)) + ", " + s(arv_get_device_address(i)) + ", " +
                  s(arv_get_device_protocol(i)) + ")");
  }
  return out;
}

}  // namespace conetrack::drivers
