// MakeRingRig: the default synthetic studio rig of conetrack.
//
// Purpose: a plausible, fully known rig for simulation, rendering and tests
// (the tracker's synthetic six-camera rig, the calibration tests).
//
// World frame: right-handed, Z up, metres, origin on the floor at the centre
// of the capture volume. Cameras stand on a horizontal circle of radius
// `radius_m` at height `height_m`, evenly spaced in azimuth (camera i at
// azimuth 2*pi*i/num_cameras, camera 0 on the +X axis), and look at the point
// (0, 0, look_at_height_m). Camera frames follow OpenCV (x right, y down,
// z forward); image rows point towards the floor (no roll).
//
// Intrinsics: square pixels (fx = fy) from the horizontal field of view,
// principal point at the image centre ((w-1)/2, (h-1)/2), no skew,
// `distortion` in OpenCV order (k1 k2 p1 p2 k3 k4 k5 k6; all zero by default).
//
// With the defaults (6 cameras, 5 m radius, 2.5 m high, 800x600, 70 deg
// horizontal field of view) a 1.8 m person standing anywhere in a 3 m x 3 m
// volume centred on the origin is entirely inside every image (checked by
// synthetic_rig_test.cc).
//
// Camera names are "cam0" .. "cam{N-1}".
// Thread-safety: a pure function.
#pragma once

#include <array>

#include "calib/camera.h"

namespace conetrack::calib {

Rig MakeRingRig(int num_cameras = 6, double radius_m = 5.0, double height_m = 2.5,
                int width = 800, int height = 600, double horizontal_fov_deg = 70.0,
                const std::array<double, 8>& distortion = {}, double look_at_height_m = 0.8);

// cam_from_world of a camera at `center_in_world` looking at `target_in_world`
// with image rows pointing along -Z (world up is up in the image). Requires
// the viewing direction not to be vertical.
Eigen::Isometry3d LookAt(const Eigen::Vector3d& center_in_world,
                         const Eigen::Vector3d& target_in_world,
                         const Eigen::Vector3d& up_in_world = Eigen::Vector3d::UnitZ());

}  // namespace conetrack::calib
