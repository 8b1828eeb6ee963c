// Recording sessions: writer (SessionRecorder) and reader (SessionReader).
//
// A session is a directory (format: daemon/RECORDING.md):
//   session.json   what was recorded: cameras, image sizes, fps, start time,
//                  the configuration (YAML text); rewritten with a summary at stop
//   frames.ctrk    chunked, CRC-checked: the background frame sets in force at
//                  the start, then every acquired frame set (all cameras' raw
//                  grey pixels + timestamps, trigger numbers, drop counters)
//   track.ctrk     chunked, CRC-checked: the live poses and the pipeline events
//                  a replay needs (tracker resets, background learning frames)
//   poses.tsv      the live poses, one line per frame set (pose_files.h)
//   poses.bvh      the same motion as BVH (written at stop)
//
// SessionRecorder never blocks the pipeline: frame sets go through a bounded
// queue to its own writer thread; when the queue is full the set is dropped
// from the recording and counted (recorded in the summary and the status).
// Disk-space guard: before every chunk, statvfs() of the session directory;
// below min_free_mb the recording stops with state "stopped_disk_full" and a
// clear message (tracking goes on). An I/O error (ENOSPC, EIO) stops it too.
//
// Thread-safety: every public method of SessionRecorder may be called from any
// thread (Start() and Stop() are serialised; checked with ThreadSanitizer on a
// stress of the pipeline's call pattern). SessionReader is single-threaded.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <variant>
#include <vector>

#include "daemon/frame_set.h"
#include "daemon/pose_files.h"
#include "daemon/pose_message.h"
#include "daemon/recording_format.h"

namespace conetrack::daemon {

enum class RecordKind : uint32_t { kBackgroundSet = 6 };  // frames.ctrk: frame sets learnt as background

struct RecorderOptions {
  std::string base_directory;   // sessions are created below it
  int chunk_frames = 15;
  bool fsync = false;
  double min_free_mb = 512;
  int queue_depth = 64;
  bool pose_tsv = true;
  bool pose_bvh = true;
  std::string pose_directory;   // empty: the session directory
  bool raw_frames = true;       // false: poses and events only (no replay possible)
};

struct RecorderStatus {
  std::string state = "idle";   // idle | recording | stopped | stopped_disk_full | stopped_error
  std::string message;          // human-readable, e.g. why it stopped
  std::string name, directory;
  uint64_t frame_sets_written = 0, poses_written = 0, frame_sets_dropped = 0;
  uint64_t bytes_written = 0;
  uint32_t chunks = 0;
  double seconds = 0;
  double free_mb = -1;          // free space of the recording file system
};

// Free space (MiB) of the file system holding `path`, -1 when unknown.
double FreeSpaceMb(const std::string& path);
// Session names: letters, digits, '-', '_', '.', 1..100 characters, not starting with '.'.
bool IsValidSessionName(const std::string& name, std::string* error);

class SessionRecorder {
 public:
  SessionRecorder() = default;
  ~SessionRecorder();

  // Creates <base>/<name>/ and its files, writes the background frame sets,
  // and starts the writer thread. `session_info` goes into session.json
  // (cameras, fps, config text...). False with *error (name taken, disk full...).
  bool Start(const std::string& name, const RecorderOptions& options, const nlohmann::json& session_info,
             const SkeletonInfo& skeleton, double fps, const std::vector<FrameSetPtr>& background_sets,
             std::string* error);
  bool recording() const { return recording_.load(); }
  // Non-blocking; drops (counted) when the writer is behind: returns false
  // then (true when queued, or when this session keeps no raw frames).
  bool AddFrameSet(const FrameSetPtr& set);
  void AddPose(const PoseSample& pose);
  // A pipeline event for replay: {"event": "tracker_reset", "frame": N} ...
  void AddEvent(const nlohmann::json& event);
  // Flushes, closes every file, writes the summary and the BVH. Safe to call when idle.
  RecorderStatus Stop(const std::string& reason = "stopped by request");
  RecorderStatus status() const;
  // Files written by the last session (after Stop()).
  std::vector<std::string> last_files() const;

 private:
  struct Item {
    enum Kind { kFrameSet, kPose, kEvent } kind;
    FrameSetPtr set;
    PoseSample pose;
    nlohmann::json event;
  };
  void Run();
  bool FlushChunks(bool force);  // false when the recording had to stop
  void Finish(const std::string& state, const std::string& message);

  RecorderOptions options_;     // written by Start() under mutex_; the writer thread reads it unlocked
  std::mutex control_mutex_;    // serialises Start() and Stop()
  std::atomic<bool> recording_{false};
  std::atomic<bool> stop_requested_{false};
  std::thread thread_;
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<Item> queue_;
  int queued_sets_ = 0;
  RecorderStatus status_;
  std::vector<std::string> files_;
  nlohmann::json info_;
  // Writer-thread state.
  ChunkWriter frames_, track_;
  int frames_in_chunk_ = 0, poses_in_chunk_ = 0;
  PoseFileWriter pose_files_;
  int64_t start_ns_ = 0;
  uint64_t first_frame_ = 0, last_frame_ = 0;
};

// Reads a session for replay.
class SessionReader {
 public:
  bool Open(const std::string& directory, std::string* error);
  const nlohmann::json& info() const { return info_; }  // session.json
  // The background frame sets in force at the start of the recording.
  const std::vector<FrameSetPtr>& background_sets() const { return background_; }
  // The live poses by frame number.
  const std::map<uint64_t, PoseSample>& poses() const { return poses_; }
  // Events of track.ctrk in file order.
  const std::vector<nlohmann::json>& events() const { return events_; }
  // The next acquired frame set in frames.ctrk; false at the end (or at a
  // damaged chunk: stop_reason() then says where).
  bool Next(FrameSetPtr* set);
  std::string stop_reason() const;
  // Counts for a summary.
  uint64_t frame_sets_read() const { return sets_read_; }
  uint32_t track_chunks() const { return track_chunks_; }
  const std::string& track_stop_reason() const { return track_stop_reason_; }

 private:
  std::string dir_;
  nlohmann::json info_;
  ChunkReader frames_;
  std::vector<ChunkReader::Record> pending_;
  std::size_t pending_index_ = 0;
  std::vector<FrameSetPtr> background_;
  std::vector<FrameSetPtr> lookahead_;
  std::map<uint64_t, PoseSample> poses_;
  std::vector<nlohmann::json> events_;
  uint64_t sets_read_ = 0;
  uint32_t track_chunks_ = 0;
  std::string track_stop_reason_;
  bool LoadNext(FrameSetPtr* set, bool* is_background);
};

}  // namespace conetrack::daemon
