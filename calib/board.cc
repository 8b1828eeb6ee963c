#include "calib/board.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#ifdef CONETRACK_HAVE_ARUCO
#include <opencv2/aruco.hpp>
#include <opencv2/aruco/charuco.hpp>
#endif

namespace conetrack::calib {

std::vector<Eigen::Vector3d> BoardSpec::CornersInBoard() const {
  std::vector<Eigen::Vector3d> out;
  out.reserve(NumCorners());
  for (int id = 0; id < NumCorners(); ++id) out.push_back(CornerInBoard(id));
  return out;
}

Eigen::Vector3d BoardSpec::CornerInBoard(int id) const {
  assert(id >= 0 && id < NumCorners());
  return Eigen::Vector3d((id % cols) * square_m, (id / cols) * square_m, 0.0);
}

bool BoardSpec::IsHalfTurnAmbiguous() const {
  // A half turn maps the square colouring onto itself when the number of
  // squares is odd in both directions or even in both: (cols+1)+(rows+1) even.
  return type == Type::kCheckerboard && ((cols + rows) % 2 == 0);
}

std::string BoardSpec::ToString() const {
  std::ostringstream ss;
  ss << (type == Type::kCheckerboard ? "checkerboard:" : "charuco:") << cols << "x" << rows << ":" << square_m * 1000;
  if (type == Type::kCharuco) ss << ":" << marker_m * 1000 << ":" << dictionary;
  return ss.str();
}

bool ParseBoardSpec(const std::string& spec, BoardSpec* board, std::string* error) {
  std::vector<std::string> parts;
  std::stringstream ss(spec);
  for (std::string p; std::getline(ss, p, ':');) parts.push_back(p);
  auto fail = [&](const std::string& m) {
    *error = "board spec '" + spec + "': " + m +
             " (expected checkerboard:COLSxROWS:SQUARE_MM or charuco:COLSxROWS:SQUARE_MM:MARKER_MM[:DICT], "
             "COLSxROWS counting inner corners)";
    return false;
  };
  if (parts.empty()) return fail("empty");
  BoardSpec b;
  if (parts[0] == "checkerboard" || parts[0] == "chessboard") {
    b.type = BoardSpec::Type::kCheckerboard;
    if (parts.size() != 3) return fail("a checkerboard spec has 3 parts");
  } else if (parts[0] == "charuco") {
    b.type = BoardSpec::Type::kCharuco;
    if (parts.size() != 4 && parts.size() != 5) return fail("a charuco spec has 4 or 5 parts");
  } else {
    return fail("unknown board type '" + parts[0] + "'");
  }
  const size_t x = parts[1].find_first_of("xX");
  if (x == std::string::npos) return fail("size '" + parts[1] + "' is not COLSxROWS");
  try {
    size_t used = 0;
    b.cols = std::stoi(parts[1].substr(0, x), &used);
    if (used != x) return fail("bad column count");
    const std::string r = parts[1].substr(x + 1);
    b.rows = std::stoi(r, &used);
    if (used != r.size()) return fail("bad row count");
    b.square_m = std::stod(parts[2], &used) / 1000.0;
    if (used != parts[2].size()) return fail("bad square size '" + parts[2] + "'");
    if (b.type == BoardSpec::Type::kCharuco) {
      b.marker_m = std::stod(parts[3], &used) / 1000.0;
      if (used != parts[3].size()) return fail("bad marker size '" + parts[3] + "'");
      b.dictionary = parts.size() == 5 ? parts[4] : "4X4_50";
    }
  } catch (const std::exception&) {
    return fail("a number does not parse");
  }
  if (b.cols < 2 || b.rows < 2) return fail("need at least 2x2 inner corners");
  if (b.square_m <= 0) return fail("square size must be positive (millimetres)");
  if (b.type == BoardSpec::Type::kCharuco) {
    if (b.marker_m <= 0 || b.marker_m >= b.square_m) return fail("marker size must be positive and smaller than the square");
    static const char* kDicts[] = {"4X4_50", "4X4_100", "4X4_250", "4X4_1000", "5X5_50",  "5X5_100",
                                   "5X5_250", "5X5_1000", "6X6_50", "6X6_100",  "6X6_250", "6X6_1000",
                                   "7X7_50",  "7X7_100", "7X7_250", "7X7_1000"};
    if (std::find(std::begin(kDicts), std::end(kDicts), b.dictionary) == std::end(kDicts))
      return fail("unknown ArUco dictionary '" + b.dictionary + "' (use e.g. 4X4_50, 5X5_100, 6X6_250)");
  }
  *board = b;
  return true;
}

bool HaveCharuco() {
#ifdef CONETRACK_HAVE_ARUCO
  return true;
#else
  return false;
#endif
}

#ifdef CONETRACK_HAVE_ARUCO
namespace {
int DictionaryId(const std::string& name) {
  static const std::pair<const char*, int> kIds[] = {
      {"4X4_50", cv::aruco::DICT_4X4_50},     {"4X4_100", cv::aruco::DICT_4X4_100},
      {"4X4_250", cv::aruco::DICT_4X4_250},   {"4X4_1000", cv::aruco::DICT_4X4_1000},
      {"5X5_50", cv::aruco::DICT_5X5_50},     {"5X5_100", cv::aruco::DICT_5X5_100},
      {"5X5_250", cv::aruco::DICT_5X5_250},   {"5X5_1000", cv::aruco::DICT_5X5_1000},
      {"6X6_50", cv::aruco::DICT_6X6_50},     {"6X6_100", cv::aruco::DICT_6X6_100},
      {"6X6_250", cv::aruco::DICT_6X6_250},   {"6X6_1000", cv::aruco::DICT_6X6_1000},
      {"7X7_50", cv::aruco::DICT_7X7_50},     {"7X7_100", cv::aruco::DICT_7X7_100},
      {"7X7_250", cv::aruco::DICT_7X7_250},   {"7X7_1000", cv::aruco::DICT_7X7_1000}};
  for (const auto& [n, id] : kIds)
    if (name == n) return id;
  return cv::aruco::DICT_4X4_50;
}
cv::Ptr<cv::aruco::CharucoBoard> MakeCharuco(const BoardSpec& b) {
  return cv::aruco::CharucoBoard::create(b.cols + 1, b.rows + 1, static_cast<float>(b.square_m),
                                         static_cast<float>(b.marker_m),
                                         cv::aruco::getPredefinedDictionary(DictionaryId(b.dictionary)));
}
}  // namespace
#endif

namespace {

double MedianCornerSpacing(const std::vector<cv::Point2f>& c, int cols) {
  std::vector<double> d;
  for (size_t k = 0; k + 1 < c.size(); ++k)
    if ((k + 1) % cols != 0) d.push_back(cv::norm(c[k + 1] - c[k]));
  if (d.empty()) return 10;
  std::nth_element(d.begin(), d.begin() + d.size() / 2, d.end());
  return d[d.size() / 2];
}

// Puts detected checkerboard corners in the canonical order of board.h:
// handedness first (board X x Y points away from the camera: in image
// coordinates, x right and y down, the column direction turned towards the
// row direction is positive), then colour (the square diagonally before
// corner 0, and every square (a, b) with a + b even, is dark). Colour cannot
// tell a half turn apart on boards that look the same after one
// (BoardSpec::IsHalfTurnAmbiguous); those keep the detector's choice.
void CanonicalizeCheckerboardOrder(const cv::Mat& gray, const BoardSpec& board, std::vector<cv::Point2f>* corners) {
  const int cols = board.cols, rows = board.rows;
  auto at = [&](int i, int j) -> cv::Point2f& { return (*corners)[j * cols + i]; };
  const cv::Point2f di = at(cols - 1, 0) - at(0, 0), dj = at(0, rows - 1) - at(0, 0);
  if (di.x * dj.y - di.y * dj.x < 0) {
    // Mirror: reverse each row.
    for (int j = 0; j < rows; ++j)
      for (int i = 0; i < cols / 2; ++i) std::swap(at(i, j), at(cols - 1 - i, j));
  }
  if (board.IsHalfTurnAmbiguous()) return;
  std::vector<cv::Point2f> grid, img;
  for (int j = 0; j < rows; ++j)
    for (int i = 0; i < cols; ++i) grid.emplace_back(static_cast<float>(i), static_cast<float>(j)), img.push_back(at(i, j));
  const cv::Mat H = cv::findHomography(grid, img, 0);
  if (H.empty()) return;
  std::vector<cv::Point2f> centers, centers_img;
  std::vector<int> sign;
  for (int b = 0; b <= rows; ++b)
    for (int a = 0; a <= cols; ++a) {
      centers.emplace_back(a - 0.5f, b - 0.5f);
      sign.push_back((a + b) % 2 == 0 ? 1 : -1);
    }
  cv::perspectiveTransform(centers, centers_img, H);
  double score = 0;  // > 0 when the "dark" squares are bright
  for (size_t k = 0; k < centers_img.size(); ++k) {
    const int u = static_cast<int>(std::lround(centers_img[k].x)), v = static_cast<int>(std::lround(centers_img[k].y));
    if (u < 1 || v < 1 || u >= gray.cols - 1 || v >= gray.rows - 1) continue;
    double sum = 0;
    for (int dv = -1; dv <= 1; ++dv)
      for (int du = -1; du <= 1; ++du) sum += gray.at<uint8_t>(v + dv, u + du);
    score += sign[k] * sum;
  }
  if (score > 0) std::reverse(corners->begin(), corners->end());  // half turn
}

}  // namespace

std::optional<BoardDetection> DetectBoard(const cv::Mat& image, const BoardSpec& board, const DetectOptions& options) {
  cv::Mat gray;
  if (image.channels() == 3) cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
  else if (image.channels() == 4) cv::cvtColor(image, gray, cv::COLOR_BGRA2GRAY);
  else gray = image;
  if (gray.depth() != CV_8U) gray.convertTo(gray, CV_8U);
  cv::Mat work = gray;
  const double s = options.upscale > 0 ? options.upscale : 1.0;
  if (s != 1.0) cv::resize(gray, work, cv::Size(), s, s, cv::INTER_CUBIC);
  BoardDetection det;
  if (board.type == BoardSpec::Type::kCheckerboard) {
    const cv::Size pattern(board.cols, board.rows);
    std::vector<cv::Point2f> corners;
    int flags = cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE;
    if (options.fast_check) flags |= cv::CALIB_CB_FAST_CHECK;
    bool found = false;
    if (options.sector_only) {
      found = cv::findChessboardCornersSB(work, pattern, corners, cv::CALIB_CB_EXHAUSTIVE | cv::CALIB_CB_ACCURACY);
    } else {
      found = cv::findChessboardCorners(work, pattern, corners, flags);
      if (found) {
        const double spacing = MedianCornerSpacing(corners, board.cols);
        const int win = std::clamp(static_cast<int>(std::lround(spacing * 0.4)), 2, 11);
        cv::cornerSubPix(work, corners, cv::Size(win, win), cv::Size(-1, -1),
                         cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 50, 0.001));
      } else if (options.try_sector_detector) {
        found = cv::findChessboardCornersSB(work, pattern, corners, cv::CALIB_CB_EXHAUSTIVE | cv::CALIB_CB_ACCURACY);
      }
    }
    if (!found || static_cast<int>(corners.size()) != board.NumCorners()) return std::nullopt;
    CanonicalizeCheckerboardOrder(work, board, &corners);
    try {
      // OpenCV returns 9999 when the board is too small to measure: unknown, not blurred.
      const double w = cv::estimateChessboardSharpness(work, pattern, corners)[0];
      det.edge_width_px = w >= 9999 ? -1 : w / s;
    } catch (const cv::Exception&) {
      det.edge_width_px = -1;
    }
    for (int k = 0; k < board.NumCorners(); ++k) {
      det.ids.push_back(k);
      det.pixels.emplace_back((corners[k].x + 0.5) / s - 0.5, (corners[k].y + 0.5) / s - 0.5);
    }
    return det;
  }
#ifdef CONETRACK_HAVE_ARUCO
  auto cb = MakeCharuco(board);
  std::vector<std::vector<cv::Point2f>> marker_corners;
  std::vector<int> marker_ids;
  cv::aruco::detectMarkers(work, cb->dictionary, marker_corners, marker_ids);
  if (marker_ids.empty()) return std::nullopt;
  std::vector<cv::Point2f> cc;
  std::vector<int> cids;
  cv::aruco::interpolateCornersCharuco(marker_corners, marker_ids, work, cb, cc, cids);
  const int need = std::max(4, static_cast<int>(std::ceil(options.min_charuco_fraction * board.NumCorners())));
  if (static_cast<int>(cids.size()) < need) return std::nullopt;
  {
    // Re-refine the saddle points with a window sized to the marker scale
    // (the interpolation's own refinement is biased by about half a pixel).
    double spacing = 1e9;
    for (const auto& mc : marker_corners) spacing = std::min(spacing, cv::norm(mc[1] - mc[0]));
    spacing *= board.square_m / board.marker_m;
    // Half window: the gap between a corner and the nearest marker.
    const double gap = spacing * (board.square_m - board.marker_m) / (2 * board.square_m);
    const int win = std::clamp(static_cast<int>(std::lround(gap)), 2, 11);
    cv::cornerSubPix(work, cc, cv::Size(win, win), cv::Size(-1, -1),
                     cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 50, 0.001));
  }
  for (size_t k = 0; k < cids.size(); ++k) {
    det.ids.push_back(cids[k]);
    det.pixels.emplace_back((cc[k].x + 0.5) / s - 0.5, (cc[k].y + 0.5) / s - 0.5);
  }
  return det;
