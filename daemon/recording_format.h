// The chunked recording format of conetrack sessions (daemon/RECORDING.md).
//
// Purpose: an append-only file of checksummed chunks so that after a crash or
// `kill -9` everything up to the last complete chunk is readable. A file is
//   file header:  "CTRKSESS" | u32 version=1 | u32 json_len | json | u32 crc32(json)
//   chunk*:       "CHNK" | u32 index | u32 records | u32 payload_len | u32 crc32(payload)
//                 | u32 crc32(the 20 header bytes before it) | payload
//   payload:      record* ; record = u32 type | u32 len | len bytes
// Integers are little-endian; doubles IEEE-754 little-endian. A chunk is
// written with one write() and is complete only when its payload CRC matches;
// the reader stops at the first short or corrupted chunk and says where.
//
// Record types: FrameSet (all cameras' raw grey pixels + metadata), Pose (the
// live tracker output), Mat (a named matrix: background model mean/sigma of a
// camera), Seed (the tracker state a replay must start from), Event (JSON:
// start, stop, relearn, disk full...).
//
// Thread-safety: ChunkWriter and ChunkReader are single-threaded objects.
#pragma once

#include <cstdint>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "daemon/frame_set.h"
#include "daemon/pose_message.h"

namespace conetrack::daemon {

uint32_t Crc32(const void* data, std::size_t size, uint32_t crc = 0);

enum class RecordType : uint32_t { kFrameSet = 1, kPose = 2, kMat = 3, kSeed = 4, kEvent = 5 };

// Little-endian serialisation helpers.
class ByteWriter {
 public:
  void U32(uint32_t v) { Raw(&v, 4); }
  void U64(uint64_t v) { Raw(&v, 8); }
  void I64(int64_t v) { Raw(&v, 8); }
  void I32(int32_t v) { Raw(&v, 4); }
  void F64(double v) { Raw(&v, 8); }
  void Str(const std::string& s) {
    U32(static_cast<uint32_t>(s.size()));
    Raw(s.data(), s.size());
  }
  void Raw(const void* p, std::size_t n) {
    const auto* b = static_cast<const uint8_t*>(p);
    bytes_.insert(bytes_.end(), b, b + n);
  }
  std::vector<uint8_t>& bytes() { return bytes_; }

 private:
  std::vector<uint8_t> bytes_;
};

class ByteReader {
 public:
  ByteReader(const uint8_t* data, std::size_t size) : p_(data), end_(data + size) {}
  bool U32(uint32_t* v) { return Raw(v, 4); }
  bool U64(uint64_t* v) { return Raw(v, 8); }
  bool I64(int64_t* v) { return Raw(v, 8); }
  bool I32(int32_t* v) { return Raw(v, 4); }
  bool F64(double* v) { return Raw(v, 8); }
  bool Str(std::string* s);
  bool Raw(void* out, std::size_t n);
  const uint8_t* Skip(std::size_t n);  // null when short
  std::size_t left() const { return static_cast<std::size_t>(end_ - p_); }

 private:
  const uint8_t* p_;
  const uint8_t* end_;
};

// Records (encode appends to a ByteWriter; decode returns false when short or malformed).
void EncodeFrameSet(const FrameSet& set, ByteWriter* w);
bool DecodeFrameSet(ByteReader* r, FrameSet* set);
// The recorded pose: the fields replay compares (params bit for bit).
void EncodePoseRecord(const PoseSample& pose, ByteWriter* w);
bool DecodePoseRecord(ByteReader* r, PoseSample* pose);
void EncodeMat(int camera, const std::string& name, const cv::Mat& m, ByteWriter* w);
bool DecodeMat(ByteReader* r, int* camera, std::string* name, cv::Mat* m);
// Seed: the tracker state (parameters) in force before frame set `frame`.
void EncodeSeed(uint64_t frame, const std::vector<double>& params, ByteWriter* w);
bool DecodeSeed(ByteReader* r, uint64_t* frame, std::vector<double>* params);

// Appends chunks to a file. The header JSON describes the session (cameras,
// image sizes, configuration text, start time).
class ChunkWriter {
 public:
  ChunkWriter() = default;
  ~ChunkWriter();
  bool Open(const std::string& path, const nlohmann::json& header, std::string* error);
  // Adds one record to the current chunk (in memory).
  void Add(RecordType type, const std::vector<uint8_t>& payload);
  // Writes the current chunk with one write(); fdatasync when asked. False
  // with *error on an I/O error (e.g. ENOSPC): the file still ends on the last
  // complete chunk or a torn one that the reader rejects.
  bool Flush(bool sync, std::string* error);
  void Close();
  int pending_records() const { return records_; }
  std::size_t pending_bytes() const { return payload_.size(); }
  uint32_t chunks_written() const { return next_index_; }
  uint64_t bytes_written() const { return bytes_written_; }

 private:
  int fd_ = -1;
  std::vector<uint8_t> payload_;
  int records_ = 0;
  uint32_t next_index_ = 0;
  uint64_t bytes_written_ = 0;
};

// Reads a chunk file. Open() checks the header; NextChunk() returns the
// records of the next complete, checksum-valid chunk, false at the end or at
// the first bad chunk (then stop_reason() says which and why).
class ChunkReader {
 public:
  struct Record {
    RecordType type;
    std::vector<uint8_t> bytes;
  };
  bool Open(const std::string& path, std::string* error);
  const nlohmann::json& header() const { return header_; }
  bool NextChunk(std::vector<Record>* records);
  // "" after a clean end of file; otherwise e.g.
  // "chunk 12 at byte 5632128: payload CRC mismatch (torn or corrupted write)".
  const std::string& stop_reason() const { return stop_reason_; }
  uint32_t chunks_read() const { return chunks_read_; }
  ~ChunkReader();

 private:
  std::FILE* f_ = nullptr;
  nlohmann::json header_;
  std::string path_;
  std::string stop_reason_;
  uint32_t chunks_read_ = 0;
};

}  // namespace conetrack::daemon
