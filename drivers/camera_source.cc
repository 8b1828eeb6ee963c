#include "drivers/camera_source.h"

#include <algorithm>
#include <chrono>
#include <climits>
#include <cmath>
#include <cstdlib>
#include <set>
#include <thread>

#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include "drivers/sources_internal.h"

namespace conetrack::drivers {

const char* DriverKindName(DriverKind kind) {
  switch (kind) {
    case DriverKind::kAravis: return "aravis";
    case DriverKind::kDc1394: return "dc1394";
    case DriverKind::kVideo: return "video";
    case DriverKind::kSynthetic: return "synthetic";
  }
  return "?";
}

bool ParseDriverKind(const std::string& name, DriverKind* kind) {
  for (DriverKind k : {DriverKind::kAravis, DriverKind::kDc1394, DriverKind::kVideo, DriverKind::kSynthetic})
    if (name == DriverKindName(k)) {
      *kind = k;
      return true;
    }
  return false;
}

const char* TriggerModeName(TriggerMode mode) {
  switch (mode) {
    case TriggerMode::kFreeRun: return "free-run";
    case TriggerMode::kSoftware: return "software";
    case TriggerMode::kHardware: return "hardware";
  }
  return "?";
}

bool ParseTriggerMode(const std::string& name, TriggerMode* mode) {
  for (TriggerMode m : {TriggerMode::kFreeRun, TriggerMode::kSoftware, TriggerMode::kHardware})
    if (name == TriggerModeName(m)) {
      *mode = m;
      return true;
    }
  return false;
}

const char* ConnectionStateName(ConnectionState state) {
  switch (state) {
    case ConnectionState::kClosed: return "closed";
    case ConnectionState::kOpen: return "open";
    case ConnectionState::kStreaming: return "streaming";
    case ConnectionState::kLost: return "lost";
    case ConnectionState::kReconnecting: return "reconnecting";
  }
  return "?";
}

bool CameraConfig::IsValid(std::string* error) const {
  const std::string who = "camera '" + name + "' (" + DriverKindName(driver) + " id '" + id + "')";
  auto fail = [&](const std::string& m) {
    if (error) *error = who + ": " + m;
    return false;
  };
  if (name.empty()) return fail("name: must not be empty");
  if (!(frame_rate_hz > 0) || frame_rate_hz > 10000 || !std::isfinite(frame_rate_hz))
    return fail("frame_rate_hz " + std::to_string(frame_rate_hz) + " is impossible (must be in (0, 10000] Hz)");
  if (roi.x < 0 || roi.y < 0 || roi.width < 0 || roi.height < 0)
    return fail("roi: offsets and size must be >= 0");
  if (exposure_us >= 0 && exposure_us * 1e-6 > 1.0 / frame_rate_hz && trigger_mode == TriggerMode::kFreeRun)
    return fail("exposure_us " + std::to_string(exposure_us) + " is longer than the frame period at frame_rate_hz " +
                std::to_string(frame_rate_hz));
  if (packet_size_bytes != 0 && (packet_size_bytes < 576 || packet_size_bytes > 65500))
    return fail("packet_size " + std::to_string(packet_size_bytes) + " outside 576..65500 bytes");
  if (socket_buffer_bytes < 0) return fail("socket_buffer must be >= 0");
  if (ring_capacity < 1 || ring_capacity > 1024) return fail("ring_capacity must be 1..1024");
  if (stream_buffers < 2 || stream_buffers > 256) return fail("stream_buffers must be 2..256");
  if (downstream_buffers < 1 || downstream_buffers > 1024) return fail("downstream_buffers must be 1..1024");
  if (stall_timeout_ms < 0) return fail("stall_timeout_ms must be >= 0");
  if (!std::isfinite(software_trigger_hold_ms) || software_trigger_hold_ms > 10000)
    return fail("software_trigger_hold_ms " + std::to_string(software_trigger_hold_ms) +
                " must be < 0 (automatic), 0 (off) or up to 10000 ms");
  if (trigger_mode == TriggerMode::kHardware && trigger_source.empty())
    return fail("trigger_source: required for trigger 'hardware' (e.g. \"Line0\")");
  if ((driver == DriverKind::kAravis || driver == DriverKind::kVideo) && id.empty())
    return fail("id: required (device id, serial, name or IP for aravis; a file for video)");
  if (driver != DriverKind::kAravis && driver != DriverKind::kDc1394 && pixel_format != PixelFormat::kMono8)
    return fail(std::string("pixel_format '") + PixelFormatName(pixel_format) + "' is not supported by driver '" +
                DriverKindName(driver) + "' (it delivers Mono8)");
  return true;
}

double CameraConfig::effective_stall_timeout_ms() const {
  if (stall_timeout_ms > 0) return stall_timeout_ms;
  return std::max(500.0, 6.0 * 1000.0 / frame_rate_hz);
}

bool ParseCameraConfig(const nlohmann::json& j, const std::string& where, CameraConfig* config,
                       std::string* error) {
  auto fail = [&](const std::string& m) {
    if (error) *error = where + ": " + m;
    return false;
  };
  if (!j.is_object()) return fail("a camera entry must be an object");
  static const std::set<std::string> known = {
      "name", "driver", "id", "pixel_format", "roi", "exposure_us", "gain_db", "frame_rate_hz",
      "trigger", "trigger_source", "packet_size", "socket_buffer", "ring_capacity", "stream_buffers", "downstream_buffers",
      "stall_timeout_ms", "software_trigger_hold_ms", "auto_reconnect", "realtime_priority", "loop", "paced"};
  for (auto it = j.begin(); it != j.end(); ++it)
    if (!known.count(it.key())) return fail("unknown key '" + it.key() + "'");
  CameraConfig c;
  try {
    c.name = j.value("name", std::string());
    if (c.name.empty()) return fail("'name' is required");
    const std::string who = "camera '" + c.name + "': ";
    const std::string driver = j.value("driver", std::string("aravis"));
    if (!ParseDriverKind(driver, &c.driver))
      return fail(who + "driver '" + driver + "' is unknown (aravis, dc1394, video, synthetic)");
    c.id = j.value("id", std::string());
    const std::string pf = j.value("pixel_format", std::string("Mono8"));
    if (!ParsePixelFormat(pf, &c.pixel_format))
      return fail(who + "pixel_format '" + pf + "' is not supported (supported: Mono8, BayerRG8, BayerGR8, BayerGB8, BayerBG8)");
    if (j.contains("roi")) {
      const auto& r = j["roi"];
      if (!r.is_array() || r.size() != 4) return fail(who + "roi must be [x, y, width, height]");
      c.roi = {r[0].get<int>(), r[1].get<int>(), r[2].get<int>(), r[3].get<int>()};
    }
    c.exposure_us = j.value("exposure_us", c.exposure_us);
    c.gain_db = j.value("gain_db", c.gain_db);
    c.frame_rate_hz = j.value("frame_rate_hz", c.frame_rate_hz);
    const std::string trig = j.value("trigger", std::string("free-run"));
    if (!ParseTriggerMode(trig, &c.trigger_mode))
      return fail(who + "trigger '" + trig + "' is unknown (free-run, software, hardware)");
    c.trigger_source = j.value("trigger_source", c.trigger_source);
    c.packet_size_bytes = j.value("packet_size", c.packet_size_bytes);
    c.socket_buffer_bytes = j.value("socket_buffer", c.socket_buffer_bytes);
    c.ring_capacity = j.value("ring_capacity", c.ring_capacity);
    c.stream_buffers = j.value("stream_buffers", c.stream_buffers);
    c.downstream_buffers = j.value("downstream_buffers", c.downstream_buffers);
    c.stall_timeout_ms = j.value("stall_timeout_ms", c.stall_timeout_ms);
    c.software_trigger_hold_ms = j.value("software_trigger_hold_ms", c.software_trigger_hold_ms);
    c.auto_reconnect = j.value("auto_reconnect", c.auto_reconnect);
    c.realtime_priority = j.value("realtime_priority", c.realtime_priority);
    c.loop = j.value("loop", c.loop);
    c.paced = j.value("paced", c.paced);
  } catch (const nlohmann::json::exception& e) {
    return fail(std::string("wrong type: ") + e.what());
  }
  std::string e;
  if (!c.IsValid(&e)) return fail(e);
  *config = c;
  return true;
}

void CameraSource::NotePopped(const FrameRef& frame) {
  if (frame) pop_latency_.Add(HostNowNs() - frame.info().host_timestamp_ns);
}

void CameraSource::NoteTriggerFired(int64_t sequence) {
  std::lock_guard<std::mutex> lock(fired_mutex_);
  const int cap = static_cast<int>(fired_.size());
  if (fired_count_ == cap) {  // nobody consumes (camera silent): forget the oldest
    fired_head_ = (fired_head_ + 1) % cap;
    --fired_count_;
  }
  fired_[(fired_head_ + fired_count_) % cap] = Fired{sequence, HostNowNs()};
  ++fired_count_;
}

void CameraSource::WithdrawTriggerFired(int64_t sequence) {
  {
    std::lock_guard<std::mutex> lock(fired_mutex_);
    const int cap = static_cast<int>(fired_.size());
    if (fired_count_ > 0 && fired_[(fired_head_ + fired_count_ - 1) % cap].sequence == sequence) --fired_count_;
  }
  fired_cv_.notify_all();
}

bool CameraSource::AwaitOutstandingFrame(int64_t timeout_ns) {
  std::unique_lock<std::mutex> lock(fired_mutex_);
  if (fired_count_ == 0) return true;
  fires_held_++;
  if (fired_cv_.wait_for(lock, std::chrono::nanoseconds(std::max<int64_t>(0, timeout_ns)),
                         [this] { return fired_count_ == 0; }))
    return true;
  fires_overlapped_++;
  return false;
}

void CameraSource::ResetTriggerAssociation() {
  {
    std::lock_guard<std::mutex> lock(fired_mutex_);
    fired_head_ = fired_count_ = 0;
    last_sequence_ = -1;
    last_camera_ns_ = last_fire_host_ns_ = 0;
  }
  fired_cv_.notify_all();
}

int64_t CameraSource::TriggerSequenceFor(int64_t host_ns, uint64_t skipped, int64_t camera_ns) {
  if (config_.trigger_mode == TriggerMode::kFreeRun) return -1;
  if (config_.trigger_mode == TriggerMode::kSoftware) {
    std::lock_guard<std::mutex> lock(fired_mutex_);
    const int cap = static_cast<int>(fired_.size());
    const int skip = static_cast<int>(std::min<uint64_t>(skipped, fired_count_ > 0 ? fired_count_ - 1 : 0));
    fired_head_ = (fired_head_ + skip) % cap;
    fired_count_ -= skip;
    const int64_t period = trigger_period_ns_.load();
    if (camera_ns != 0 && last_camera_ns_ != 0 && fired_count_ > 1) {
      // Camera-clock match (independent of the transport latency).
      const int64_t dt = camera_ns - last_camera_ns_;
      int best = 0;
      int64_t best_err = INT64_MAX;
      for (int i = 0; i < fired_count_; ++i) {
        const int64_t since = fired_[(fired_head_ + i) % cap].host_ns - last_fire_host_ns_;
        const int64_t err = std::llabs(since - dt);
        if (err < best_err) {
          best_err = err;
          best = i;
        } else if (since > dt) {
          break;  // fire times increase: past the best match
        }
      }
      fired_head_ = (fired_head_ + best) % cap;  // the fires before it made no frame
      fired_count_ -= best;
    } else if (camera_ns == 0) {
      // No camera clock: by arrival time (a frame must arrive within one
      // period of its fire). With a camera clock, the first frame after a
      // reset takes the oldest fire and becomes the reference.
      while (fired_count_ > 1 && period > 0 && host_ns - fired_[fired_head_].host_ns > period &&
             fired_[(fired_head_ + 1) % cap].host_ns <= host_ns) {
        fired_head_ = (fired_head_ + 1) % cap;  // that trigger made no frame
        --fired_count_;
      }
    }
    if (fired_count_ > 0) {
      const int64_t s = fired_[fired_head_].sequence;
      last_fire_host_ns_ = fired_[fired_head_].host_ns;
      last_camera_ns_ = camera_ns;
      fired_head_ = (fired_head_ + 1) % cap;
      --fired_count_;
      last_sequence_ = s;
      if (fired_count_ == 0) fired_cv_.notify_all();  // the hand-shake may send the next fire
      return s;
    }
    // A frame without a recorded fire: fall through to the time association.
  }
  auto log = std::atomic_load(&trigger_log_);
  if (!log) return -1;
  const int64_t period = trigger_period_ns_.load();
  const int64_t by_time = log->SequenceForArrival(host_ns, period > 0 ? 2 * period : 1'000'000'000);
  std::lock_guard<std::mutex> lock(fired_mutex_);
  if (last_sequence_ >= 0) {
    const int64_t next = last_sequence_ + 1 + static_cast<int64_t>(skipped);
    // Continuity holds unless the log says that pulse has not happened yet.
    if (next <= log->Last().sequence) {
      last_sequence_ = next;
      return next;
    }
  }
  last_sequence_ = by_time;
  return by_time;
}

std::unique_ptr<CameraSource> CreateCameraSource(const CameraConfig& config, int camera_index,
                                                 const SourceOptions& options, std::string* error) {
  if (!config.IsValid(error)) return nullptr;
  switch (config.driver) {
    case DriverKind::kAravis: return internal::CreateAravisSource(config, camera_index);
    case DriverKind::kVideo: return internal::CreateVideoSource(config, camera_index);
    case DriverKind::kSynthetic:
      if (!options.render) {
        if (error)
          *error = "camera '" + config.name + "': driver 'synthetic' needs a renderer (SourceOptions::render)";
        return nullptr;
      }
      return internal::CreateSyntheticSource(config, camera_index, options);
    case DriverKind::kDc1394: return internal::CreateDc1394Source(config, camera_index, error);
  }
  return nullptr;
}

namespace internal {

int BayerToGreyCode(PixelFormat f) {
  switch (f) {
    case PixelFormat::kBayerRG8: return cv::COLOR_BayerBG2GRAY;
    case PixelFormat::kBayerGR8: return cv::COLOR_BayerGB2GRAY;
    case PixelFormat::kBayerGB8: return cv::COLOR_BayerGR2GRAY;
    case PixelFormat::kBayerBG8: return cv::COLOR_BayerRG2GRAY;
    default: return -1;
  }
}

void FpsMeter::Add(int64_t host_ns) {
  std::lock_guard<std::mutex> lock(mutex_);
  times_[next_] = host_ns;
  next_ = (next_ + 1) % kN;
  size_ = std::min(size_ + 1, kN);
}

double FpsMeter::Fps(int64_t now_ns) const {
  std::lock_guard<std::mutex> lock(mutex_);
  int n = 0;
  int64_t oldest = now_ns;
  for (int i = 0; i < size_; ++i) {
    const int64_t t = times_[(next_ - 1 - i + kN) % kN];
    if (now_ns - t > 1'000'000'000) break;
    oldest = t;
    ++n;
  }
  if (n < 2) return 0;
  const int64_t newest = times_[(next_ - 1 + kN) % kN];
  return (n - 1) * 1e9 / std::max<int64_t>(1, newest - oldest);
}

uint64_t FrameIdGapCounter::Add(uint64_t id) {
  uint64_t gap = 0;
  if (have_last_) {
    if (id > last_) {
      gap = id - last_ - 1;
    } else if (id < last_ && last_ <= 0xffff && last_ - id > 0x8000) {
      // 16-bit GVSP block ids run 1..65535 and skip 0 when they wrap.
      gap = (0xffff - last_) + (id >= 1 ? id - 1 : 0);
    } else if (id < last_ && last_ - id <= 0x8000) {
      // Out of order (Aravis delivers a frame that waited for missing
      // packets after a newer one) or repeated: not a gap, and the newest id
      // stays the reference. The earlier frame was counted missing when the
      // newer one arrived (documented over-count of one).
      return 0;
    }
  }
  if (gap > 100000) gap = 0;  // the camera's counter was reset, not a loss
  have_last_ = true;
  last_ = id;
  return gap;
}

void SourceCounters::Fill(const CameraSource& source, CameraStatistics* s) const {
  s->camera_index = source.camera_index();
  s->name = source.config().name;
  s->state = GetState();
  s->frames_received = received;
  s->frames_incomplete = incomplete;
  s->frames_missing = missing;
  s->frames_dropped_no_buffer = dropped_no_buffer;
  s->disconnects = disconnects;
  s->reconnects = reconnects;
  s->fps = fps.Fps(HostNowNs());
  auto& ring = const_cast<CameraSource&>(source).ring();
  s->frames_dropped_ring = ring.dropped_oldest();
  s->queue_fill = ring.size();
  s->queue_capacity = ring.capacity();
  s->last_frame_host_ns = last_frame_host_ns;
  s->arrival_to_pop = source.pop_latency();
  s->trigger_fires_held = source.trigger_fires_held();
  s->trigger_fires_overlapped = source.trigger_fires_overlapped();
  std::lock_guard<std::mutex> lock(error_mutex);
  s->last_error = last_error;
}

bool ThreadedSource::Start(std::string* error) {
  if (!IsOpen()) {
    if (error) *error = "camera '" + config_.name + "': Start() before Open()";
    return false;
  }
  if (thread_.joinable()) return true;  // already streaming
  if (!BeginStreaming(error)) return false;
  stop_ = false;
  ring_->Reopen();
  counters_.SetState(ConnectionState::kStreaming);
  thread_ = std::thread([this] { ReceiveLoop(); });
  return true;
}

void ThreadedSource::Stop() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
  EndStreaming();
  if (IsOpen()) counters_.SetState(ConnectionState::kOpen);
}

CameraStatistics ThreadedSource::statistics() const {
  CameraStatistics s;
  counters_.Fill(*this, &s);
  return s;
}

void PublishFrame(FrameRef frame, FrameRing* ring, SourceCounters* counters) {
  const FrameInfo& info = frame.info();
  counters->received++;
  if (info.status != FrameStatus::kComplete) counters->incomplete++;
  counters->last_frame_host_ns = info.host_timestamp_ns;
  counters->fps.Add(info.host_timestamp_ns);
  ring->Push(std::move(frame));
}

void PaceIndexedSource(bool paced, int64_t period_ns, int64_t* next_ns, const FrameRing& ring,
                       const std::atomic<bool>& stop) {
  if (paced) {
    const int64_t now = HostNowNs();
    if (*next_ns > now) std::this_thread::sleep_for(std::chrono::nanoseconds(*next_ns - now));
    *next_ns += period_ns;
  } else {
    while (!stop && ring.size() >= ring.capacity()) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
}

void FillIndexedFrameInfo(FrameInfo* info, int camera_index, int64_t index, int64_t period_ns, int width,
                          int height) {
  info->camera_index = camera_index;
  info->camera_frame_id = index;
  info->camera_timestamp_ns = index * period_ns;
  info->host_timestamp_ns = HostNowNs();
  info->trigger_sequence = index;
  info->width = width;
  info->height = height;
  info->stride = width;
  info->status = FrameStatus::kComplete;
}

FrameRef AcquireWritable(FramePool* pool, FrameRing* ring) {
  FrameRef f = pool->TryAcquire();
  if (f) return f;
  // Drop the oldest waiting frame; its buffer is ours again unless the
  // consumer also holds it (then it only goes back to the pool later).
  FrameRef old = ring->StealOldest();
  if (old && old.use_count() == 1) {
    old.Reset();
    return pool->TryAcquire();
  }
  return FrameRef();
}

}  // namespace internal

void DecodedToGrey(const cv::Mat& in, cv::Mat& out) {
  if (in.channels() == 3)
    cv::cvtColor(in, out, cv::COLOR_BGR2GRAY);
  else if (in.channels() == 4)
    cv::cvtColor(in, out, cv::COLOR_BGRA2GRAY);
  else
    in.copyTo(out);
}

}  // namespace conetrack::drivers
