// Rig files: loading, saving, converting and validating camera rigs.
//
// Purpose: the one entry point through which the tracker, the daemon and the
// `conetrack calib` command read and write calibrations. Formats (chosen by
// the file extension, or by the content when the extension says nothing):
//
//  * conetrack rig file, JSON (.json): the native format, human-readable.
//      { "format": "conetrack-rig", "version": 1, "units": "metres",
//        "world_frame": "...",
//        "provenance": {"date": "...", "board": "...", "rms_px": 0.2, "notes": "..."},
//        "cameras": [ { "name": "cam0", "width": 800, "height": 600,
//            "intrinsics": {"fx":..,"fy":..,"cx":..,"cy":..,"skew":0,
//                           "distortion": [k1,k2,p1,p2,k3,k4,k5,k6]},   // 4, 5 or 8 values
//            "cam_from_world": {"rotation": [[r00,r01,r02],[..],[..]],  // row-major 3x3
//                               "translation_m": [tx,ty,tz]},
//            "center_in_world_m": [..] } ] }                          // optional, checked
//    "units" must be "metres" (also "meters", "m"); other units are refused
//    with an error naming the field.
//  * OpenCV FileStorage (.xml, .yml, .yaml), one camera per file as in the
//    Utrecht data: CameraMatrix (3x3), DistortionCoeffs (4, 5, 8 values),
//    Rotation (Rodrigues 3x1 or a 3x3 matrix, world to camera), Translation
//    (3x1, MILLIMETRES unless a TranslationUnits string says "m"), and
//    optionally ImageWidth / ImageHeight (also image_width / image_height as
//    written by OpenCV's calibration sample). When the size is absent, the
//    size of a video (*.avi, *.mp4, *.mkv, *.mov) in the same folder is used,
//    else loading fails naming the missing field.
//    A multi-camera FileStorage has a sequence "Cameras" of such maps, each
//    with a "Name".
//  * Pose2Sim / anipose Calib.toml (.toml): one [table] per camera with name,
//    size [w, h], matrix (3x3), distortions (4, 5 or 8 values), rotation
//    (Rodrigues, world to camera), translation (METRES, as Pose2Sim writes).
//    Tables without "matrix" (e.g. [metadata]) are not cameras; [metadata]
//    error is read as the RMS.
//
// A list of per-camera files (e.g. the four utrecht camN/config.xml) loads
// into one rig; a camera file called config.xml is named after its folder.
//
// Units: metres everywhere in memory (Camera::cam_from_world); conversions
// happen only here. Errors: every loading error is a RigFileError whose
// message names the file and the field ("rig.json: cameras[1] (cam1):
// intrinsics.fx: focal length must be positive, got -500").
// Thread-safety: free functions without shared state.
#pragma once

#include <stdexcept>
#include <string>
#include <vector>

#include "calib/camera.h"

namespace conetrack::calib {

class RigFileError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

enum class RigFormat { kAuto, kJson, kOpenCv, kToml };

// Loads a rig; throws RigFileError on any malformed or inconsistent content
// (the loaded rig always passes ValidateRig).
Rig LoadRig(const std::string& path, RigFormat format = RigFormat::kAuto);
// Loads and concatenates several files (camera names must stay unique).
Rig LoadRig(const std::vector<std::string>& paths);
// Non-throwing variant; returns false with *error set.
bool TryLoadRig(const std::string& path, Rig* rig, std::string* error);

// Writes `rig` to `path` in the format its extension selects (.json, .xml,
// .yml/.yaml, .toml). An OpenCV file with one camera uses the single-camera
// (Utrecht) layout, with several cameras the "Cameras" sequence. Throws
// RigFileError when the file cannot be written or the rig is invalid.
void SaveRig(const Rig& rig, const std::string& path, RigFormat format = RigFormat::kAuto);
// Writes one OpenCV XML per camera: <directory>/<camera name>/config.xml.
// Returns the paths written.
std::vector<std::string> SaveRigAsOpenCvFolders(const Rig& rig, const std::string& directory);

// Checks that every camera is usable: at least one camera, unique non-empty
// names, positive image size, finite positive focal lengths, finite principal
// point, skew and distortion, a rotation orthonormal to 1e-6 with det +1,
// a finite translation. On failure returns false and names the camera and
// the field in *error.
bool ValidateRig(const Rig& rig, std::string* error);

// Plausibility warnings for `conetrack calib check` (not errors): principal
// point far from the centre, fx/fy ratio, strong distortion, cameras closer
// than 10 cm, centres farther than 100 m (a millimetre file read as metres?).
std::vector<std::string> RigWarnings(const Rig& rig);

// Detects the format from the extension, then the content.
RigFormat DetectRigFormat(const std::string& path);

}  // namespace conetrack::calib
