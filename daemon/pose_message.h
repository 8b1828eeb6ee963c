// Pose stream messages (protocol version 1): one JSON object per line.
//
// Purpose: the data of one tracked frame set (PoseSample) and its encoding as
// the pose stream's newline-delimited JSON (daemon/README.md documents every
// field). Encoding is hand-written (no allocation beyond the output string,
// ~40 us for the 19-part model) and decoded by any JSON library; Decode() here
// uses nlohmann::json and exists for the tests and `conetrack ctl stream`.
//
// Units and frames: metres, radians, world frame of the rig calibration (Z up
// for the simulated rig). Part poses are world_from_part as a unit quaternion
// (w, x, y, z) and a translation; joint centres are part-frame origins in world.
// Times: trigger_time_ns and output_time_ns are CLOCK_MONOTONIC nanoseconds of
// the daemon host (drivers::HostNowNs()).
// Thread-safety: plain values and pure functions.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace conetrack::daemon {

constexpr int kPoseProtocolVersion = 1;

// Per-frame tracker status.
enum class TrackStatus { kTracking, kLost, kReinitialising, kNoData, kInitialising };
const char* TrackStatusName(TrackStatus s);
bool ParseTrackStatus(const std::string& name, TrackStatus* s);

struct PartPose {
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();  // world_from_part
  Eigen::Vector3d translation_m = Eigen::Vector3d::Zero();       // part origin in world
};

// Drop counters since start, carried in every message so that drops are loud.
struct DropCounters {
  uint64_t camera_frames = 0;   // frames lost by drivers / incomplete frame sets' missing frames
  uint64_t frame_sets = 0;      // whole frame sets dropped by the pipeline (overload)
  uint64_t recording = 0;       // frame sets the recorder could not keep
};

struct PoseSample {
  uint64_t frame = 0;             // frame set number (0-based, increasing, gaps = drops)
  int64_t trigger = -1;           // trigger pulse number, -1 unknown
  int64_t trigger_time_ns = 0;    // host clock of the trigger (or first frame's reception)
  int64_t output_time_ns = 0;     // host clock when the pose was published
  TrackStatus status = TrackStatus::kNoData;
  int cameras_used = 0;           // cameras with a usable silhouette
  int cameras_total = 0;
  double rms_px = 0;              // chamfer fit RMS, pixels
  int iterations = 0;             // solver iterations
  std::vector<double> params;     // the 54 parameters (root rotation vector, root position, joint angles)
  std::vector<PartPose> parts;    // world_from_part, in the hello message's part order
  std::vector<Eigen::Vector3d> joints_m;  // joint centres in world, metres (hello order)
  DropCounters drops;
  double ground_truth_error_mm = -1;  // mean joint-centre error vs simulation; <0 when unknown
};

// The first line every client receives: protocol version, part and joint
// names (the order of `parts` and `joints` in pose messages), parameter names.
std::string EncodeHello(const std::vector<std::string>& part_names, const std::vector<int>& part_parents,
                        const std::vector<std::string>& param_names, int num_cameras, double fps);
// One pose line, '\n'-terminated.
std::string EncodePose(const PoseSample& s);
// The last line on a clean stop.
std::string EncodeBye(const std::string& reason);

// Parses a pose line back. False (with *error naming the field) if malformed.
bool DecodePose(const std::string& line, PoseSample* s, std::string* error);

}  // namespace conetrack::daemon
