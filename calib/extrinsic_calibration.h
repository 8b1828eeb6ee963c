// Extrinsic calibration of N cameras from a board seen by several of them
// at once, and alignment of a rig to a reference rig.
//
// Purpose: the studio's multi-camera calibration. Input: each camera's
// intrinsics and, per camera, the board detections of synchronised videos
// (matched by frame index). Output: a Rig in a world frame defined by one
// board placement.
//
// Method:
//  1. Per view, the board pose cam_from_board by PnP (IPPE + LM).
//  2. Initialisation from pairs: cameras are placed one at a time, the camera
//     with the most co-observed frames with the already placed ones first.
//     Every co-observed frame gives a candidate pose of the new camera; a
//     plain checkerboard's corner order is only known up to the symmetries of
//     its grid (a half turn on symmetric boards), so each symmetry gives a
//     candidate too; candidates that put the two cameras on opposite sides
//     of the board are discarded. The candidate with the most support (within 3 degrees and 5 % of
//     the camera-board distance) wins; its supporters are averaged (chordal
//     mean of rotations).
//  3. Board poses world_from_board per frame from the best view; every other
//     view of that frame gets the grid symmetry that reprojects best.
//  4. One global bundle adjustment (Ceres, Huber loss) over all camera poses
//     (one camera fixed for the gauge) and all board poses, the intrinsics
//     (fx, fy, cx, cy, k1, k2, p1, p2 and k3 if used) optionally refined,
//     minimising the pixel reprojection error of every corner.
//  5. World frame: origin at corner `origin_corner` of the board in frame
//     `world_frame_index`, X along its columns, Y along its rows, Z its normal,
//     flipped (half turn about X) when z_up and the cameras are below it.
// Cameras never seen together with the others are reported in
// `disconnected` (with the reason) and left out of the rig, never dropped
// silently.
//
// Units: metres (board square size sets the scale), pixels for errors.
// Thread-safety: reentrant free functions.
#pragma once

#include <Eigen/Geometry>
#include <functional>
#include <string>
#include <vector>

#include "calib/board.h"
#include "calib/camera.h"

namespace conetrack::calib {

struct ExtrinsicOptions {
  bool refine_intrinsics = false;
  int world_frame_index = -1;   // frame whose board defines the world; -1: the frame seen by most cameras
  int origin_corner = 0;        // corner id at the world origin (in that board's detected order)
  bool z_up = true;             // world Z towards the cameras (board on the floor)
  double huber_px = 2.0;
  int min_corners = 6;          // views with fewer corners are ignored
  double max_view_rms_px = 5.0; // views whose PnP fit is worse are ignored (bad detections)
  int max_iterations = 200;
  std::function<void(const std::string&)> progress;  // optional progress messages
  // Optional reference rig (cameras matched by name) used only to choose
  // between corner orders that the images cannot tell apart.
  const Rig* reference = nullptr;
};

struct ExtrinsicViewError {
  int camera = -1;     // index into the input cameras
  int frame = -1;
  int num_corners = 0;
  double rms_px = 0;
  int symmetry = 0;    // grid symmetry applied to the detected order (0 = as detected)
};

struct ExtrinsicResult {
  bool ok = false;
  std::string error;
  Rig rig;                              // calibrated cameras (input order, disconnected ones left out)
  std::vector<int> rig_index;           // per input camera: index in rig.cameras or -1
  double rms_px = -1;                   // over all corners used
  double initial_rms_px = -1;           // before bundle adjustment
  std::vector<double> camera_rms_px;    // per input camera (-1 if not calibrated)
  std::vector<int> camera_views;        // per input camera: views used
  std::vector<ExtrinsicViewError> views;
  std::vector<int> board_frames;        // frames with a board pose
  std::vector<Eigen::Isometry3d> world_from_board;  // per board_frames entry
  int world_frame_index = -1;
  std::vector<std::string> disconnected;  // "camN: reason"
  std::vector<std::string> warnings;
  int iterations = 0;
};

// cameras: intrinsics (their cam_from_world is ignored); detections[c]: the
// views of camera c (frame_index must be set; one view per camera and frame).
ExtrinsicResult CalibrateExtrinsics(const std::vector<Camera>& cameras, const BoardSpec& board,
                                    const std::vector<std::vector<BoardDetection>>& detections,
                                    const ExtrinsicOptions& options = {});

// Rigid (or similarity, with_scale) transform world_ref_from_world that maps
// the camera centres of `rig` onto those of the cameras with the same names
// in `reference` (Umeyama), applied to `rig`. Needs 3 common cameras, or 2
// (then the optical axes are used as well). Returns false with *error set.
struct AlignmentReport {
  double scale = 1;
  Eigen::Isometry3d ref_from_rig = Eigen::Isometry3d::Identity();
  double rms_center_m = 0;        // residual centre distance after alignment
  std::vector<std::string> common;
};
bool AlignRigToReference(Rig* rig, const Rig& reference, bool with_scale, AlignmentReport* report,
                         std::string* error);

// Symmetries of the board's corner grid that a detection may be off by: for
// each, the id permutation and the rigid map F with
// CornerInBoard(perm[k]) = F * CornerInBoard(k). Index 0 is the identity;
// checkerboards add the half turn (DetectBoard fixes the handedness, and the
// colours fix the half turn only on boards that are not half-turn
// symmetric). ChArUco boards have only the identity.
struct GridSymmetry {
  std::vector<int> perm;
  Eigen::Isometry3d F = Eigen::Isometry3d::Identity();
};
std::vector<GridSymmetry> BoardSymmetries(const BoardSpec& board);

}  // namespace conetrack::calib
