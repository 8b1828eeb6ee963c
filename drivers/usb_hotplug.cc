#include "drivers/usb_hotplug.h"

#include <libusb.h>

#include "drivers/frame.h"

namespace conetrack::drivers {

namespace {
bool IsUsb3Vision(libusb_device* dev) {
  libusb_config_descriptor* config = nullptr;
  if (libusb_get_active_config_descriptor(dev, &config) != 0 || !config) {
    // On departure the descriptor may be gone: trust the class filter.
    return true;
  }
  bool found = false;
  for (int i = 0; i < config->bNumInterfaces && !found; ++i)
    for (int a = 0; a < config->interface[i].num_altsetting; ++a) {
      const auto& d = config->interface[i].altsetting[a];
      if (d.bInterfaceClass == 0xEF && d.bInterfaceSubClass == 0x05) found = true;
    }
  libusb_free_config_descriptor(config);
  return found;
}
}  // namespace

UsbHotplugMonitor::UsbHotplugMonitor() = default;
UsbHotplugMonitor::~UsbHotplugMonitor() { Stop(); }

bool UsbHotplugMonitor::Supported() {
  return libusb_has_capability(LIBUSB_CAP_HAS_HOTPLUG) != 0;
}

int UsbHotplugMonitor::Callback(void*, void* device, int event, void* user) {
  auto* self = static_cast<UsbHotplugMonitor*>(user);
  auto* dev = static_cast<libusb_device*>(device);
  if (event == LIBUSB_HOTPLUG_EVENT_DEVICE_ARRIVED && !IsUsb3Vision(dev)) return 0;
  libusb_device_descriptor desc{};
  libusb_get_device_descriptor(dev, &desc);
  UsbHotplugEvent e;
  e.arrived = event == LIBUSB_HOTPLUG_EVENT_DEVICE_ARRIVED;
  e.vendor_id = desc.idVendor;
  e.product_id = desc.idProduct;
  e.bus = libusb_get_bus_number(dev);
  e.address = libusb_get_device_address(dev);
  e.host_ns = HostNowNs();
  std::lock_guard<std::mutex> lock(self->mutex_);
  self->pending_.push_back(e);  // handlers run after libusb returns, not in here
  return 0;
}

bool UsbHotplugMonitor::Start(Handler handler, std::string* error) {
  if (running_) return true;
  libusb_context* ctx = nullptr;
  if (libusb_init(&ctx) != 0) {
    if (error) *error = "USB hot-plug: libusb_init failed";
    return false;
  }
  if (!libusb_has_capability(LIBUSB_CAP_HAS_HOTPLUG)) {
    if (error) *error = "USB hot-plug: this libusb has no hotplug support; unplugged USB3 Vision cameras are found again only by the periodic reconnect";
    libusb_exit(ctx);
    return false;
  }
  libusb_hotplug_callback_handle h = 0;
  const int rc = libusb_hotplug_register_callback(
      ctx, static_cast<libusb_hotplug_event>(LIBUSB_HOTPLUG_EVENT_DEVICE_ARRIVED | LIBUSB_HOTPLUG_EVENT_DEVICE_LEFT),
      LIBUSB_HOTPLUG_NO_FLAGS, LIBUSB_HOTPLUG_MATCH_ANY, LIBUSB_HOTPLUG_MATCH_ANY, 0xEF,
      [](libusb_context* c, libusb_device* d, libusb_hotplug_event ev, void* u) {
        return UsbHotplugMonitor::Callback(c, d, static_cast<int>(ev), u);
      },
      this, &h);
  if (rc != LIBUSB_SUCCESS) {
    if (error) *error = std::string("USB hot-plug: cannot register the callback: ") + libusb_error_name(rc);
    libusb_exit(ctx);
    return false;
  }
  context_ = ctx;
  handle_ = h;
  handler_ = std::move(handler);
  stop_ = false;
  running_ = true;
  thread_ = std::thread(&UsbHotplugMonitor::Run, this);
  return true;
}

void UsbHotplugMonitor::Run() {
  auto* ctx = static_cast<libusb_context*>(context_);
  while (!stop_) {
    timeval tv{0, 100000};
    libusb_handle_events_timeout_completed(ctx, &tv, nullptr);
    std::vector<UsbHotplugEvent> batch;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      batch.swap(pending_);
      events_.insert(events_.end(), batch.begin(), batch.end());
    }
    if (handler_)
      for (const auto& e : batch) handler_(e);
  }
}

void UsbHotplugMonitor::Stop() {
  if (!running_) return;
  stop_ = true;
  auto* ctx = static_cast<libusb_context*>(context_);
  libusb_hotplug_deregister_callback(ctx, handle_);  // wakes the event loop
  if (thread_.joinable()) thread_.join();
  libusb_exit(ctx);
  context_ = nullptr;
  running_ = false;
}

std::vector<UsbHotplugEvent> UsbHotplugMonitor::events() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return events_;
}

}  // namespace conetrack::drivers
