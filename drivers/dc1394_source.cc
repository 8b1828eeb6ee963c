// libdc1394 (IIDC / FireWire) camera source. Built only when libdc1394 is
// found. Written against the real API (video mode, framerate, Format7 ROI,
// external / software trigger, DMA ring via dc1394_capture_setup /
// dequeue / enqueue); it could not be exercised on this machine (no FireWire
// hardware). Its frame conversion (dc1394_convert.cc) is unit-tested.
//
// Buffer flow: libdc1394 owns a DMA ring of stream_buffers frames; the
// receive thread dequeues a filled frame (POLICY_WAIT with a select()
// timeout on the capture fd), converts it into a pooled grey buffer,
// enqueues the DMA frame back at once and publishes the pooled frame.
#include <dc1394/dc1394.h>
#include <sys/select.h>

#include <cmath>
#include <cstdlib>
#include <thread>

#include "drivers/dc1394_convert.h"
#include "drivers/sources_internal.h"

namespace conetrack::drivers::internal {
namespace {

Dc1394FrameView::Coding ToCoding(dc1394color_coding_t c) {
  switch (c) {
    case DC1394_COLOR_CODING_MONO8: return Dc1394FrameView::Coding::kMono8;
    case DC1394_COLOR_CODING_RAW8: return Dc1394FrameView::Coding::kRaw8;
    case DC1394_COLOR_CODING_YUV422: return Dc1394FrameView::Coding::kYuv422;
    case DC1394_COLOR_CODING_MONO16: return Dc1394FrameView::Coding::kMono16;
    case DC1394_COLOR_CODING_RAW16: return Dc1394FrameView::Coding::kRaw16;
    default: return Dc1394FrameView::Coding::kUnsupported;
  }
}

PixelFormat ToBayer(dc1394color_filter_t f) {
  switch (f) {
    case DC1394_COLOR_FILTER_RGGB: return PixelFormat::kBayerRG8;
    case DC1394_COLOR_FILTER_GBRG: return PixelFormat::kBayerGB8;
    case DC1394_COLOR_FILTER_GRBG: return PixelFormat::kBayerGR8;
    case DC1394_COLOR_FILTER_BGGR: return PixelFormat::kBayerBG8;
  }
  return PixelFormat::kBayerRG8;
}

class Dc1394Source : public ThreadedSource {
 public:
  Dc1394Source(const CameraConfig& config, int index) : ThreadedSource(config, index) {}
  ~Dc1394Source() override {
    Stop();
    Close();
  }

