// Test helper: the Utrecht four-camera sequence (../shared/data/utrecht, see its
// README) as inputs of a `track` session, for the tests that run the real footage.
// The data is found through CONETRACK_DATA (set by conetrack_test); it is never
// copied into the repository.
#pragma once

#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include "calib/rig_io.h"
#include "tracker/track_report.h"

namespace conetrack::tracker::testing {

// The utrecht/ folder under CONETRACK_DATA, or "" when the data is absent (the caller skips).
inline std::string UtrechtDir() {
  const char* data = std::getenv("CONETRACK_DATA");
  const std::string dir = data ? std::string(data) + "/utrecht" : "";
  return !dir.empty() && std::filesystem::exists(dir + "/cam1/video.avi") ? dir : "";
}

// Adds the four cameras' videos and backgrounds to *o and sets its rig: the shipped calibration (config.xml),
// rotated to a z-up world as `conetrack track` does.
inline void AddUtrechtInputs(const std::string& dir, TrackSessionOptions* o) {
  std::vector<std::string> calibs;
  for (int c = 1; c <= 4; ++c) {
    const std::string cam = dir + "/cam" + std::to_string(c);
    o->videos.push_back(cam + "/video.avi");
    o->backgrounds.push_back(cam + "/background.avi");
    calibs.push_back(cam + "/config.xml");
  }
  const calib::Rig rig = calib::LoadRig(calibs);
  o->rig = RigInZUpWorld(rig, ZUpFromWorld(DetectWorldUp(rig)));
}

}  // namespace conetrack::tracker::testing
