#include "calib/intrinsic_calibration.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <opencv2/calib3d.hpp>
#include <sstream>

namespace conetrack::calib {

namespace {

cv::Mat CameraMatrixCv(const Intrinsics& in) {
  return (cv::Mat_<double>(3, 3) << in.fx, in.skew, in.cx, 0, in.fy, in.cy, 0, 0, 1);
}

cv::Mat DistortionCv(const Intrinsics& in) {
  cv::Mat d(1, 8, CV_64F);
  for (int k = 0; k < 8; ++k) d.at<double>(k) = in.distortion[k];
  return d;
}

Eigen::Isometry3d PoseFromCv(const cv::Mat& rvec, const cv::Mat& tvec) {
  cv::Mat R;
  cv::Rodrigues(rvec, R);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) T.linear()(i, j) = R.at<double>(i, j);
    T.translation()(i) = tvec.at<double>(i);
  }
  return T;
}

void ToCv(const BoardSpec& board, const BoardDetection& det, std::vector<cv::Point3f>* obj,
          std::vector<cv::Point2f>* img) {
  obj->clear();
  img->clear();
  for (size_t k = 0; k < det.ids.size(); ++k) {
    const Eigen::Vector3d p = board.CornerInBoard(det.ids[k]);
    obj->emplace_back(static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(p.z()));
    img->emplace_back(static_cast<float>(det.pixels[k].x()), static_cast<float>(det.pixels[k].y()));
  }
}

std::string Fmt(double v, int prec = 3) {
  std::ostringstream ss;
  ss.setf(std::ios::fixed);
  ss.precision(prec);
  ss << v;
  return ss.str();
}

}  // namespace

ViewCollector::ViewCollector(BoardSpec board, ViewFilterOptions options)
    : board_(std::move(board)), options_(options) {}

const ViewRecord& ViewCollector::Add(const cv::Mat& image, const std::string& source, int frame_index) {
  if (image_size_.area() == 0) image_size_ = image.size();
  ViewRecord rec;
  rec.source = source;
  rec.frame_index = frame_index;
  if (image.size() != image_size_) {
    rec.rejected_reason = "image size " + std::to_string(image.cols) + "x" + std::to_string(image.rows) +
                          " differs from the first image's " + std::to_string(image_size_.width) + "x" +
                          std::to_string(image_size_.height);
    records_.push_back(rec);
    return records_.back();
  }
  auto det = DetectBoard(image, board_, options_.detect);
  if (!det) {
    rec.rejected_reason = "no board";
    records_.push_back(rec);
    return records_.back();
  }
  det->source = source;
  det->frame_index = frame_index;
  return Filter(rec, *det);
}

const ViewRecord& ViewCollector::AddDetection(const BoardDetection& detection, const cv::Size& image_size) {
  if (image_size_.area() == 0) image_size_ = image_size;
  ViewRecord rec;
  rec.source = detection.source;
  rec.frame_index = detection.frame_index;
  return Filter(rec, detection);
}

const ViewRecord& ViewCollector::Filter(ViewRecord rec, const BoardDetection& det) {
  rec.detected = true;
  rec.num_corners = static_cast<int>(det.ids.size());
  rec.edge_width_px = det.edge_width_px;
  const double m = options_.border_margin_px;
  bool partial = false;
  for (const auto& p : det.pixels)
    partial |= p.x() < m || p.y() < m || p.x() > image_size_.width - 1 - m || p.y() > image_size_.height - 1 - m;
  if (partial) {
    rec.rejected_reason = "partial (corners at the image border)";
  } else if (options_.max_edge_width_px > 0 && det.edge_width_px > options_.max_edge_width_px) {
    rec.rejected_reason = "blurred (edge width " + Fmt(det.edge_width_px, 2) + " px > " +
                          Fmt(options_.max_edge_width_px, 2) + ")";
  } else if (options_.duplicate_motion_px > 0) {
    for (size_t i = 0; i < kept_.size(); ++i) {
      const BoardDetection& o = kept_[i];
      if (o.ids != det.ids) continue;
      double sum = 0;
      for (size_t k = 0; k < det.pixels.size(); ++k) sum += (o.pixels[k] - det.pixels[k]).norm();
      const double mean = sum / det.pixels.size();
      if (mean < options_.duplicate_motion_px) {
        const ViewRecord& orig = records_[kept_record_[i]];
        rec.rejected_reason = "duplicate of " + orig.source +
                              (orig.frame_index >= 0 ? " frame " + std::to_string(orig.frame_index) : "") +
                              " (corners moved " + Fmt(mean, 2) + " px)";
        break;
      }
    }
  }
  if (rec.rejected_reason.empty()) {
    rec.kept = true;
    kept_.push_back(det);
    kept_record_.push_back(static_cast<int>(records_.size()));
  }
  records_.push_back(rec);
  return records_.back();
}

