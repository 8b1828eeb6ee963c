#include "daemon/recording_session.h"

#include "drivers/frame.h"

#include <sys/stat.h>
#include <sys/statvfs.h>
#include <time.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>

namespace conetrack::daemon {
namespace {

std::string UtcNow() {
  std::time_t t = std::time(nullptr);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&t));
  return buf;
}

bool WriteJsonFile(const std::string& path, const nlohmann::json& j) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp);
    if (!out) return false;
    out << j.dump(2) << "\n";
    if (!out) return false;
  }
  return std::rename(tmp.c_str(), path.c_str()) == 0;
}

}  // namespace

double FreeSpaceMb(const std::string& path) {
  struct statvfs s;
  if (statvfs(path.c_str(), &s) != 0) return -1;
  return static_cast<double>(s.f_bavail) * static_cast<double>(s.f_frsize) / (1024.0 * 1024.0);
}

bool IsValidSessionName(const std::string& name, std::string* error) {
  bool ok = !name.empty() && name.size() <= 100 && name[0] != '.';
  for (char c : name) ok = ok && (std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' || c == '.');
  if (!ok)
    *error = "session name '" + name +
             "' is invalid: use 1-100 letters, digits, '-', '_' or '.', not starting with '.'";
  return ok;
}

SessionRecorder::~SessionRecorder() { Stop("daemon shutting down"); }

bool SessionRecorder::Start(const std::string& name, const RecorderOptions& options,
                            const nlohmann::json& session_info, const SkeletonInfo& skeleton, double fps,
                            const std::vector<FrameSetPtr>& background_sets, std::string* error) {
  // One Start()/Stop() at a time (a control client's record.start may meet
  // the daemon's own --record start or its shutdown).
  std::lock_guard<std::mutex> control(control_mutex_);
  if (recording_) {
    *error = "a recording is already running ('" + status().name + "'); stop it first";
    return false;
  }
  if (thread_.joinable()) thread_.join();
  if (!IsValidSessionName(name, error)) return false;
  {
    // AddFrameSet() reads options_ from the acquisition thread.
    std::lock_guard<std::mutex> lock(mutex_);
    options_ = options;
  }
  std::error_code ec;
  std::filesystem::create_directories(options.base_directory, ec);
  if (ec) {
    *error = "cannot create recording directory " + options.base_directory + ": " + ec.message() +
             " (recording.directory)";
    return false;
  }
  const double free_mb = FreeSpaceMb(options.base_directory);
  if (free_mb >= 0 && free_mb < options.min_free_mb) {
    *error = "not enough disk space in " + options.base_directory + ": " + std::to_string(static_cast<int>(free_mb)) +
             " MiB free, recording.min_free_mb is " + std::to_string(static_cast<int>(options.min_free_mb));
    return false;
  }
  const std::string dir = options.base_directory + "/" + name;
  if (mkdir(dir.c_str(), 0755) != 0) {
    *error = errno == EEXIST ? "session '" + name + "' already exists in " + options.base_directory +
                                   "; choose another name"
                             : "cannot create " + dir + ": " + std::strerror(errno);
    return false;
  }
  info_ = session_info;
  info_["format"] = "conetrack-session 1";
  info_["name"] = name;
  info_["started_utc"] = UtcNow();
  info_["complete"] = false;
  info_["raw_frames"] = options.raw_frames;
  if (!WriteJsonFile(dir + "/session.json", info_)) {
    *error = "cannot write " + dir + "/session.json";
    return false;
  }
  nlohmann::json header = {{"file", "frames"}, {"session", name}, {"cameras", session_info.value("cameras", nlohmann::json::array())}};
  if (!frames_.Open(dir + "/frames.ctrk", header, error)) return false;
  nlohmann::json theader = {{"file", "track"}, {"session", name}};
  if (!track_.Open(dir + "/track.ctrk", theader, error)) return false;
  for (const auto& bg : options.raw_frames ? background_sets : std::vector<FrameSetPtr>{}) {
    ByteWriter w;
    EncodeFrameSet(*bg, &w);
    frames_.Add(static_cast<RecordType>(RecordKind::kBackgroundSet), w.bytes());
  }
  if (!frames_.Flush(options.fsync, error)) return false;
  const std::string pose_dir = options.pose_directory.empty() ? dir : options.pose_directory + "/" + name;
  if (!options.pose_directory.empty()) std::filesystem::create_directories(pose_dir, ec);
  if (!pose_files_.Open(pose_dir, skeleton, fps, options.pose_tsv, options.pose_bvh, error)) return false;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    status_ = RecorderStatus{};
    status_.state = "recording";
    status_.name = name;
    status_.directory = dir;
    status_.free_mb = free_mb;
    status_.message = "recording to " + dir;
    queue_.clear();
    queued_sets_ = 0;
    files_.clear();
    start_ns_ = drivers::HostNowNs();  // status() reads it under the lock once state is "recording"
  }
  frames_in_chunk_ = poses_in_chunk_ = 0;
  first_frame_ = last_frame_ = 0;
  stop_requested_ = false;
  recording_ = true;
  thread_ = std::thread([this] { Run(); });
  return true;
}

