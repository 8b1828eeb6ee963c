#include "drivers/dc1394_convert.h"

#include <cstring>

#include <opencv2/imgproc.hpp>

#include "drivers/sources_internal.h"

namespace conetrack::drivers {

bool ConvertDc1394Frame(const Dc1394FrameView& f, uint8_t* out, int out_stride, std::string* error) {
  auto fail = [&](const std::string& m) {
    if (error) *error = "dc1394 frame (slot " + std::to_string(f.id) + "): " + m;
    return false;
  };
  if (!f.image) return fail("no image data");
  if (f.width <= 0 || f.height <= 0) return fail("size " + std::to_string(f.width) + "x" + std::to_string(f.height));
  if (out_stride < f.width) return fail("output stride smaller than the width");
  int bpp = 1;
  switch (f.coding) {
    case Dc1394FrameView::Coding::kMono8:
    case Dc1394FrameView::Coding::kRaw8: bpp = 1; break;
    case Dc1394FrameView::Coding::kYuv422:
    case Dc1394FrameView::Coding::kMono16:
    case Dc1394FrameView::Coding::kRaw16: bpp = 2; break;
    case Dc1394FrameView::Coding::kUnsupported: return fail("color coding not supported (use MONO8, RAW8, YUV422, MONO16)");
  }
  if (f.stride < f.width * bpp) return fail("stride " + std::to_string(f.stride) + " < width * bytes per pixel");
  if (f.image_bytes < static_cast<uint64_t>(f.stride) * (f.height - 1) + static_cast<uint64_t>(f.width) * bpp)
    return fail("image_bytes " + std::to_string(f.image_bytes) + " too small for " + std::to_string(f.width) + "x" +
                std::to_string(f.height) + " at stride " + std::to_string(f.stride) + " (truncated DMA buffer)");
  const int shift = (f.coding == Dc1394FrameView::Coding::kMono16 || f.coding == Dc1394FrameView::Coding::kRaw16)
                        ? f.data_depth - 8
                        : 0;
  if (shift < 0 || shift > 8) return fail("data_depth " + std::to_string(f.data_depth) + " outside 8..16");
  switch (f.coding) {
    case Dc1394FrameView::Coding::kMono8:
      for (int y = 0; y < f.height; ++y) std::memcpy(out + y * out_stride, f.image + y * f.stride, f.width);
      return true;
    case Dc1394FrameView::Coding::kRaw8: {
      const int code = internal::BayerToGreyCode(f.bayer);
      if (code < 0) return fail("RAW8 needs a Bayer filter");
      cv::Mat src(f.height, f.width, CV_8UC1, const_cast<uint8_t*>(f.image), f.stride);
      cv::Mat dst(f.height, f.width, CV_8UC1, out, out_stride);
      cv::cvtColor(src, dst, code);
      return true;
    }
    case Dc1394FrameView::Coding::kYuv422:
      // UYVY: bytes U0 Y0 V0 Y1 ...; the luma is every odd byte.
      for (int y = 0; y < f.height; ++y) {
        const uint8_t* s = f.image + y * f.stride;
        uint8_t* d = out + y * out_stride;
        for (int x = 0; x < f.width; ++x) d[x] = s[2 * x + 1];
      }
      return true;
    case Dc1394FrameView::Coding::kMono16:
    case Dc1394FrameView::Coding::kRaw16: {
      cv::Mat tmp(f.height, f.width, CV_8UC1);
      for (int y = 0; y < f.height; ++y) {
        const uint8_t* s = f.image + y * f.stride;
        uint8_t* d = (f.coding == Dc1394FrameView::Coding::kMono16) ? out + y * out_stride : tmp.ptr(y);
        for (int x = 0; x < f.width; ++x) {
          const unsigned v = (static_cast<unsigned>(s[2 * x]) << 8) | s[2 * x + 1];  // big-endian
          const unsigned g = v >> shift;
          d[x] = static_cast<uint8_t>(g > 255 ? 255 : g);
        }
      }
      if (f.coding == Dc1394FrameView::Coding::kRaw16) {
        const int code = internal::BayerToGreyCode(f.bayer);
        if (code < 0) return fail("RAW16 needs a Bayer filter");
        cv::Mat dst(f.height, f.width, CV_8UC1, out, out_stride);
        cv::cvtColor(tmp, dst, code);
      }
      return true;
    }
    default: break;
  }
  return fail("unreachable coding");
}

#ifndef CONETRACK_HAVE_DC1394
namespace internal {
std::unique_ptr<CameraSource> CreateDc1394Source(const CameraConfig& config, int, std::string* error) {
  if (error)
    *error = "camera '" + config.name + "': driver 'dc1394' is not built in (libdc1394 was not found at build time; "
             "install libdc1394-dev and rebuild)";
  return nullptr;
}
}  // namespace internal
#endif

}  // namespace conetrack::drivers
