#include "daemon/recording_format.h"

#include <fcntl.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <cstring>

namespace conetrack::daemon {
namespace {

constexpr char kFileMagic[8] = {'C', 'T', 'R', 'K', 'S', 'E', 'S', 'S'};
constexpr char kChunkMagic[4] = {'C', 'H', 'N', 'K'};
constexpr uint32_t kVersion = 1;
constexpr uint32_t kMaxChunkPayload = 1u << 30;

const std::array<uint32_t, 256>& CrcTable() {
  static const std::array<uint32_t, 256> table = [] {
    std::array<uint32_t, 256> t{};
    for (uint32_t i = 0; i < 256; ++i) {
      uint32_t c = i;
      for (int k = 0; k < 8; ++k) c = (c & 1) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
      t[i] = c;
    }
    return t;
  }();
  return table;
}

bool WriteAll(int fd, const void* data, std::size_t n, std::string* error) {
  const auto* p = static_cast<const uint8_t*>(data);
  while (n > 0) {
    ssize_t w = write(fd, p, n);
    if (w < 0) {
      if (errno == EINTR) continue;
      *error = std::strerror(errno);
      return false;
    }
    p += w;
    n -= static_cast<std::size_t>(w);
  }
  return true;
}

}  // namespace

uint32_t Crc32(const void* data, std::size_t size, uint32_t crc) {
  const auto& t = CrcTable();
  const auto* p = static_cast<const uint8_t*>(data);
  crc = ~crc;
  for (std::size_t i = 0; i < size; ++i) crc = t[(crc ^ p[i]) & 0xFFu] ^ (crc >> 8);
  return ~crc;
}

bool ByteReader::Raw(void* out, std::size_t n) {
  if (left() < n) return false;
  std::memcpy(out, p_, n);
  p_ += n;
  return true;
}
const uint8_t* ByteReader::Skip(std::size_t n) {
  if (left() < n) return nullptr;
  const uint8_t* p = p_;
  p_ += n;
  return p;
}
bool ByteReader::Str(std::string* s) {
  uint32_t n;
  if (!U32(&n) || left() < n) return false;
  s->assign(reinterpret_cast<const char*>(p_), n);
  p_ += n;
  return true;
}

void EncodeFrameSet(const FrameSet& set, ByteWriter* w) {
  w->U64(set.number);
  w->I64(set.trigger);
  w->I64(set.trigger_time_ns);
  w->I64(set.acquired_time_ns);
  w->U64(set.camera_frames_dropped);
  w->U32(static_cast<uint32_t>(set.ground_truth.size()));
  for (double v : set.ground_truth) w->F64(v);
  w->U32(static_cast<uint32_t>(set.cameras.size()));
  for (const auto& c : set.cameras) {
    const bool present = c.present && !c.grey.empty();
    w->U32(present ? 1u : 0u);
    w->I32(c.status);
    w->U64(c.camera_frame_id);
    w->I64(c.camera_time_ns);
    w->I64(c.host_time_ns);
    w->I64(c.trigger);
    w->U32(present ? static_cast<uint32_t>(c.grey.cols) : 0u);
    w->U32(present ? static_cast<uint32_t>(c.grey.rows) : 0u);
    if (present) {
      CV_Assert(c.grey.type() == CV_8UC1);
      for (int y = 0; y < c.grey.rows; ++y) w->Raw(c.grey.ptr(y), static_cast<std::size_t>(c.grey.cols));
    }
  }
}

bool DecodeFrameSet(ByteReader* r, FrameSet* set) {
  uint32_t ngt, ncam;
  if (!r->U64(&set->number) || !r->I64(&set->trigger) || !r->I64(&set->trigger_time_ns) ||
      !r->I64(&set->acquired_time_ns) || !r->U64(&set->camera_frames_dropped) || !r->U32(&ngt) || ngt > 4096)
    return false;
  set->ground_truth.resize(ngt);
  for (auto& v : set->ground_truth) {
    if (!r->F64(&v)) return false;
  }
  if (!r->U32(&ncam) || ncam > 1024) return false;
  set->cameras.assign(ncam, CameraFrame{});
  for (auto& c : set->cameras) {
    uint32_t present, wdt, hgt;
    if (!r->U32(&present) || !r->I32(&c.status) || !r->U64(&c.camera_frame_id) || !r->I64(&c.camera_time_ns) ||
        !r->I64(&c.host_time_ns) || !r->I64(&c.trigger) || !r->U32(&wdt) || !r->U32(&hgt))
      return false;
    c.present = present != 0;
    if (c.present) {
      if (wdt == 0 || hgt == 0 || wdt > 65536 || hgt > 65536) return false;
      const uint8_t* px = r->Skip(static_cast<std::size_t>(wdt) * hgt);
      if (!px) return false;
      c.grey = cv::Mat(static_cast<int>(hgt), static_cast<int>(wdt), CV_8UC1, const_cast<uint8_t*>(px)).clone();
    }
  }
  return true;
}

void EncodePoseRecord(const PoseSample& p, ByteWriter* w) {
  w->U64(p.frame);
  w->I64(p.trigger);
  w->I64(p.trigger_time_ns);
  w->U32(static_cast<uint32_t>(p.status));
  w->I32(p.cameras_used);
  w->I32(p.cameras_total);
  w->F64(p.rms_px);
  w->I32(p.iterations);
  w->F64(p.ground_truth_error_mm);
  w->U32(static_cast<uint32_t>(p.params.size()));
  for (double v : p.params) w->F64(v);
}

bool DecodePoseRecord(ByteReader* r, PoseSample* p) {
  uint32_t status, n;
  if (!r->U64(&p->frame) || !r->I64(&p->trigger) || !r->I64(&p->trigger_time_ns) || !r->U32(&status) ||
      status > 4 || !r->I32(&p->cameras_used) || !r->I32(&p->cameras_total) || !r->F64(&p->rms_px) ||
      !r->I32(&p->iterations) || !r->F64(&p->ground_truth_error_mm) || !r->U32(&n) || n > 4096)
    return false;
  p->status = static_cast<TrackStatus>(status);
  p->params.resize(n);
  for (auto& v : p->params) {
    if (!r->F64(&v)) return false;
  }
  return true;
}

void EncodeMat(int camera, const std::string& name, const cv::Mat& m, ByteWriter* w) {
  CV_Assert(m.isContinuous() || m.empty());
  w->I32(camera);
  w->Str(name);
  w->I32(m.type());
  w->I32(m.rows);
  w->I32(m.cols);
  w->Raw(m.data, m.total() * m.elemSize());
}

bool DecodeMat(ByteReader* r, int* camera, std::string* name, cv::Mat* m) {
  int32_t type, rows, cols;
  if (!r->I32(camera) || !r->Str(name) || !r->I32(&type) || !r->I32(&rows) || !r->I32(&cols)) return false;
  if (rows < 0 || cols < 0 || rows > 65536 || cols > 65536 || type < 0 || type > CV_64FC4) return false;
  cv::Mat out(rows, cols, type);
  const std::size_t n = out.total() * out.elemSize();
  const uint8_t* p = r->Skip(n);
  if (!p) return false;
  std::memcpy(out.data, p, n);
  *m = out;
  return true;
}

void EncodeSeed(uint64_t frame, const std::vector<double>& params, ByteWriter* w) {
  w->U64(frame);
  w->U32(static_cast<uint32_t>(params.size()));
  for (double v : params) w->F64(v);
}

bool DecodeSeed(ByteReader* r, uint64_t* frame, std::vector<double>* params) {
  uint32_t n;
  if (!r->U64(frame) || !r->U32(&n) || n > 4096) return false;
  params->resize(n);
  for (auto& v : *params) {
    if (!r->F64(&v)) return false;
  }
  return true;
}

// ---------------------------------------------------------------------------

ChunkWriter::~ChunkWriter() { Close(); }

bool ChunkWriter::Open(const std::string& path, const nlohmann::json& header, std::string* error) {
  fd_ = open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd_ < 0) {
    *error = "cannot create " + path + ": " + std::strerror(errno);
    return false;
  }
  const std::string json = header.dump();
  ByteWriter w;
  w.Raw(kFileMagic, 8);
  w.U32(kVersion);
  w.U32(static_cast<uint32_t>(json.size()));
  w.Raw(json.data(), json.size());
  w.U32(Crc32(json.data(), json.size()));
  std::string e;
  if (!WriteAll(fd_, w.bytes().data(), w.bytes().size(), &e)) {
    *error = "cannot write " + path + ": " + e;
    return false;
  }
  bytes_written_ = w.bytes().size();
  return true;
}

