#include "daemon/recording_format.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>

namespace conetrack::daemon {
namespace {

std::string TempPath(const std::string& name) {
  return (std::filesystem::temp_directory_path() / ("ctrk_" + std::to_string(getpid()) + "_" + name)).string();
}

FrameSet MakeSet(uint64_t n) {
  FrameSet s;
  s.number = n;
  s.trigger = 100 + static_cast<int64_t>(n);
  s.trigger_time_ns = 123456789 + static_cast<int64_t>(n);
  s.acquired_time_ns = 223456789;
  s.ground_truth = {0.1, 0.2, static_cast<double>(n)};
  s.camera_frames_dropped = 3;
  for (int c = 0; c < 3; ++c) {
    CameraFrame f;
    f.present = c != 1;
    f.camera_frame_id = 1000 * c + n;
    f.camera_time_ns = 42;
    f.host_time_ns = 43;
    f.trigger = s.trigger;
    if (f.present) {
      f.grey = cv::Mat(6, 8, CV_8UC1);
      cv::randu(f.grey, 0, 255);
    }
    s.cameras.push_back(f);
  }
  return s;
}

// Writes `chunks` chunks of 2 frame sets each; returns the file size after each chunk.
std::vector<long> WriteFile(const std::string& path, int chunks) {
  ChunkWriter w;
  std::string err;
  EXPECT_TRUE(w.Open(path, {{"cameras", 3}}, &err)) << err;
  std::vector<long> sizes;
  for (int k = 0; k < chunks; ++k) {
    for (int i = 0; i < 2; ++i) {
      ByteWriter b;
      EncodeFrameSet(MakeSet(2 * k + i), &b);
      w.Add(RecordType::kFrameSet, b.bytes());
    }
    EXPECT_TRUE(w.Flush(false, &err)) << err;
    sizes.push_back(static_cast<long>(w.bytes_written()));
  }
  w.Close();
  return sizes;
}

int CountSets(const std::string& path, std::string* stop_reason) {
  ChunkReader r;
  std::string err;
  EXPECT_TRUE(r.Open(path, &err)) << err;
  std::vector<ChunkReader::Record> recs;
  int sets = 0;
  while (r.NextChunk(&recs)) {
    for (const auto& rec : recs) {
      EXPECT_EQ(rec.type, RecordType::kFrameSet);
      ByteReader br(rec.bytes.data(), rec.bytes.size());
      FrameSet s;
      EXPECT_TRUE(DecodeFrameSet(&br, &s));
      EXPECT_EQ(s.number, static_cast<uint64_t>(sets));
      ++sets;
    }
  }
  *stop_reason = r.stop_reason();
  return sets;
}

TEST(Crc32, KnownVector) {
  // The standard check value of CRC-32 (IEEE 802.3) for "123456789".
  EXPECT_EQ(Crc32("123456789", 9), 0xCBF43926u);
  // Incremental == one shot.
  EXPECT_EQ(Crc32("6789", 4, Crc32("12345", 5)), 0xCBF43926u);
}

TEST(RecordingFormat, FrameSetRoundTripsExactly) {
  FrameSet a = MakeSet(7);
  ByteWriter w;
  EncodeFrameSet(a, &w);
  ByteReader r(w.bytes().data(), w.bytes().size());
  FrameSet b;
  ASSERT_TRUE(DecodeFrameSet(&r, &b));
  EXPECT_EQ(r.left(), 0u);
  EXPECT_EQ(b.number, a.number);
  EXPECT_EQ(b.trigger, a.trigger);
  EXPECT_EQ(b.trigger_time_ns, a.trigger_time_ns);
  EXPECT_EQ(b.ground_truth, a.ground_truth);
  EXPECT_EQ(b.camera_frames_dropped, 3u);
  ASSERT_EQ(b.cameras.size(), 3u);
  EXPECT_FALSE(b.cameras[1].present);
  EXPECT_EQ(cv::norm(a.cameras[0].grey, b.cameras[0].grey, cv::NORM_INF), 0);
  EXPECT_EQ(b.cameras[2].camera_frame_id, a.cameras[2].camera_frame_id);
  // Every truncation of the record is refused, never read past.
  for (std::size_t n = 0; n < w.bytes().size(); n += 7) {
    ByteReader t(w.bytes().data(), n);
    FrameSet c;
    EXPECT_FALSE(DecodeFrameSet(&t, &c)) << n;
  }
}

TEST(RecordingFormat, PoseSeedAndMatRoundTrip) {
  PoseSample p;
  p.frame = 9;
  p.trigger = 11;
  p.status = TrackStatus::kLost;
  p.rms_px = 1.25;
  p.iterations = 4;
  p.params = {1.0 / 3.0, -2e-17, 5};
  ByteWriter w;
  EncodePoseRecord(p, &w);
  ByteReader r(w.bytes().data(), w.bytes().size());
  PoseSample q;
  ASSERT_TRUE(DecodePoseRecord(&r, &q));
  EXPECT_EQ(q.params, p.params);  // bit-exact
  EXPECT_EQ(q.status, TrackStatus::kLost);
  EXPECT_EQ(q.iterations, 4);

  cv::Mat m(4, 5, CV_32FC1);
  cv::randu(m, -1, 1);
  ByteWriter wm;
  EncodeMat(2, "mean", m, &wm);
  ByteReader rm(wm.bytes().data(), wm.bytes().size());
  int cam;
  std::string name;
  cv::Mat m2;
  ASSERT_TRUE(DecodeMat(&rm, &cam, &name, &m2));
  EXPECT_EQ(cam, 2);
  EXPECT_EQ(name, "mean");
  EXPECT_EQ(cv::norm(m, m2, cv::NORM_INF), 0);

  ByteWriter ws;
  EncodeSeed(5, p.params, &ws);
  ByteReader rs(ws.bytes().data(), ws.bytes().size());
  uint64_t f;
  std::vector<double> v;
  ASSERT_TRUE(DecodeSeed(&rs, &f, &v));
  EXPECT_EQ(f, 5u);
  EXPECT_EQ(v, p.params);
}

TEST(RecordingFormat, CompleteFileReadsToTheEnd) {
  const std::string path = TempPath("complete.ctrk");
  WriteFile(path, 4);
  std::string why;
  EXPECT_EQ(CountSets(path, &why), 8);
  EXPECT_EQ(why, "");
  std::remove(path.c_str());
}

TEST(RecordingFormat, TruncatedLastChunkIsDroppedOthersKept) {
  const std::string path = TempPath("trunc.ctrk");
  std::vector<long> sizes = WriteFile(path, 4);
  // Cut inside the payload of the last chunk, then inside its header.
  for (long cut : {sizes[3] - 5, sizes[2] + 10}) {
    std::filesystem::resize_file(path, static_cast<std::uintmax_t>(cut));
    std::string why;
    EXPECT_EQ(CountSets(path, &why), 6) << cut;
    EXPECT_NE(why.find("chunk 3"), std::string::npos) << why;
    EXPECT_NE(why.find("truncated"), std::string::npos) << why;
  }
  std::remove(path.c_str());
}

TEST(RecordingFormat, CorruptedChunkStopsTheReaderThere) {
  const std::string path = TempPath("corrupt.ctrk");
  std::vector<long> sizes = WriteFile(path, 4);
  {
    std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(sizes[1] + 200);  // inside chunk 2's payload
    char c;
    f.seekg(sizes[1] + 200);
    f.get(c);
    f.seekp(sizes[1] + 200);
    f.put(static_cast<char>(c ^ 0x5A));
  }
  std::string why;
  EXPECT_EQ(CountSets(path, &why), 4);
  EXPECT_NE(why.find("chunk 2"), std::string::npos) << why;
  EXPECT_NE(why.find("CRC mismatch"), std::string::npos) << why;
  std::remove(path.c_str());
}

TEST(RecordingFormat, BadHeaderIsRefusedWithReason) {
  const std::string path = TempPath("bad.ctrk");
  {
    std::ofstream f(path, std::ios::binary);
    f << "NOTAFILE-at-all";
  }
  ChunkReader r;
  std::string err;
  EXPECT_FALSE(r.Open(path, &err));
  EXPECT_NE(err.find("not a conetrack recording"), std::string::npos) << err;
  std::remove(path.c_str());
}

}  // namespace
}  // namespace conetrack::daemon
