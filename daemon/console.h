// Console output of conetrackd and `conetrack replay`: one status line per
// second, a sample of the pose stream, the closing summary (throughput,
// latency, stage costs, accuracy against the simulation, files written).
// Thread-safety: pure formatting functions.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace conetrack::daemon {

// "[  3.0 s] running | in 30.0 fps out 29.9 fps | dropped 0 sets 0 frames | ..."
std::string FormatStatusLine(const nlohmann::json& status);
// A pose line shortened for a terminal: its fields with the long arrays elided.
std::string FormatPoseSample(const std::string& pose_line, std::size_t max_chars = 400);
// Multi-line summary of a finished run.
std::string FormatSummary(const nlohmann::json& status, const std::vector<std::string>& files);

}  // namespace conetrack::daemon