void ChunkWriter::Add(RecordType type, const std::vector<uint8_t>& payload) {
  const uint32_t t = static_cast<uint32_t>(type), n = static_cast<uint32_t>(payload.size());
  const auto* tp = reinterpret_cast<const uint8_t*>(&t);
  const auto* np = reinterpret_cast<const uint8_t*>(&n);
  payload_.insert(payload_.end(), tp, tp + 4);
  payload_.insert(payload_.end(), np, np + 4);
  payload_.insert(payload_.end(), payload.begin(), payload.end());
  ++records_;
}

bool ChunkWriter::Flush(bool sync, std::string* error) {
  if (fd_ < 0) {
    *error = "recording file is closed";
    return false;
  }
  if (records_ == 0) return true;
  ByteWriter h;
  h.Raw(kChunkMagic, 4);
  h.U32(next_index_);
  h.U32(static_cast<uint32_t>(records_));
  h.U32(static_cast<uint32_t>(payload_.size()));
  h.U32(Crc32(payload_.data(), payload_.size()));
  h.U32(Crc32(h.bytes().data(), 20));
  // Header and payload in one buffer, one write: a torn chunk is detected by the reader.
  std::vector<uint8_t>& buf = h.bytes();
  buf.insert(buf.end(), payload_.begin(), payload_.end());
  if (!WriteAll(fd_, buf.data(), buf.size(), error)) return false;
  if (sync) fdatasync(fd_);
  bytes_written_ += buf.size();
  ++next_index_;
  payload_.clear();
  records_ = 0;
  return true;
}