double ViewRms(const Camera& camera, const BoardSpec& board, const BoardDetection& det,
               const Eigen::Isometry3d& cam_from_board) {
  const Eigen::Isometry3d world_from_board = camera.world_from_cam() * cam_from_board;
  double sum = 0;
  int n = 0;
  for (size_t k = 0; k < det.ids.size(); ++k) {
    Eigen::Vector2d px;
    if (!camera.Project(world_from_board * board.CornerInBoard(det.ids[k]), &px)) return 1e9;
    sum += (px - det.pixels[k]).squaredNorm();
    ++n;
  }
  return n ? std::sqrt(sum / n) : 0.0;
}

bool EstimateBoardPose(const Camera& camera, const BoardSpec& board, const BoardDetection& det,
                       Eigen::Isometry3d* cam_from_board) {
  if (det.ids.size() < 4) return false;
  std::vector<cv::Point3f> obj;
  std::vector<cv::Point2f> img;
  ToCv(board, det, &obj, &img);
  const cv::Mat K = CameraMatrixCv(camera.intrinsics()), D = DistortionCv(camera.intrinsics());
  cv::Mat rvec, tvec;
  try {
    if (!cv::solvePnP(obj, img, K, D, rvec, tvec, false, cv::SOLVEPNP_IPPE)) return false;
    cv::solvePnP(obj, img, K, D, rvec, tvec, true, cv::SOLVEPNP_ITERATIVE);
  } catch (const cv::Exception&) {
    return false;
  }
  const Eigen::Isometry3d T = PoseFromCv(rvec, tvec);
  if (T.translation().z() <= 0) return false;
  // The pose is relative to the camera, whatever its cam_from_world.
  *cam_from_board = T;
  return true;
}

namespace {

struct CvCalibration {
  double rms = -1;
  Intrinsics intr;
  std::vector<double> per_view;
  std::vector<Eigen::Isometry3d> poses;
};

bool RunCv(const BoardSpec& board, const std::vector<BoardDetection>& dets, cv::Size size, int flags,
           const Intrinsics& guess, CvCalibration* out, std::string* error) {
  std::vector<std::vector<cv::Point3f>> obj(dets.size());
  std::vector<std::vector<cv::Point2f>> img(dets.size());
  for (size_t i = 0; i < dets.size(); ++i) ToCv(board, dets[i], &obj[i], &img[i]);
  cv::Mat K = CameraMatrixCv(guess), D = DistortionCv(guess);
  if (guess.fx <= 0) {
    K = (cv::Mat_<double>(3, 3) << 1, 0, 0.5 * (size.width - 1), 0, 1, 0.5 * (size.height - 1), 0, 0, 1);
    D = cv::Mat::zeros(1, 8, CV_64F);
  }
  std::vector<cv::Mat> rvecs, tvecs;
  cv::Mat sd_in, sd_ex, per_view;
  try {
    out->rms = cv::calibrateCamera(obj, img, size, K, D, rvecs, tvecs, sd_in, sd_ex, per_view, flags,
                                   cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 100, 1e-12));
  } catch (const cv::Exception& e) {
    *error = std::string("cv::calibrateCamera failed: ") + e.err;
    return false;
  }
  out->intr.fx = K.at<double>(0, 0);
  out->intr.fy = K.at<double>(1, 1);
  out->intr.cx = K.at<double>(0, 2);
  out->intr.cy = K.at<double>(1, 2);
  out->intr.skew = 0;
  out->intr.distortion.fill(0);
  for (int k = 0; k < std::min<int>(8, static_cast<int>(D.total())); ++k) out->intr.distortion[k] = D.at<double>(k);
  out->per_view.assign(per_view.begin<double>(), per_view.end<double>());
  out->poses.clear();
  for (size_t i = 0; i < dets.size(); ++i) out->poses.push_back(PoseFromCv(rvecs[i], tvecs[i]));
  return std::isfinite(out->rms);
}

}  // namespace