#else
  return std::nullopt;
#endif
}

std::vector<Eigen::Vector2d> ProjectBoardCorners(const Camera& camera, const BoardSpec& board,
                                                 const Eigen::Isometry3d& cam_from_board) {
  const Eigen::Isometry3d world_from_board = camera.world_from_cam() * cam_from_board;
  std::vector<Eigen::Vector2d> out;
  for (const auto& p : board.CornersInBoard()) {
    Eigen::Vector2d px(NAN, NAN);
    camera.Project(world_from_board * p, &px);
    out.push_back(px);
  }
  return out;
}

namespace {

// Texture of the board in board coordinates: value in [0,1] at (X, Y) metres.
struct BoardTexture {
  const BoardSpec& board;
  cv::Mat charuco;     // CV_8U, covers the squares area, when ChArUco
  double px_per_m = 0;
  double Sample(double X, double Y) const {
    const double sq = board.square_m;
    // Pattern spans [-sq, cols*sq] x [-sq, rows*sq]; white margin of one square around it.
    const double x0 = -sq, y0 = -sq, x1 = board.cols * sq, y1 = board.rows * sq;
    if (X < x0 - sq || X > x1 + sq || Y < y0 - sq || Y > y1 + sq) return -1;  // off the board
    if (X < x0 || X >= x1 || Y < y0 || Y >= y1) return 1.0;                   // white margin
    if (!charuco.empty()) {
      const int u = static_cast<int>((X - x0) * px_per_m), v = static_cast<int>((Y - y0) * px_per_m);
      if (u < 0 || v < 0 || u >= charuco.cols || v >= charuco.rows) return 1.0;
      return charuco.at<uint8_t>(v, u) / 255.0;
    }
    const int a = static_cast<int>(std::floor(X / sq)) + 1, b = static_cast<int>(std::floor(Y / sq)) + 1;
    return ((a + b) % 2 == 0) ? 0.0 : 1.0;
  }
};

}  // namespace

