// Calibration boards: specification, 3D corner layout, detection in images,
// and synthetic rendering through a known camera (for tests).
//
// Board frame: origin at inner corner 0, X along the columns (corner index
// i = 0..cols-1), Y along the rows (j = 0..rows-1), Z = X x Y pointing away
// from the camera that sees the printed side (so a board lying on the floor
// has Z down), metres. Corner id k = j * cols + i sits at
// (i * square, j * square, 0). Detected checkerboard corners are put in this
// canonical order: handedness from the image, and the square diagonally
// before corner 0 dark (every square (a, b), a + b even, of the
// (cols+1) x (rows+1) squares is dark).
//
// Specs (COLSxROWS always counts INNER corners, as the command line does):
//   checkerboard:COLSxROWS:SQUARE_MM
//   charuco:COLSxROWS:SQUARE_MM:MARKER_MM[:DICT]   (DICT like 4X4_50, 5X5_100,
//     6X6_250, default 4X4_50; the board has (COLS+1) x (ROWS+1) squares as
//     drawn by cv::aruco::CharucoBoard)
// A checkerboard whose square count is odd in both directions (even inner
// corners in both, or odd in both) looks the same after a half turn: its
// corner order is ambiguous, which the extrinsic calibration resolves.
//
// Thread-safety: BoardSpec is a value; DetectBoard is reentrant.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "calib/camera.h"

namespace conetrack::calib {

struct BoardSpec {
  enum class Type { kCheckerboard, kCharuco };
  Type type = Type::kCheckerboard;
  int cols = 0, rows = 0;    // inner corners
  double square_m = 0;       // square side
  double marker_m = 0;       // ChArUco marker side
  std::string dictionary;    // ChArUco dictionary name, e.g. "4X4_50"

  int NumCorners() const { return cols * rows; }
  // Corner positions in the board frame (metres), indexed by corner id.
  std::vector<Eigen::Vector3d> CornersInBoard() const;
  Eigen::Vector3d CornerInBoard(int id) const;
  // True when a half turn maps the corner grid onto itself and the detector
  // cannot tell the two orders apart (plain checkerboards only).
  bool IsHalfTurnAmbiguous() const;
  // Id of the corner that a half turn moves corner `id` to.
  int HalfTurnId(int id) const { return NumCorners() - 1 - id; }
  std::string ToString() const;  // back to the spec syntax
};

// Parses a spec; on failure returns false with a message naming the part.
bool ParseBoardSpec(const std::string& spec, BoardSpec* board, std::string* error);

// Whether this build can detect ChArUco boards (OpenCV's aruco module).
bool HaveCharuco();

// One detected board in one image.
struct BoardDetection {
  std::vector<int> ids;                  // corner ids (see BoardSpec)
  std::vector<Eigen::Vector2d> pixels;   // sub-pixel corner positions
  int frame_index = -1;                  // frame in a video, or image index
  std::string source;                    // file the image came from
  double edge_width_px = -1;             // blur measure (OpenCV sharpness), < 0 if unknown
};

struct DetectOptions {
  // Upscale small images (factor applied before detection, corners scaled back).
  double upscale = 1.0;
  bool fast_check = true;  // quick reject of frames without a board (videos)
  // Try OpenCV's sector-based detector (findChessboardCornersSB) when the
  // classic one fails; slower, more robust to blur and perspective.
  bool try_sector_detector = true;
  // Use only the sector-based detector (findChessboardCornersSB, with
  // CALIB_CB_ACCURACY: already sub-pixel). On images where the classic
  // detector fails (small or oblique boards), the classic one can take tens
  // of seconds per image before giving up, while the sector detector takes
  // about a second on 800x600 (measured on renders of calib tests, 2 cores).
  bool sector_only = false;
  // ChArUco: minimum fraction of corners for a view to count (partial views).
  double min_charuco_fraction = 0.5;
};

// Detects the board. Returns nullopt when not found. Checkerboard corners
// are refined with cv::cornerSubPix using a window sized to the corner spacing.
std::optional<BoardDetection> DetectBoard(const cv::Mat& image, const BoardSpec& board,
                                          const DetectOptions& options = {});

// Renders an 8-bit grey image of the board seen by `camera` (distortion
// included), board at `cam_from_board`, on a mid-grey background with a white
// margin of one square around the pattern. Pixels are 4x4 supersampled.
// ChArUco boards render the chessboard and the markers (needs HaveCharuco()).
cv::Mat RenderBoard(const Camera& camera, const BoardSpec& board, const Eigen::Isometry3d& cam_from_board,
                    int supersample = 4);

// Projects the board corners (all of them, also those outside the image).
std::vector<Eigen::Vector2d> ProjectBoardCorners(const Camera& camera, const BoardSpec& board,
                                                 const Eigen::Isometry3d& cam_from_board);

}  // namespace conetrack::calib
