#include "drivers/frame.h"

#include <time.h>

namespace conetrack::drivers {

const char* PixelFormatName(PixelFormat format) {
  switch (format) {
    case PixelFormat::kMono8: return "Mono8";
    case PixelFormat::kBayerRG8: return "BayerRG8";
    case PixelFormat::kBayerGR8: return "BayerGR8";
    case PixelFormat::kBayerGB8: return "BayerGB8";
    case PixelFormat::kBayerBG8: return "BayerBG8";
  }
  return "?";
}

bool ParsePixelFormat(const std::string& name, PixelFormat* format) {
  for (PixelFormat f : {PixelFormat::kMono8, PixelFormat::kBayerRG8, PixelFormat::kBayerGR8,
                        PixelFormat::kBayerGB8, PixelFormat::kBayerBG8}) {
    if (name == PixelFormatName(f)) {
      *format = f;
      return true;
    }
  }
  return false;
}

const char* FrameStatusName(FrameStatus status) {
  switch (status) {
    case FrameStatus::kComplete: return "complete";
    case FrameStatus::kIncomplete: return "incomplete";
    case FrameStatus::kTimeout: return "timeout";
    case FrameStatus::kError: return "error";
  }
  return "?";
}

int64_t HostNowNs() {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
}

}  // namespace conetrack::drivers