cv::Mat RenderBoard(const Camera& camera, const BoardSpec& board, const Eigen::Isometry3d& cam_from_board,
                    int supersample) {
  const int w = camera.width(), h = camera.height();
  BoardTexture tex{board, {}, 0};
#ifdef CONETRACK_HAVE_ARUCO
  if (board.type == BoardSpec::Type::kCharuco) {
    auto cb = MakeCharuco(board);
    tex.px_per_m = 4000;  // 0.25 mm texels
    const cv::Size size(static_cast<int>((board.cols + 1) * board.square_m * tex.px_per_m),
                        static_cast<int>((board.rows + 1) * board.square_m * tex.px_per_m));
    cb->draw(size, tex.charuco, 0, 1);
  }
#endif
  // Bounding box of the board (with margin) in the image, to skip empty pixels.
  int u0 = 0, v0 = 0, u1 = w - 1, v1 = h - 1;
  {
    const double sq = board.square_m;
    const Eigen::Isometry3d world_from_board = camera.world_from_cam() * cam_from_board;
    double umin = 1e30, vmin = 1e30, umax = -1e30, vmax = -1e30;
    bool all = true;
    const int n = 40;
    for (int e = 0; e < 4 * n && all; ++e) {
      const double t = (e % n) / static_cast<double>(n);
      const double xa = -2 * sq, xb = (board.cols + 1) * sq, ya = -2 * sq, yb = (board.rows + 1) * sq;
      Eigen::Vector3d p;
      switch (e / n) {
        case 0: p = {xa + t * (xb - xa), ya, 0}; break;
        case 1: p = {xb, ya + t * (yb - ya), 0}; break;
        case 2: p = {xb - t * (xb - xa), yb, 0}; break;
        default: p = {xa, yb - t * (yb - ya), 0}; break;
      }
      Eigen::Vector2d px;
      if (!camera.Project(world_from_board * p, &px)) {
        all = false;
        break;
      }
      umin = std::min(umin, px.x()), umax = std::max(umax, px.x());
      vmin = std::min(vmin, px.y()), vmax = std::max(vmax, px.y());
    }
    if (all) {
      u0 = std::max(0, static_cast<int>(umin) - 3), u1 = std::min(w - 1, static_cast<int>(umax) + 3);
      v0 = std::max(0, static_cast<int>(vmin) - 3), v1 = std::min(h - 1, static_cast<int>(vmax) + 3);
    }
  }
  cv::Mat out(h, w, CV_8U, cv::Scalar(128));
  if (u0 > u1 || v0 > v1) return out;
  // Normalised coordinates on the pixel grid of the box (plus one), bilinearly
  // interpolated for the sub-samples.
  const int bw = u1 - u0 + 2, bh = v1 - v0 + 2;
  std::vector<Eigen::Vector2d> grid(static_cast<size_t>(bw) * bh);
  for (int y = 0; y < bh; ++y)
    for (int x = 0; x < bw; ++x)
      grid[static_cast<size_t>(y) * bw + x] = camera.PixelToNormalized(Eigen::Vector2d(u0 + x - 0.5, v0 + y - 0.5));
  const Eigen::Matrix3d R = cam_from_board.linear();
  const Eigen::Vector3d t = cam_from_board.translation();
  const Eigen::Vector3d normal = R.col(2);
  const double nt = normal.dot(t);
  const int ss = std::max(1, supersample);
  for (int v = v0; v <= v1; ++v) {
    for (int u = u0; u <= u1; ++u) {
      double sum = 0;
      for (int sy = 0; sy < ss; ++sy) {
        for (int sx = 0; sx < ss; ++sx) {
          const double fx = (sx + 0.5) / ss, fy = (sy + 0.5) / ss;  // offset from pixel's top-left (u-0.5)
          const int gx = u - u0, gy = v - v0;
          const Eigen::Vector2d& a = grid[static_cast<size_t>(gy) * bw + gx];
          const Eigen::Vector2d& b = grid[static_cast<size_t>(gy) * bw + gx + 1];
          const Eigen::Vector2d& c = grid[static_cast<size_t>(gy + 1) * bw + gx];
          const Eigen::Vector2d& d = grid[static_cast<size_t>(gy + 1) * bw + gx + 1];
          const Eigen::Vector2d n = (1 - fy) * ((1 - fx) * a + fx * b) + fy * ((1 - fx) * c + fx * d);
          const Eigen::Vector3d ray(n.x(), n.y(), 1.0);
          const double denom = normal.dot(ray);
          double value = 0.5;
          if (std::abs(denom) > 1e-12) {
            const double s = nt / denom;
            if (s > 0) {
              const Eigen::Vector3d q = R.transpose() * (s * ray - t);
              const double tv = tex.Sample(q.x(), q.y());
              if (tv >= 0) value = 0.1 + 0.8 * tv;  // black 0.1, white 0.9
            }
          }
          sum += value;
        }
      }
      out.at<uint8_t>(v, u) = cv::saturate_cast<uint8_t>(255.0 * sum / (ss * ss));
    }
  }
  return out;
}

}  // namespace conetrack::calib
