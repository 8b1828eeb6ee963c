// Tests of the libdc1394 buffer-to-frame conversion (the part of the FireWire
// driver that runs without a camera): every supported colour coding, padded
// strides, and the errors for inconsistent DMA frames.
#include <gtest/gtest.h>

#include <vector>

#include <opencv2/imgproc.hpp>

#include "drivers/dc1394_convert.h"

namespace conetrack::drivers {
namespace {

Dc1394FrameView View(const std::vector<uint8_t>& buf, int w, int h, int stride, Dc1394FrameView::Coding coding) {
  Dc1394FrameView v;
  v.image = buf.data();
  v.image_bytes = buf.size();
  v.width = w;
  v.height = h;
  v.stride = stride;
  v.coding = coding;
  v.id = 3;
  return v;
}

TEST(Dc1394Convert, Mono8WithPaddedStrides) {
  const int w = 7, h = 5, in_stride = 12, out_stride = 9;
  std::vector<uint8_t> in(in_stride * h, 0xEE);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) in[y * in_stride + x] = static_cast<uint8_t>(10 * y + x);
  std::vector<uint8_t> out(out_stride * h, 0x55);
  std::string e;
  ASSERT_TRUE(ConvertDc1394Frame(View(in, w, h, in_stride, Dc1394FrameView::Coding::kMono8), out.data(), out_stride, &e))
      << e;
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) EXPECT_EQ(out[y * out_stride + x], 10 * y + x);
    for (int x = w; x < out_stride; ++x) EXPECT_EQ(out[y * out_stride + x], 0x55) << "wrote past the width";
  }
}

TEST(Dc1394Convert, Yuv422TakesTheLuma) {
  const int w = 4, h = 2;
  std::vector<uint8_t> in(w * 2 * h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      in[y * w * 2 + 2 * x] = 128;                           // U or V
      in[y * w * 2 + 2 * x + 1] = static_cast<uint8_t>(50 + 10 * x + 100 * y);  // Y
    }
  std::vector<uint8_t> out(w * h);
  std::string e;
  ASSERT_TRUE(ConvertDc1394Frame(View(in, w, h, w * 2, Dc1394FrameView::Coding::kYuv422), out.data(), w, &e)) << e;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) EXPECT_EQ(out[y * w + x], 50 + 10 * x + 100 * y);
}

TEST(Dc1394Convert, Mono16BigEndianScaledByDataDepth) {
  const int w = 3, h = 1;
  // 12-bit values 0x000, 0x7F0, 0xFFF, big-endian as IIDC sends them.
  std::vector<uint8_t> in = {0x00, 0x00, 0x07, 0xF0, 0x0F, 0xFF};
  std::vector<uint8_t> out(w);
  Dc1394FrameView v = View(in, w, h, w * 2, Dc1394FrameView::Coding::kMono16);
  v.data_depth = 12;
  std::string e;
  ASSERT_TRUE(ConvertDc1394Frame(v, out.data(), w, &e)) << e;
  EXPECT_EQ(out[0], 0);
  EXPECT_EQ(out[1], 0x7F);
  EXPECT_EQ(out[2], 0xFF);
  v.data_depth = 16;  // full 16 bits: the high byte
  ASSERT_TRUE(ConvertDc1394Frame(v, out.data(), w, &e)) << e;
  EXPECT_EQ(out[1], 0x07);
  v.data_depth = 20;
  EXPECT_FALSE(ConvertDc1394Frame(v, out.data(), w, &e));
  EXPECT_NE(e.find("data_depth"), std::string::npos) << e;
}

TEST(Dc1394Convert, Raw8BayerIsDebayeredToGrey) {
  // A colour image mosaicked with an RGGB filter must come back as (close
  // to) the grey of the original, for a smooth image.
  const int w = 64, h = 48;
  cv::Mat bgr(h, w, CV_8UC3);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) bgr.at<cv::Vec3b>(y, x) = cv::Vec3b(60 + x, 80 + y, 200);
  std::vector<uint8_t> raw(w * h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const cv::Vec3b p = bgr.at<cv::Vec3b>(y, x);
      // RGGB: row 0 = R G R G, row 1 = G B G B
      const int channel = (y % 2 == 0) ? (x % 2 == 0 ? 2 : 1) : (x % 2 == 0 ? 1 : 0);
      raw[y * w + x] = p[channel];
    }
  cv::Mat expected;
  cv::cvtColor(bgr, expected, cv::COLOR_BGR2GRAY);
  std::vector<uint8_t> out(w * h);
  Dc1394FrameView v = View(raw, w, h, w, Dc1394FrameView::Coding::kRaw8);
  v.bayer = PixelFormat::kBayerRG8;
  std::string e;
  ASSERT_TRUE(ConvertDc1394Frame(v, out.data(), w, &e)) << e;
  double max_err = 0;
  for (int y = 2; y < h - 2; ++y)
    for (int x = 2; x < w - 2; ++x)
      max_err = std::max(max_err, std::abs(static_cast<double>(out[y * w + x]) - expected.at<uint8_t>(y, x)));
  EXPECT_LT(max_err, 4.0);
  // The wrong filter gives a visibly different image (so the mapping matters).
  v.bayer = PixelFormat::kBayerBG8;
  ASSERT_TRUE(ConvertDc1394Frame(v, out.data(), w, &e)) << e;
  double wrong = 0;
  for (int y = 2; y < h - 2; ++y)
    for (int x = 2; x < w - 2; ++x)
      wrong = std::max(wrong, std::abs(static_cast<double>(out[y * w + x]) - expected.at<uint8_t>(y, x)));
  EXPECT_GT(wrong, 10.0);
}

TEST(Dc1394Convert, InconsistentFramesAreRejectedWithTheReason) {
  std::vector<uint8_t> in(100);
  std::vector<uint8_t> out(100);
  std::string e;
  Dc1394FrameView v = View(in, 10, 10, 10, Dc1394FrameView::Coding::kMono8);
  v.image_bytes = 95;  // truncated DMA buffer
  EXPECT_FALSE(ConvertDc1394Frame(v, out.data(), 10, &e));
  EXPECT_NE(e.find("truncated"), std::string::npos) << e;
  EXPECT_NE(e.find("slot 3"), std::string::npos) << e;
  v = View(in, 10, 10, 8, Dc1394FrameView::Coding::kMono8);
  EXPECT_FALSE(ConvertDc1394Frame(v, out.data(), 10, &e));
  EXPECT_NE(e.find("stride"), std::string::npos) << e;
  v = View(in, 10, 10, 10, Dc1394FrameView::Coding::kUnsupported);
  EXPECT_FALSE(ConvertDc1394Frame(v, out.data(), 10, &e));
  EXPECT_NE(e.find("not supported"), std::string::npos) << e;
  v = View(in, 0, 10, 10, Dc1394FrameView::Coding::kMono8);
  EXPECT_FALSE(ConvertDc1394Frame(v, out.data(), 10, &e));
  v = View(in, 10, 10, 10, Dc1394FrameView::Coding::kMono8);
  v.image = nullptr;
  EXPECT_FALSE(ConvertDc1394Frame(v, out.data(), 10, &e));
  v = View(in, 10, 10, 10, Dc1394FrameView::Coding::kMono8);
  EXPECT_FALSE(ConvertDc1394Frame(v, out.data(), 5, &e));  // output stride < width
  v = View(in, 5, 10, 10, Dc1394FrameView::Coding::kYuv422);  // 5*2 per row at stride 10: fits exactly
  EXPECT_TRUE(ConvertDc1394Frame(v, out.data(), 5, &e)) << e;
}

}  // namespace
}  // namespace conetrack::drivers