bool SessionRecorder::AddFrameSet(const FrameSetPtr& set) {
  if (!recording_) return true;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!options_.raw_frames) return true;
    if (queued_sets_ >= options_.queue_depth) {
      ++status_.frame_sets_dropped;
      return false;
    }
    Item it{Item::kFrameSet, set, {}, {}};
    queue_.push_back(std::move(it));
    ++queued_sets_;
  }
  cv_.notify_one();
  return true;
}

void SessionRecorder::AddPose(const PoseSample& pose) {
  if (!recording_) return;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    queue_.push_back(Item{Item::kPose, nullptr, pose, {}});
  }
  cv_.notify_one();
}

void SessionRecorder::AddEvent(const nlohmann::json& event) {
  if (!recording_) return;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    queue_.push_back(Item{Item::kEvent, nullptr, {}, event});
  }
  cv_.notify_one();
}

bool SessionRecorder::FlushChunks(bool force) {
  std::string err;
  const bool frames_due = frames_in_chunk_ >= options_.chunk_frames || (force && frames_.pending_records() > 0);
  const bool track_due = poses_in_chunk_ >= options_.chunk_frames || (force && track_.pending_records() > 0);
  if (!frames_due && !track_due) return true;
  const double free_mb = FreeSpaceMb(status_.directory);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    status_.free_mb = free_mb;
  }
  if (free_mb >= 0 && free_mb < options_.min_free_mb) {
    // Keep what fits: the pending chunk is written only when it still leaves room.
    Finish("stopped_disk_full", "recording stopped: disk nearly full (" + std::to_string(static_cast<int>(free_mb)) +
                                    " MiB free < recording.min_free_mb " +
                                    std::to_string(static_cast<int>(options_.min_free_mb)) +
                                    "); tracking continues. Free space and start a new recording.");
    return false;
  }
  if (frames_due) {
    if (!frames_.Flush(options_.fsync, &err)) {
      Finish("stopped_error", "recording stopped: cannot write frames.ctrk: " + err);
      return false;
    }
    frames_in_chunk_ = 0;
  }
  if (track_due) {
    if (!track_.Flush(options_.fsync, &err)) {
      Finish("stopped_error", "recording stopped: cannot write track.ctrk: " + err);
      return false;
    }
    poses_in_chunk_ = 0;
  }
  std::lock_guard<std::mutex> lock(mutex_);
  status_.bytes_written = frames_.bytes_written() + track_.bytes_written();
  status_.chunks = frames_.chunks_written();
  return true;
}

void SessionRecorder::Run() {
  for (;;) {
    Item item;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      cv_.wait_for(lock, std::chrono::milliseconds(500), [&] { return !queue_.empty() || stop_requested_; });
      if (queue_.empty()) {
        if (stop_requested_) break;
        continue;
      }
      item = std::move(queue_.front());
      queue_.pop_front();
      if (item.kind == Item::kFrameSet) --queued_sets_;
    }
    ByteWriter w;
    switch (item.kind) {
      case Item::kFrameSet:
        EncodeFrameSet(*item.set, &w);
        frames_.Add(RecordType::kFrameSet, w.bytes());
        ++frames_in_chunk_;
        if (status_.frame_sets_written == 0) first_frame_ = item.set->number;
        last_frame_ = item.set->number;
        {
          std::lock_guard<std::mutex> lock(mutex_);
          ++status_.frame_sets_written;
        }
        break;
      case Item::kPose:
        EncodePoseRecord(item.pose, &w);
        track_.Add(RecordType::kPose, w.bytes());
        ++poses_in_chunk_;
        pose_files_.Add(item.pose);
        {
          std::lock_guard<std::mutex> lock(mutex_);
          ++status_.poses_written;
        }
        break;
      case Item::kEvent: {
        const std::string text = item.event.dump();
        track_.Add(RecordType::kEvent, std::vector<uint8_t>(text.begin(), text.end()));
        break;
      }
    }
    if (!FlushChunks(false)) return;
  }
  if (FlushChunks(true)) Finish("stopped", "");
}

