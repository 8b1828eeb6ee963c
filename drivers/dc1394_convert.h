// Conversion of an IIDC (libdc1394) DMA frame into the pipeline's grey image.
//
// Purpose: the part of the libdc1394 driver that can be unit-tested without a
// FireWire camera. Dc1394FrameView mirrors the fields of dc1394video_frame_t
// that matter (image, size, stride, color coding, Bayer filter, data depth,
// timestamp, frames_behind, id) without depending on libdc1394's headers.
//
// Supported codings: MONO8 (copied), RAW8 (Bayer, debayered to grey with the
// given filter), YUV422 (UYVY: the luma bytes), MONO16 / RAW16 (big-endian,
// as IIDC sends it; scaled to 8 bits by dropping data_depth - 8 low bits).
//
// Thread-safety: pure function.
#pragma once

#include <cstdint>
#include <string>

#include "drivers/frame.h"

namespace conetrack::drivers {

struct Dc1394FrameView {
  enum class Coding { kMono8, kRaw8, kYuv422, kMono16, kRaw16, kUnsupported };
  const uint8_t* image = nullptr;
  uint64_t image_bytes = 0;       // bytes available at image
  int width = 0, height = 0;      // pixels
  int stride = 0;                 // bytes per row in image
  Coding coding = Coding::kMono8;
  PixelFormat bayer = PixelFormat::kBayerRG8;  // RAW8/RAW16 filter (GenICam naming of the first row)
  int data_depth = 8;             // significant bits per pixel (MONO16: 10..16)
  uint64_t timestamp_us = 0;      // dc1394 frame timestamp (host time of DMA completion, us)
  uint32_t frames_behind = 0;
  uint32_t id = 0;                // DMA ring slot
};

// Writes width x height grey pixels to grey_out (out_stride bytes per row).
// Returns false with a message (which field is wrong) for inconsistent frames.
bool ConvertDc1394Frame(const Dc1394FrameView& frame, uint8_t* grey_out, int out_stride, std::string* error);

}  // namespace conetrack::drivers