  bool Open(std::string* error) override {
    const std::string who = "camera '" + config_.name + "' (dc1394 id '" + config_.id + "')";
    auto fail = [&](const std::string& m) {
      if (error) *error = who + ": " + m;
      Close();
      return false;
    };
    bus_ = dc1394_new();
    if (!bus_) return fail("cannot initialise libdc1394 (is the firewire-core driver loaded? /dev/fw* readable?)");
    dc1394camera_list_t* list = nullptr;
    if (dc1394_camera_enumerate(bus_, &list) != DC1394_SUCCESS || !list)
      return fail("cannot enumerate IIDC cameras");
    uint64_t guid = 0;
    std::string found;
    for (uint32_t i = 0; i < list->num; ++i) {
      char buf[32];
      snprintf(buf, sizeof buf, "0x%016llx", static_cast<unsigned long long>(list->ids[i].guid));
      found += std::string(found.empty() ? "" : ", ") + buf;
      if (config_.id.empty() && i == 0) guid = list->ids[i].guid;
      if (!config_.id.empty() && std::strtoull(config_.id.c_str(), nullptr, 16) == list->ids[i].guid)
        guid = list->ids[i].guid;
    }
    dc1394_camera_free_list(list);
    if (guid == 0) return fail("id: no such camera (found: " + (found.empty() ? std::string("none") : found) + ")");
    camera_ = dc1394_camera_new(bus_, guid);
    if (!camera_) return fail("cannot open the camera (in use by another program?)");
    info_.vendor = camera_->vendor ? camera_->vendor : "";
    info_.model = camera_->model ? camera_->model : "";
    info_.device_id = config_.id;

    // Colour coding wanted on the wire.
    dc1394color_coding_t want = DC1394_COLOR_CODING_MONO8;
    if (config_.pixel_format != PixelFormat::kMono8) want = DC1394_COLOR_CODING_RAW8;
    dc1394_video_set_iso_speed(camera_, DC1394_ISO_SPEED_400);

    dc1394video_modes_t modes;
    if (dc1394_video_get_supported_modes(camera_, &modes) != DC1394_SUCCESS) return fail("cannot list video modes");
    dc1394video_mode_t mode = DC1394_VIDEO_MODE_MIN;
    bool have_mode = false;
    const bool want_roi = config_.roi.width > 0 || config_.roi.x > 0 || config_.roi.y > 0;
    uint32_t best_w = 0;
    for (uint32_t i = 0; i < modes.num; ++i) {
      const dc1394video_mode_t m = modes.modes[i];
      dc1394color_coding_t c;
      if (dc1394_get_color_coding_from_video_mode(camera_, m, &c) != DC1394_SUCCESS || c != want) continue;
      if (dc1394_is_video_mode_scalable(m) != want_roi) continue;
      uint32_t w = 0, h = 0;
      dc1394_get_image_size_from_video_mode(camera_, m, &w, &h);
      if (want_roi || w > best_w) {
        mode = m;
        best_w = w;
        have_mode = true;
        if (want_roi) break;
      }
    }
    if (!have_mode)
      return fail(std::string("pixel_format '") + PixelFormatName(config_.pixel_format) +
                  "': no " + (want_roi ? "Format7 (ROI)" : "fixed") + " video mode with that coding");
    if (dc1394_video_set_mode(camera_, mode) != DC1394_SUCCESS) return fail("cannot set the video mode");
    if (want_roi) {
      if (dc1394_format7_set_roi(camera_, mode, want, DC1394_USE_MAX_AVAIL, config_.roi.x, config_.roi.y,
                                 config_.roi.width, config_.roi.height) != DC1394_SUCCESS)
        return fail("roi: rejected by the camera's Format7 unit");
    } else {
      dc1394framerates_t rates;
      dc1394_video_get_supported_framerates(camera_, mode, &rates);
      bool ok = false;
      std::string offered;
      for (uint32_t i = 0; i < rates.num; ++i) {
        float f = 0;
        dc1394_framerate_as_float(rates.framerates[i], &f);
        offered += std::string(offered.empty() ? "" : ", ") + std::to_string(f);
        if (std::fabs(f - config_.frame_rate_hz) < 0.01 * config_.frame_rate_hz) {
          dc1394_video_set_framerate(camera_, rates.framerates[i]);
          ok = true;
        }
      }
      if (!ok)
        return fail("frame_rate_hz " + std::to_string(config_.frame_rate_hz) + " is impossible in this mode (offered: " +
                    offered + " Hz)");
    }
    uint32_t w = 0, h = 0;
    dc1394_get_image_size_from_video_mode(camera_, mode, &w, &h);
    if (want_roi) {
      w = config_.roi.width;
      h = config_.roi.height;
    }
    width_ = static_cast<int>(w);
    height_ = static_cast<int>(h);
    if (config_.exposure_us >= 0) {
      dc1394_feature_set_mode(camera_, DC1394_FEATURE_SHUTTER, DC1394_FEATURE_MODE_MANUAL);
      dc1394_feature_set_absolute_control(camera_, DC1394_FEATURE_SHUTTER, DC1394_ON);
      if (dc1394_feature_set_absolute_value(camera_, DC1394_FEATURE_SHUTTER, config_.exposure_us * 1e-6f) !=
          DC1394_SUCCESS)
        return fail("exposure_us: rejected by the camera");
    }
    if (config_.gain_db >= 0) {
      dc1394_feature_set_mode(camera_, DC1394_FEATURE_GAIN, DC1394_FEATURE_MODE_MANUAL);
      dc1394_feature_set_absolute_control(camera_, DC1394_FEATURE_GAIN, DC1394_ON);
      if (dc1394_feature_set_absolute_value(camera_, DC1394_FEATURE_GAIN, static_cast<float>(config_.gain_db)) !=
          DC1394_SUCCESS)
        return fail("gain_db: rejected by the camera");
    }
    if (config_.trigger_mode == TriggerMode::kFreeRun) {
      dc1394_external_trigger_set_power(camera_, DC1394_OFF);
    } else {
      dc1394_external_trigger_set_mode(camera_, DC1394_TRIGGER_MODE_0);
      dc1394trigger_source_t src = DC1394_TRIGGER_SOURCE_0;
      if (config_.trigger_mode == TriggerMode::kSoftware) src = DC1394_TRIGGER_SOURCE_SOFTWARE;
      else if (config_.trigger_source == "Line1") src = DC1394_TRIGGER_SOURCE_1;
      else if (config_.trigger_source == "Line2") src = DC1394_TRIGGER_SOURCE_2;
      else if (config_.trigger_source == "Line3") src = DC1394_TRIGGER_SOURCE_3;
      if (dc1394_external_trigger_set_source(camera_, src) != DC1394_SUCCESS ||
          dc1394_external_trigger_set_power(camera_, DC1394_ON) != DC1394_SUCCESS)
        return fail("trigger_source '" + config_.trigger_source + "': rejected by the camera");
    }
    pool_ = FramePool::Create(config_.ring_capacity + config_.downstream_buffers, static_cast<size_t>(width_) * height_);
    counters_.SetState(ConnectionState::kOpen);
    return true;
  }