void SessionRecorder::Finish(const std::string& state, const std::string& message) {
  frames_.Close();
  track_.Close();
  std::vector<std::string> pose_paths = pose_files_.Close();
  std::lock_guard<std::mutex> lock(mutex_);
  status_.state = state;
  if (!message.empty()) status_.message = message;
  status_.seconds = (drivers::HostNowNs() - start_ns_) * 1e-9;
  status_.bytes_written = frames_.bytes_written() + track_.bytes_written();
  files_ = {status_.directory + "/session.json", status_.directory + "/frames.ctrk",
            status_.directory + "/track.ctrk"};
  files_.insert(files_.end(), pose_paths.begin(), pose_paths.end());
  info_["complete"] = true;
  info_["stopped_utc"] = UtcNow();
  info_["stop_state"] = state;
  info_["stop_message"] = status_.message;
  info_["frame_sets_written"] = status_.frame_sets_written;
  info_["frame_sets_dropped"] = status_.frame_sets_dropped;
  info_["poses_written"] = status_.poses_written;
  info_["first_frame"] = first_frame_;
  info_["last_frame"] = last_frame_;
  info_["seconds"] = status_.seconds;
  WriteJsonFile(status_.directory + "/session.json", info_);
  recording_ = false;
}

RecorderStatus SessionRecorder::Stop(const std::string& reason) {
  std::lock_guard<std::mutex> control(control_mutex_);
  if (thread_.joinable()) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (recording_) status_.message = reason;
    }
    stop_requested_ = true;
    cv_.notify_one();
    thread_.join();
  }
  return status();
}

RecorderStatus SessionRecorder::status() const {
  std::lock_guard<std::mutex> lock(mutex_);
  RecorderStatus s = status_;
  if (s.state == "recording") s.seconds = (drivers::HostNowNs() - start_ns_) * 1e-9;
  return s;
}

std::vector<std::string> SessionRecorder::last_files() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return files_;
}

// ---------------------------------------------------------------------------

bool SessionReader::Open(const std::string& directory, std::string* error) {
  dir_ = directory;
  {
    std::ifstream in(directory + "/session.json");
    if (!in) {
      *error = directory + ": not a session directory (no session.json)";
      return false;
    }
    try {
      info_ = nlohmann::json::parse(in);
    } catch (const std::exception& e) {
      *error = directory + "/session.json: " + e.what();
      return false;
    }
  }
  ChunkReader track;
  if (!track.Open(directory + "/track.ctrk", error)) return false;
  std::vector<ChunkReader::Record> recs;
  while (track.NextChunk(&recs)) {
    for (const auto& r : recs) {
      ByteReader br(r.bytes.data(), r.bytes.size());
      if (r.type == RecordType::kPose) {
        PoseSample p;
        if (DecodePoseRecord(&br, &p)) poses_[p.frame] = p;
      } else if (r.type == RecordType::kEvent) {
        try {
          events_.push_back(nlohmann::json::parse(std::string(r.bytes.begin(), r.bytes.end())));
        } catch (const std::exception&) {
        }
      }
    }
  }
  track_chunks_ = track.chunks_read();
  track_stop_reason_ = track.stop_reason();
  if (!frames_.Open(directory + "/frames.ctrk", error)) return false;
  // Background sets come first; read until the first acquired set.
  FrameSetPtr s;
  bool bg = false;
  while (LoadNext(&s, &bg)) {
    if (bg) {
      background_.push_back(s);
    } else {
      lookahead_.push_back(s);
      break;
    }
  }
  return true;
}

bool SessionReader::LoadNext(FrameSetPtr* set, bool* is_background) {
  for (;;) {
    if (pending_index_ < pending_.size()) {
      const auto& r = pending_[pending_index_++];
      if (r.type != RecordType::kFrameSet && r.type != static_cast<RecordType>(RecordKind::kBackgroundSet)) continue;
      ByteReader br(r.bytes.data(), r.bytes.size());
      auto fs = std::make_shared<FrameSet>();
      if (!DecodeFrameSet(&br, fs.get())) continue;
      *is_background = r.type != RecordType::kFrameSet;
      *set = fs;
      return true;
    }
    pending_index_ = 0;
    if (!frames_.NextChunk(&pending_)) return false;
  }
}

bool SessionReader::Next(FrameSetPtr* set) {
  if (!lookahead_.empty()) {
    *set = lookahead_.front();
    lookahead_.erase(lookahead_.begin());
    ++sets_read_;
    return true;
  }
  bool bg = false;
  while (LoadNext(set, &bg)) {
    if (bg) continue;
    ++sets_read_;
    return true;
  }
  return false;
}

std::string SessionReader::stop_reason() const { return frames_.stop_reason(); }

}  // namespace conetrack::daemon
