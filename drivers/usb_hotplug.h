// USB hot-plug monitor for USB3 Vision cameras (libusb).
//
// Purpose: notice when a USB3 Vision camera is unplugged or plugged back, so
// that the Aravis source re-opens it without restarting the program. libusb's
// hotplug callback filters on the device class 0xEF (miscellaneous, used by
// U3V devices with an interface association); the callback then checks for an
// interface of class 0xEF subclass 0x05 (USB3 Vision) before reporting it.
// The callback only records the event; OnEvent handlers run on the monitor's
// own thread (libusb_handle_events_timeout_completed loop).
//
// Limits: needs libusb built with hotplug support (Linux: udev or netlink);
// this machine has no USB3 Vision camera, so arrival/departure were not
// exercised; the monitor's start/stop and the capability check are tested.
//
// Wiring: Acquisition starts a UsbHotplugMonitor (AcquisitionOptions::
// usb_hotplug) and, on every arrival, asks each camera source to re-scan
// (CameraSource::RequestRescan): an Aravis source that has lost its camera
// then calls arv_update_device_list and re-opens it at once instead of at its
// next periodic retry (which stays as the fallback, with the silent-camera
// watchdog). Events come through the HotplugEventSource interface, so that a
// test can inject them (FakeHotplugEventSource).
//
// Thread-safety: Start/Stop from one thread; events() from any thread.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace conetrack::drivers {

struct UsbHotplugEvent {
  bool arrived = true;  // false: left
  uint16_t vendor_id = 0, product_id = 0;
  uint8_t bus = 0, address = 0;
  int64_t host_ns = 0;
};

// Where hot-plug events come from. The handler runs on the source's own
// thread (never inside libusb's callback) and must not block for long.
class HotplugEventSource {
 public:
  using Handler = std::function<void(const UsbHotplugEvent&)>;
  virtual ~HotplugEventSource() = default;
  virtual const char* kind() const = 0;  // "libusb", "fake"
  // False with a message when events cannot be delivered here.
  virtual bool Start(Handler handler, std::string* error) = 0;
  virtual void Stop() = 0;
};

// Test double: Inject() delivers an event to the handler on the calling thread.
class FakeHotplugEventSource : public HotplugEventSource {
 public:
  const char* kind() const override { return "fake"; }
  bool Start(Handler handler, std::string*) override {
    std::lock_guard<std::mutex> lock(mutex_);
    handler_ = std::move(handler);
    return true;
  }
  void Stop() override {
    std::lock_guard<std::mutex> lock(mutex_);
    handler_ = nullptr;
  }
  // False when not started.
  bool Inject(const UsbHotplugEvent& e) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!handler_) return false;
    handler_(e);
    return true;
  }

 private:
  std::mutex mutex_;
  Handler handler_;
};

class UsbHotplugMonitor : public HotplugEventSource {
 public:
  UsbHotplugMonitor();
  ~UsbHotplugMonitor() override;
  const char* kind() const override { return "libusb"; }
  // False with a message when libusb has no hotplug support here.
  bool Start(Handler handler, std::string* error) override;
  void Stop() override;
  bool running() const { return running_; }
  std::vector<UsbHotplugEvent> events() const;
  // True when libusb reports LIBUSB_CAP_HAS_HOTPLUG.
  static bool Supported();

 private:
  static int Callback(void* ctx, void* device, int event, void* user);
  void Run();
  void* context_ = nullptr;  // libusb_context*
  int handle_ = 0;           // libusb_hotplug_callback_handle
  Handler handler_;
  std::thread thread_;
  std::atomic<bool> stop_{false};
  std::atomic<bool> running_{false};
  mutable std::mutex mutex_;
  std::vector<UsbHotplugEvent> events_;
  std::vector<UsbHotplugEvent> pending_;
};

}  // namespace conetrack::drivers
