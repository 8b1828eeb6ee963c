#include "drivers/fake_rig.h"
#include "drivers/frame.h"
#include "drivers/trigger.h"

#include <arv.h>
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <mutex>

namespace conetrack::drivers {

namespace {

constexpr int kBlock = 8;          // block size in pixels
constexpr int kCounterBits = 32;
constexpr int kIndexBits = 8;
constexpr int kOrigin = 8;         // top-left corner of the first block

bool ReadBlock(const uint8_t* data, int stride, int bx, int by, int* bit) {
  // Majority over the 4x4 centre of the block; reject ambiguous blocks.
  int sum = 0;
  for (int y = 2; y < 6; ++y)
    for (int x = 2; x < 6; ++x) sum += data[(by + y) * stride + bx + x];
  const int mean = sum / 16;
  if (mean > 200) {
    *bit = 1;
    return true;
  }
  if (mean < 55) {
    *bit = 0;
    return true;
  }
  return false;
}

}  // namespace

void DrawFramePattern(uint32_t counter, int camera_index, uint8_t* data, int width, int height,
                      int stride) {
  const int bits = kCounterBits + kIndexBits;
  if (width < kOrigin + bits * kBlock || height < kOrigin + 2 * kBlock) return;
  auto fill = [&](int bx, int by, int bit) {
    for (int y = 0; y < kBlock; ++y) std::memset(data + (by + y) * stride + bx, bit ? 255 : 0, kBlock);
  };
  uint64_t value = (static_cast<uint64_t>(camera_index & 0xff) << 32) | counter;
  for (int i = 0; i < bits; ++i) fill(kOrigin + i * kBlock, kOrigin, (value >> i) & 1);
  // Second row: the bitwise complement, so that a stale or partly received
  // top row is detected instead of being decoded as a wrong number.
  for (int i = 0; i < bits; ++i) fill(kOrigin + i * kBlock, kOrigin + kBlock, !((value >> i) & 1));
}

bool DecodeFramePattern(const uint8_t* data, int width, int height, int stride, uint32_t* counter,
                        int* camera_index) {
  const int bits = kCounterBits + kIndexBits;
  if (width < kOrigin + bits * kBlock || height < kOrigin + 2 * kBlock) return false;
  uint64_t value = 0;
  for (int i = 0; i < bits; ++i) {
    int b = 0, c = 0;
    if (!ReadBlock(data, stride, kOrigin + i * kBlock, kOrigin, &b)) return false;
    if (!ReadBlock(data, stride, kOrigin + i * kBlock, kOrigin + kBlock, &c)) return false;
    if (b == c) return false;
    value |= static_cast<uint64_t>(b) << i;
  }
  *counter = static_cast<uint32_t>(value & 0xffffffffu);
  if (camera_index) *camera_index = static_cast<int>(value >> 32);
  return true;
}

// ------------------------------------------------------------ loopback addresses

static int RunIp(const std::vector<std::string>& args, std::string* output) {
  int pipefd[2];
  if (pipe(pipefd) != 0) return -1;
  pid_t pid = fork();
  if (pid < 0) return -1;
  if (pid == 0) {
    dup2(pipefd[1], 1);
    dup2(pipefd[1], 2);
    close(pipefd[0]);
    std::vector<char*> argv;
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    execvp(argv[0], argv.data());
    _exit(127);
  }
  close(pipefd[1]);
  char buf[512];
  ssize_t n;
  while ((n = read(pipefd[0], buf, sizeof buf)) > 0) output->append(buf, n);
  close(pipefd[0]);
  int status = 0;
  waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

static bool AddressPresent(const std::string& address) {
  std::string out;
  if (RunIp({"ip", "-4", "-o", "addr", "show", "dev", "lo"}, &out) != 0) return false;
  return out.find(" " + address + "/") != std::string::npos;
}

bool AddLoopbackAddress(const std::string& address, bool* added, std::string* error) {
  *added = false;
  if (AddressPresent(address)) return true;
  std::string out;
  int rc = RunIp({"ip", "addr", "add", address + "/32", "dev", "lo"}, &out);
  if (rc != 0) {
    if (error)
      *error = "cannot add loopback address " + address + " (`ip addr add " + address +
               "/32 dev lo` exited " + std::to_string(rc) + ": " + out +
               "); run as root (CAP_NET_ADMIN) or add the address beforehand";
    return false;
  }
  *added = true;
  return true;
}

bool RemoveLoopbackAddress(const std::string& address, std::string* error) {
  std::string out;
  int rc = RunIp({"ip", "addr", "del", address + "/32", "dev", "lo"}, &out);
  if (rc != 0) {
    if (error) *error = "cannot remove loopback address " + address + ": " + out;
    return false;
  }
  return true;
}

// ------------------------------------------------------------ FakeGigeRig

struct FakeGigeRig::Impl {
  int index = 0;
  std::string address, serial;
  RenderFn render;
  int width = 0, height = 0;
  bool realtime = false;
  double trigger_poll_hz = 100.0;
  int nice = 0;
  ArvGvFakeCamera* camera = nullptr;
  std::atomic<uint64_t> frames{0};
  // Build times (host clock) for min_build_interval_ns; written by the fake camera's thread only.
  std::atomic<int64_t> last_build_ns{0};
  std::atomic<int64_t> min_build_interval_ns{0};
  double lost_ratio = 0;
  cv::Mat render_buffer;
  // camera is created / destroyed under this lock, so that the waker thread
  // never reads a camera being destroyed.
  std::mutex mutex;
  int64_t trigger_pending_since_ns = 0;  // waker thread only
  std::atomic<uint64_t> wakeups{0};

  static void Fill(ArvBuffer* buffer, void* user, guint32 exposure_us, guint32 gain,
                   ArvPixelFormat pixel_format) {
    auto* self = static_cast<Impl*>(user);
    // The fake camera's thread (GVCP, trigger polling and GVSP sending) is
    // Aravis's; optionally raise it to real-time the first time it runs our
    // code (see FakeRigOptions::realtime_priority for why this is off).
    thread_local bool raised = false;
    if (!raised) {
      if (self->realtime)
        RaiseThreadPriority(15, nullptr);
      else if (self->nice != 0)
        setpriority(PRIO_PROCESS, static_cast<id_t>(syscall(SYS_gettid)), self->nice);  // failure: stays at 0
      raised = true;
    }
    const uint64_t counter = self->frames.fetch_add(1);
    const int64_t now = HostNowNs();
    const int64_t prev = self->last_build_ns.exchange(now);
    if (prev > 0) {
      const int64_t gap = now - prev, min = self->min_build_interval_ns.load();
      if (min == 0 || gap < min) self->min_build_interval_ns.store(gap);
    }
    // The buffer was allocated by the fake camera for its payload (width x
    // height Mono8); arv_buffer_get_data's size is the received size, which
    // is not set yet at this point, so it is not checked against.
    size_t size = 0;
    auto* data = static_cast<uint8_t*>(const_cast<void*>(arv_buffer_get_data(buffer, &size)));
    const int w = arv_buffer_get_image_width(buffer);
    const int h = arv_buffer_get_image_height(buffer);
    if (!data || w <= 0 || h <= 0 || pixel_format != ARV_PIXEL_FORMAT_MONO_8) return;
    if (self->render) {
      if (self->render_buffer.rows != h || self->render_buffer.cols != w)
        self->render_buffer.create(h, w, CV_8UC1);
      self->render(self->index, static_cast<int64_t>(counter), self->render_buffer);
      for (int y = 0; y < h; ++y) std::memcpy(data + y * w, self->render_buffer.ptr(y), w);
    } else {
      // Mid-grey background with a vertical bar that moves with the counter.
      std::memset(data, 128, static_cast<size_t>(w) * h);
      const int bar = static_cast<int>((counter * 7) % (w > 16 ? w - 16 : 1));
      for (int y = 40; y < h; ++y) std::memset(data + y * w + bar, 220, 16);
    }
    DrawFramePattern(static_cast<uint32_t>(counter), self->index, data, w, h, w);
  }

  bool StartCamera(std::string* error) {
    std::lock_guard<std::mutex> lock(mutex);
    camera = arv_gv_fake_camera_new_full(address.c_str(), serial.c_str(), nullptr);
    if (!camera || !arv_gv_fake_camera_is_running(camera)) {
      if (camera) g_object_unref(camera);
      camera = nullptr;
      if (error)
        *error = "fake camera " + serial + ": cannot listen on " + address +
                 ":3956 (address missing from lo, or port in use by another fake rig?)";
      return false;
    }
    ArvFakeCamera* fake = arv_gv_fake_camera_get_fake_camera(camera);
    arv_fake_camera_write_register(fake, ARV_FAKE_CAMERA_REGISTER_WIDTH, width);
    arv_fake_camera_write_register(fake, ARV_FAKE_CAMERA_REGISTER_HEIGHT, height);
    arv_fake_camera_set_fill_pattern(fake, &Impl::Fill, this);
    // In trigger mode the fake camera looks for a software trigger once per
    // 1/trigger_frequency (FakeRigOptions::trigger_poll_hz explains the choice).
    arv_fake_camera_set_trigger_frequency(fake, trigger_poll_hz);
    g_object_set(camera, "gvsp-lost-ratio", lost_ratio, nullptr);
    return true;
  }
  void StopCamera() {
    std::lock_guard<std::mutex> lock(mutex);
    if (camera) g_object_unref(camera);  // joins the fake camera's thread
    camera = nullptr;
  }
};

FakeGigeRig::FakeGigeRig(FakeRigOptions options) : options_(std::move(options)) {
  for (int i = 0; i < options_.num_cameras; ++i) {
    auto impl = std::make_unique<Impl>();
    impl->index = i;
    impl->address = "127.0.0." + std::to_string(options_.first_host + i);
    impl->serial = options_.serial_prefix + std::to_string(i);
    impl->render = options_.render;
    impl->width = options_.width;
    impl->height = options_.height;
    impl->realtime = options_.realtime_priority;
    impl->trigger_poll_hz = options_.trigger_poll_hz;
    impl->nice = options_.nice;
    cameras_.push_back(std::move(impl));
  }
}

FakeGigeRig::~FakeGigeRig() {
  waker_stop_ = true;
  if (waker_.joinable()) waker_.join();
  StopAll();
  for (const auto& a : added_addresses_) RemoveLoopbackAddress(a, nullptr);
}

bool FakeGigeRig::Start(std::string* error) {
  if (options_.num_cameras < 1 || options_.first_host < 1 ||
      options_.first_host + options_.num_cameras > 255) {
    if (error) *error = "fake rig: --cameras must be 1..253 (addresses 127.0.0.2 ... 127.0.0.254)";
    return false;
  }
  for (auto& c : cameras_) {
    bool added = false;
    if (!AddLoopbackAddress(c->address, &added, error)) return false;
    if (added) added_addresses_.push_back(c->address);
  }
  for (auto& c : cameras_) {
    if (!c->StartCamera(error)) {
      StopAll();
      return false;
    }
  }
  if (options_.wake_stalled_triggers && !waker_.joinable()) {
    waker_stop_ = false;
    waker_ = std::thread(&FakeGigeRig::WakeLoop, this);
  }
  return true;
}

void FakeGigeRig::WakeLoop() {
  const int fd = socket(AF_INET, SOCK_DGRAM | SOCK_NONBLOCK, 0);
  if (fd < 0) return;
  const int64_t limit_ns = static_cast<int64_t>(1.5e9 / options_.trigger_poll_hz);
  uint16_t request_id = 1;
  char sink[64];
  while (!waker_stop_) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
    while (recv(fd, sink, sizeof sink, 0) > 0) {  // drop the cameras' acknowledgements
    }
    const int64_t now = HostNowNs();
    for (auto& c : cameras_) {
      std::lock_guard<std::mutex> lock(c->mutex);
      if (!c->camera) continue;
      guint32 pending = 0;
      arv_fake_camera_read_register(arv_gv_fake_camera_get_fake_camera(c->camera),
                                    ARV_FAKE_CAMERA_REGISTER_TRIGGER_SOFTWARE, &pending);
      if (pending != 1) {
        c->trigger_pending_since_ns = 0;
        continue;
      }
      if (c->trigger_pending_since_ns == 0) {
        c->trigger_pending_since_ns = now;
        continue;
      }
      if (now - c->trigger_pending_since_ns < limit_ns) continue;
      // GVCP READREG_CMD of register 0 (version): key 0x42, flags, command
      // 0x0080, length 4, request id, then the address, big endian.
      request_id = static_cast<uint16_t>(request_id == 0xffff ? 1 : request_id + 1);
      const uint8_t packet[12] = {0x42, 0x00, 0x00, 0x80, 0x00, 0x04, static_cast<uint8_t>(request_id >> 8),
                                  static_cast<uint8_t>(request_id & 0xff), 0, 0, 0, 0};
      sockaddr_in to{};
      to.sin_family = AF_INET;
      to.sin_port = htons(3956);
      inet_pton(AF_INET, c->address.c_str(), &to.sin_addr);
      sendto(fd, packet, sizeof packet, 0, reinterpret_cast<const sockaddr*>(&to), sizeof to);
      c->wakeups++;
      c->trigger_pending_since_ns = now;
    }
  }
  close(fd);
}

void FakeGigeRig::StopAll() {
  for (auto& c : cameras_) c->StopCamera();
}

void FakeGigeRig::Kill(int i) { cameras_.at(i)->StopCamera(); }

bool FakeGigeRig::Revive(int i, std::string* error) {
  if (cameras_.at(i)->camera) return true;
  return cameras_[i]->StartCamera(error);
}

bool FakeGigeRig::alive(int i) const { return cameras_.at(i)->camera != nullptr; }

void FakeGigeRig::SetLostPacketRatio(int i, double ratio) {
  cameras_.at(i)->lost_ratio = ratio;
  if (cameras_[i]->camera) g_object_set(cameras_[i]->camera, "gvsp-lost-ratio", ratio, nullptr);
}

std::string FakeGigeRig::address(int i) const { return cameras_.at(i)->address; }
std::string FakeGigeRig::serial(int i) const { return cameras_.at(i)->serial; }

FakeCameraStats FakeGigeRig::stats(int i) const {
  FakeCameraStats s;
  s.frames_generated = cameras_.at(i)->frames.load();
  s.min_build_interval_ns = cameras_.at(i)->min_build_interval_ns.load();
  s.trigger_wakeups = cameras_.at(i)->wakeups.load();
  return s;
}

void FakeGigeRig::ResetTimingStats() {
  for (auto& c : cameras_) {
    c->last_build_ns.store(0);
    c->min_build_interval_ns.store(0);
  }
}

bool FakeGigeRig::ReadRegister(int i, uint32_t address, uint32_t* value) const {
  std::lock_guard<std::mutex> lock(cameras_.at(i)->mutex);
  ArvGvFakeCamera* camera = cameras_.at(i)->camera;
  if (!camera) return false;
  guint32 v = 0;
  if (!arv_fake_camera_read_register(arv_gv_fake_camera_get_fake_camera(camera), address, &v)) return false;
  *value = v;
  return true;
}

std::vector<CameraConfig> FakeGigeRig::CameraConfigs(double frame_rate_hz, TriggerMode mode) const {
  std::vector<CameraConfig> out;
  for (int i = 0; i < options_.num_cameras; ++i) {
    CameraConfig c;
    c.name = "cam" + std::to_string(i);
    c.driver = DriverKind::kAravis;
    c.id = address(i);
    c.pixel_format = PixelFormat::kMono8;
    c.roi.width = options_.width;
    c.roi.height = options_.height;
    c.frame_rate_hz = frame_rate_hz;
    c.trigger_mode = mode;
    c.trigger_source = "Software";
    out.push_back(c);
  }
  return out;
}

}  // namespace conetrack::drivers