IntrinsicResult CalibrateIntrinsics(const ViewCollector& views, const std::string& camera_name,
                                    const IntrinsicOptions& options) {
  IntrinsicResult r;
  r.views = views.records();
  r.view_of_record.assign(r.views.size(), -1);
  const BoardSpec& board = views.board();
  const cv::Size size = views.image_size();
  std::vector<BoardDetection> dets = views.kept();
  std::vector<int> rec_index = views.kept_record_index();
  if (dets.empty()) {
    int detected = 0;
    for (const auto& v : r.views) detected += v.detected;
    r.error = "no usable view of the board " + board.ToString() + " among " + std::to_string(r.views.size()) +
              " image(s) (" + std::to_string(detected) +
              " detected before filtering); check the board size (inner corners), lighting and focus";
    return r;
  }
  const bool reduced = static_cast<int>(dets.size()) < options.min_views;
  int flags = 0;
  Intrinsics guess = options.initial;
  switch (options.radial_terms) {
    case 0: flags |= cv::CALIB_FIX_K1 | cv::CALIB_FIX_K2 | cv::CALIB_FIX_K3 | cv::CALIB_ZERO_TANGENT_DIST; break;
    case 1: flags |= cv::CALIB_FIX_K2 | cv::CALIB_FIX_K3; break;
    case 2: flags |= cv::CALIB_FIX_K3; break;
    case 8: flags |= cv::CALIB_RATIONAL_MODEL; break;
    default: break;
  }
  if (options.zero_tangential) flags |= cv::CALIB_ZERO_TANGENT_DIST;
  if (options.fix_aspect_ratio) flags |= cv::CALIB_FIX_ASPECT_RATIO;
  if (options.fix_principal_point) flags |= cv::CALIB_FIX_PRINCIPAL_POINT;
  if (reduced) {
    // Too few views for the full model: focal length (square pixels) and k1
    // only, principal point at the image centre.
    flags = cv::CALIB_FIX_PRINCIPAL_POINT | cv::CALIB_FIX_ASPECT_RATIO | cv::CALIB_ZERO_TANGENT_DIST |
            cv::CALIB_FIX_K2 | cv::CALIB_FIX_K3 | cv::CALIB_USE_INTRINSIC_GUESS;
    r.warnings.push_back("only " + std::to_string(dets.size()) + " distinct view(s) (need " +
                         std::to_string(options.min_views) +
                         " for the full model): estimated the focal length (fx = fy) and k1 only, with the "
                         "principal point fixed at the image centre; record the board at many poses for a "
                         "full calibration");
  }
  if ((flags & (cv::CALIB_FIX_PRINCIPAL_POINT | cv::CALIB_USE_INTRINSIC_GUESS)) && guess.fx <= 0) {
    // Initial focal length: the one whose PnP fits the first view best.
    guess.cx = 0.5 * (size.width - 1);
    guess.cy = 0.5 * (size.height - 1);
    double best = 1e30, best_f = size.width;
    for (double f = 0.3 * size.width; f < 5.0 * size.width; f *= 1.03) {
      Intrinsics in = guess;
      in.fx = in.fy = f;
      const Camera cam("probe", size.width, size.height, in, Eigen::Isometry3d::Identity());
      double total = 0;
      for (const auto& d : dets) {
        Eigen::Isometry3d T;
        total += EstimateBoardPose(cam, board, d, &T) ? ViewRms(cam, board, d, T) : 1e6;
      }
      if (total < best) best = total, best_f = f;
    }
    guess.fx = guess.fy = best_f;
    flags |= cv::CALIB_USE_INTRINSIC_GUESS;
  }
  CvCalibration cal;
  std::vector<std::string> removed;
  for (int round = 0;; ++round) {
    if (!RunCv(board, dets, size, flags, guess, &cal, &r.error)) return r;
    if (round >= options.max_outlier_rounds || reduced) break;
    std::vector<double> sorted = cal.per_view;
    std::sort(sorted.begin(), sorted.end());
    const double median = sorted[sorted.size() / 2];
    const double limit = std::max(options.outlier_factor * median, options.outlier_min_px);
    std::vector<size_t> keep;
    for (size_t i = 0; i < dets.size(); ++i)
      if (cal.per_view[i] <= limit) keep.push_back(i);
    if (keep.size() == dets.size() || static_cast<int>(keep.size()) < options.min_views) break;
    std::vector<BoardDetection> d2;
    std::vector<int> r2;
    for (size_t i = 0, j = 0; i < dets.size(); ++i) {
      if (j < keep.size() && keep[j] == i) {
        d2.push_back(dets[i]);
        r2.push_back(rec_index[i]);
        ++j;
      } else {
        ViewRecord& v = r.views[rec_index[i]];
        v.rejected_reason = "outlier (view RMS " + Fmt(cal.per_view[i]) + " px > " + Fmt(limit) + " px)";
        v.rms_px = cal.per_view[i];
        removed.push_back(v.source + (v.frame_index >= 0 ? " frame " + std::to_string(v.frame_index) : ""));
      }
    }
    dets.swap(d2);
    rec_index.swap(r2);
  }
  r.camera = Camera(camera_name, size.width, size.height, cal.intr, Eigen::Isometry3d::Identity());
  r.rms_px = cal.rms;
  r.views_used = static_cast<int>(dets.size());
  r.cam_from_board = cal.poses;
  r.used_detections = dets;
  for (size_t i = 0; i < dets.size(); ++i) {
    ViewRecord& v = r.views[rec_index[i]];
    v.used = true;
    v.rms_px = cal.per_view[i];
    r.view_of_record[rec_index[i]] = static_cast<int>(i);
  }
  if (!removed.empty()) {
    std::string list;
    for (const auto& s : removed) list += (list.empty() ? "" : ", ") + s;
    r.warnings.push_back("removed " + std::to_string(removed.size()) + " outlier view(s): " + list);
  }
  // Coverage map.
  r.coverage_cols = options.coverage_cols;
  r.coverage_rows = options.coverage_rows;
  r.coverage.assign(static_cast<size_t>(r.coverage_cols) * r.coverage_rows, 0);
  for (const auto& d : dets)
    for (const auto& p : d.pixels) {
      const int cx = std::clamp(static_cast<int>(p.x() / size.width * r.coverage_cols), 0, r.coverage_cols - 1);
      const int cy = std::clamp(static_cast<int>(p.y() / size.height * r.coverage_rows), 0, r.coverage_rows - 1);
      ++r.coverage[static_cast<size_t>(cy) * r.coverage_cols + cx];
    }
  const int covered = static_cast<int>(std::count_if(r.coverage.begin(), r.coverage.end(), [](int c) { return c > 0; }));
  r.coverage_fraction = static_cast<double>(covered) / r.coverage.size();
  if (r.coverage_fraction < options.min_coverage)
    r.warnings.push_back("the views cover only " + Fmt(100 * r.coverage_fraction, 0) +
                         "% of the image (coverage map cells with corners); distortion is extrapolated "
                         "elsewhere: add views with the board near the image corners and edges");
  r.ok = true;
  return r;
}

}  // namespace conetrack::calib
