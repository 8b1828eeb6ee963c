// Synthetic source: frames rendered by a callback (the tracker's synthetic
// renderer for a calibrated virtual rig), paced at frame_rate_hz like a
// triggered rig: frame k of every camera is rendered for time k / rate and
// carries trigger_sequence k, camera_frame_id k and camera_timestamp_ns
// k * period (a perfect shared clock). Rendering happens on the source's own
// thread, directly into the pooled buffer (no copy).
#include <chrono>
#include <thread>

#include "drivers/sources_internal.h"

namespace conetrack::drivers::internal {
namespace {

class SyntheticSource : public ThreadedSource {
 public:
  SyntheticSource(const CameraConfig& config, int index, const SourceOptions& options)
      : ThreadedSource(config, index), render_(options.render) {
    width_ = options.synthetic_width > 0 ? options.synthetic_width : (config.roi.width > 0 ? config.roi.width : 640);
    height_ =
        options.synthetic_height > 0 ? options.synthetic_height : (config.roi.height > 0 ? config.roi.height : 480);
  }
  ~SyntheticSource() override { Stop(); }

  bool Open(std::string* error) override {
    if (!render_) {
      if (error) *error = "camera '" + config_.name + "': synthetic source without a render function";
      return false;
    }
    pool_ = FramePool::Create(config_.ring_capacity + config_.downstream_buffers, static_cast<size_t>(width_) * height_);
    counters_.SetState(ConnectionState::kOpen);
    return true;
  }
  CameraInfo info() const override {
    CameraInfo i;
    i.vendor = "conetrack";
    i.model = "synthetic";
    i.sensor_width = width_;
    i.sensor_height = height_;
    return i;
  }

 private:
  bool IsOpen() const override { return pool_ != nullptr; }

  void ReceiveLoop() override {
    const int64_t period = static_cast<int64_t>(1e9 / config_.frame_rate_hz);
    int64_t next = HostNowNs();
    while (!stop_) {
      PaceIndexedSource(config_.paced, period, &next, *ring_, stop_);
      if (stop_) break;
      FrameRef frame = AcquireWritable(pool_.get(), ring_.get());
      if (!frame) {
        counters_.dropped_no_buffer++;
        ++index_;
        continue;
      }
      cv::Mat out(height_, width_, CV_8UC1, frame.mutable_data());
      render_(camera_index_, index_, out);
      if (out.data != frame.mutable_data() || out.rows != height_ || out.cols != width_) {
        // The renderer reallocated: a bug in the callback, but do not crash.
        cv::Mat dst(height_, width_, CV_8UC1, frame.mutable_data());
        if (out.type() == CV_8UC1 && out.size() == dst.size()) out.copyTo(dst);
      }
      FillIndexedFrameInfo(frame.mutable_info(), camera_index_, index_, period, width_, height_);
      ++index_;
      PublishFrame(std::move(frame), ring_.get(), &counters_);
    }
  }

  RenderFn render_;
  int width_ = 0, height_ = 0;
  std::shared_ptr<FramePool> pool_;
  int64_t index_ = 0;
};

}  // namespace

std::unique_ptr<CameraSource> CreateSyntheticSource(const CameraConfig& config, int camera_index,
                                                    const SourceOptions& options) {
  return std::make_unique<SyntheticSource>(config, camera_index, options);
}

}  // namespace conetrack::drivers::internal
