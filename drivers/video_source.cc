// Video file / image sequence source (OpenCV VideoCapture), e.g. one camera
// of a recorded multi-view session such as ../shared/data/utrecht/camN/video.avi.
// Frames are converted to grey into pooled buffers by the source's thread and
// paced at frame_rate_hz (or delivered as fast as the ring drains when
// paced = false; then the thread waits for room instead of dropping, since a
// file, unlike a camera, can wait). camera_frame_id = frame index,
// camera_timestamp_ns = index / frame_rate_hz, trigger_sequence = index (all
// cameras of a recording are frame-aligned).
#include <chrono>
#include <thread>

#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "drivers/sources_internal.h"

namespace conetrack::drivers::internal {
namespace {

class VideoSource : public ThreadedSource {
 public:
  VideoSource(const CameraConfig& config, int index) : ThreadedSource(config, index) {}
  ~VideoSource() override { Stop(); }

  bool Open(std::string* error) override {
    const std::string who = "camera '" + config_.name + "' (video '" + config_.id + "')";
    if (!capture_.open(config_.id)) {
      if (error) *error = who + ": id: cannot open the video file or image sequence (check the path and the codec)";
      return false;
    }
    cv::Mat first;
    if (!capture_.read(first) || first.empty()) {
      if (error) *error = who + ": id: the video has no readable frame";
      return false;
    }
    const int x = config_.roi.x, y = config_.roi.y;
    width_ = config_.roi.width > 0 ? config_.roi.width : first.cols - x;
    height_ = config_.roi.height > 0 ? config_.roi.height : first.rows - y;
    if (x + width_ > first.cols || y + height_ > first.rows || width_ <= 0 || height_ <= 0) {
      if (error)
        *error = who + ": roi does not fit the " + std::to_string(first.cols) + "x" + std::to_string(first.rows) +
                 " video";
      return false;
    }
    capture_.set(cv::CAP_PROP_POS_FRAMES, 0);
    info_.vendor = "OpenCV";
    info_.model = "VideoCapture";
    info_.device_id = config_.id;
    info_.sensor_width = first.cols;
    info_.sensor_height = first.rows;
    pool_ = FramePool::Create(config_.ring_capacity + config_.downstream_buffers, static_cast<size_t>(width_) * height_);
    counters_.SetState(ConnectionState::kOpen);
    return true;
  }

  CameraInfo info() const override { return info_; }
  bool finished() const { return finished_; }

 private:
  bool IsOpen() const override { return pool_ != nullptr; }

  void ReceiveLoop() override {
    const int64_t period = static_cast<int64_t>(1e9 / config_.frame_rate_hz);
    int64_t next = HostNowNs();
    cv::Mat image, grey;
    while (!stop_) {
      if (!capture_.read(image) || image.empty()) {
        if (config_.loop) {
          capture_.set(cv::CAP_PROP_POS_FRAMES, 0);
          continue;
        }
        finished_ = true;
        counters_.SetState(ConnectionState::kClosed);
        break;
      }
      PaceIndexedSource(config_.paced, period, &next, *ring_, stop_);
      FrameRef frame = AcquireWritable(pool_.get(), ring_.get());
      if (!frame) {
        counters_.dropped_no_buffer++;
        ++index_;
        continue;
      }
      cv::Mat roi = image(cv::Rect(config_.roi.x, config_.roi.y, width_, height_));
      cv::Mat out(height_, width_, CV_8UC1, frame.mutable_data());
      DecodedToGrey(roi, out);
      FillIndexedFrameInfo(frame.mutable_info(), camera_index_, index_, period, width_, height_);
      ++index_;
      PublishFrame(std::move(frame), ring_.get(), &counters_);
    }
  }

  cv::VideoCapture capture_;
  CameraInfo info_;
  int width_ = 0, height_ = 0;
  std::shared_ptr<FramePool> pool_;
  std::atomic<bool> finished_{false};
  int64_t index_ = 0;
};

}  // namespace

std::unique_ptr<CameraSource> CreateVideoSource(const CameraConfig& config, int camera_index) {
  return std::make_unique<VideoSource>(config, camera_index);
}

}  // namespace conetrack::drivers::internal