void ChunkWriter::Close() {
  if (fd_ >= 0) {
    fsync(fd_);
    close(fd_);
    fd_ = -1;
  }
}

// ---------------------------------------------------------------------------

ChunkReader::~ChunkReader() {
  if (f_) std::fclose(f_);
}

bool ChunkReader::Open(const std::string& path, std::string* error) {
  path_ = path;
  f_ = std::fopen(path.c_str(), "rb");
  if (!f_) {
    *error = "cannot open " + path + ": " + std::strerror(errno);
    return false;
  }
  char magic[8];
  uint32_t version = 0, len = 0, crc = 0;
  if (std::fread(magic, 1, 8, f_) != 8 || std::memcmp(magic, kFileMagic, 8) != 0) {
    *error = path + ": not a conetrack recording (bad magic; expected CTRKSESS)";
    return false;
  }
  if (std::fread(&version, 4, 1, f_) != 1 || version != kVersion) {
    *error = path + ": unsupported recording version " + std::to_string(version) + " (this reader: 1)";
    return false;
  }
  if (std::fread(&len, 4, 1, f_) != 1 || len > (1u << 26)) {
    *error = path + ": truncated header";
    return false;
  }
  std::string json(len, '\0');
  if (std::fread(json.data(), 1, len, f_) != len || std::fread(&crc, 4, 1, f_) != 1) {
    *error = path + ": truncated header";
    return false;
  }
  if (Crc32(json.data(), json.size()) != crc) {
    *error = path + ": header CRC mismatch (corrupted file)";
    return false;
  }
  try {
    header_ = nlohmann::json::parse(json);
  } catch (const std::exception& e) {
    *error = path + ": header is not JSON: " + e.what();
    return false;
  }
  return true;
}

bool ChunkReader::NextChunk(std::vector<Record>* records) {
  records->clear();
  if (!f_) return false;
  const long at = std::ftell(f_);
  uint8_t head[24];
  const std::size_t got = std::fread(head, 1, 24, f_);
  auto stop = [&](const std::string& why) {
    records->clear();
    stop_reason_ = "chunk " + std::to_string(chunks_read_) + " at byte " + std::to_string(at) + ": " + why;
    return false;
  };
  if (got == 0) return false;  // clean end
  if (got < 24) return stop("truncated chunk header (" + std::to_string(got) + " of 24 bytes)");
  if (std::memcmp(head, kChunkMagic, 4) != 0) return stop("bad chunk magic (corrupted file)");
  uint32_t index, nrec, len, crc, hcrc;
  std::memcpy(&index, head + 4, 4);
  std::memcpy(&nrec, head + 8, 4);
  std::memcpy(&len, head + 12, 4);
  std::memcpy(&crc, head + 16, 4);
  std::memcpy(&hcrc, head + 20, 4);
  if (Crc32(head, 20) != hcrc) return stop("chunk header CRC mismatch (corrupted)");
  if (index != chunks_read_) return stop("chunk index " + std::to_string(index) + " out of sequence");
  if (len > kMaxChunkPayload) return stop("implausible payload length");
  std::vector<uint8_t> payload(len);
  const std::size_t pgot = std::fread(payload.data(), 1, len, f_);
  if (pgot != len)
    return stop("truncated payload (" + std::to_string(pgot) + " of " + std::to_string(len) +
                " bytes; the writer was interrupted)");
  if (Crc32(payload.data(), len) != crc) return stop("payload CRC mismatch (torn or corrupted write)");
  ByteReader r(payload.data(), payload.size());
  for (uint32_t i = 0; i < nrec; ++i) {
    uint32_t type, n;
    if (!r.U32(&type) || !r.U32(&n) || r.left() < n) return stop("record " + std::to_string(i) + " overruns the chunk");
    Record rec{static_cast<RecordType>(type), {}};
    const uint8_t* p = r.Skip(n);
    rec.bytes.assign(p, p + n);
    records->push_back(std::move(rec));
  }
  ++chunks_read_;
  return true;
}

}  // namespace conetrack::daemon