  bool FireSoftwareTrigger(int64_t sequence) override {
    if (!camera_) return false;
    NoteTriggerFired(sequence);
    if (dc1394_software_trigger_set_power(camera_, DC1394_ON) == DC1394_SUCCESS) return true;
    WithdrawTriggerFired(sequence);
    return false;
  }

  CameraInfo info() const override { return info_; }

 private:
  bool IsOpen() const override { return camera_ != nullptr; }

  bool BeginStreaming(std::string* error) override {
    if (dc1394_capture_setup(camera_, config_.stream_buffers, DC1394_CAPTURE_FLAGS_DEFAULT) != DC1394_SUCCESS ||
        dc1394_video_set_transmission(camera_, DC1394_ON) != DC1394_SUCCESS) {
      if (error) *error = "camera '" + config_.name + "': cannot start the DMA capture (bandwidth? try fewer cameras per bus)";
      return false;
    }
    capturing_ = true;
    return true;
  }

  void EndStreaming() override {
    if (!capturing_) return;
    dc1394_video_set_transmission(camera_, DC1394_OFF);
    dc1394_capture_stop(camera_);
    capturing_ = false;
  }

  void Close() {
    if (camera_) dc1394_camera_free(camera_);
    if (bus_) dc1394_free(bus_);
    camera_ = nullptr;
    bus_ = nullptr;
  }

  void ReceiveLoop() override {
    const int fd = dc1394_capture_get_fileno(camera_);
    const int64_t stall_ns = static_cast<int64_t>(config_.effective_stall_timeout_ms() * 1e6);
    int64_t last = HostNowNs();
    while (!stop_) {
      fd_set set;
      FD_ZERO(&set);
      FD_SET(fd, &set);
      timeval tv{0, 20000};
      if (select(fd + 1, &set, nullptr, nullptr, &tv) <= 0) {
        const int64_t now = HostNowNs();
        if (now - last > stall_ns && counters_.GetState() == ConnectionState::kStreaming &&
            config_.trigger_mode == TriggerMode::kFreeRun) {
          counters_.disconnects++;
          counters_.SetState(ConnectionState::kLost);
          counters_.SetError("camera '" + config_.name + "': no frame for " + std::to_string(stall_ns / 1000000) + " ms");
        }
        continue;
      }
      dc1394video_frame_t* dma = nullptr;
      if (dc1394_capture_dequeue(camera_, DC1394_CAPTURE_POLICY_POLL, &dma) != DC1394_SUCCESS || !dma) continue;
      const int64_t now = HostNowNs();
      last = now;
      if (counters_.GetState() == ConnectionState::kLost) {
        counters_.reconnects++;
        counters_.SetState(ConnectionState::kStreaming);
      }
      FrameRef frame = AcquireWritable(pool_.get(), ring_.get());
      if (!frame) {
        counters_.dropped_no_buffer++;
        dc1394_capture_enqueue(camera_, dma);
        continue;
      }
      Dc1394FrameView v;
      v.image = dma->image;
      v.image_bytes = dma->image_bytes;
      v.width = static_cast<int>(dma->size[0]);
      v.height = static_cast<int>(dma->size[1]);
      v.stride = static_cast<int>(dma->stride);
      v.coding = ToCoding(dma->color_coding);
      v.bayer = ToBayer(dma->color_filter);
      v.data_depth = static_cast<int>(dma->data_depth);
      v.timestamp_us = dma->timestamp;
      v.frames_behind = dma->frames_behind;
      v.id = dma->id;
      std::string e;
      const bool corrupt = dc1394_capture_is_frame_corrupt(camera_, dma) == DC1394_TRUE;
      const bool ok = ConvertDc1394Frame(v, frame.mutable_data(), width_, &e);
      FrameInfo* info = frame.mutable_info();
      info->camera_index = camera_index_;
      info->camera_frame_id = frame_counter_++;
      info->camera_timestamp_ns = static_cast<int64_t>(dma->timestamp) * 1000;
      info->host_timestamp_ns = now;
      info->trigger_sequence = TriggerSequenceFor(now, 0);
      info->source_pixel_format = config_.pixel_format;
      info->width = width_;
      info->height = height_;
      info->stride = width_;
      info->status = !ok ? FrameStatus::kError : (corrupt ? FrameStatus::kIncomplete : FrameStatus::kComplete);
      if (!ok) counters_.SetError(e);
      dc1394_capture_enqueue(camera_, dma);
      PublishFrame(std::move(frame), ring_.get(), &counters_);
    }
  }

  dc1394_t* bus_ = nullptr;
  dc1394camera_t* camera_ = nullptr;
  bool capturing_ = false;
  CameraInfo info_;
  int width_ = 0, height_ = 0;
  std::shared_ptr<FramePool> pool_;
  uint64_t frame_counter_ = 0;
};

}  // namespace

std::unique_ptr<CameraSource> CreateDc1394Source(const CameraConfig& config, int camera_index, std::string*) {
  return std::make_unique<Dc1394Source>(config, camera_index);
}

}  // namespace conetrack::drivers::internal
