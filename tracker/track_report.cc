// Track session and report; see track_report.h.
#include "tracker/track_report.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>
#include <thread>

#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "calib/synthetic_rig.h"
#include "tracker/build_info.h"
#include "tracker/hull_carve.h"
#include "tracker/posture_init.h"
#include "tracker/render.h"
#include "tracker/solver.h"
#include "tracker/visibility.h"

namespace conetrack::tracker {

namespace fs = std::filesystem;

namespace {

// "12.3 s": a duration of the bootstrap's notes.
std::string Seconds(double ms) {
  std::ostringstream s;
  s << std::fixed << std::setprecision(1) << ms / 1000 << " s";
  return s.str();
}

double NowMs() {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  auto mid = v.begin() + v.size() / 2;
  std::nth_element(v.begin(), mid, v.end());
  if (v.size() % 2 == 1) return *mid;
  const double hi = *mid;
  const double lo = *std::max_element(v.begin(), mid);
  return 0.5 * (lo + hi);
}

double Percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const double pos = p / 100.0 * (v.size() - 1);
  const size_t i = static_cast<size_t>(std::floor(pos));
  const size_t j = std::min(i + 1, v.size() - 1);
  return v[i] + (pos - i) * (v[j] - v[i]);
}

cv::Mat ToBgr(const cv::Mat& img) {
  cv::Mat out;
  if (img.channels() == 1) cv::cvtColor(img, out, cv::COLOR_GRAY2BGR);
  else out = img.clone();
  return out;
}

cv::Mat ToMask(const cv::Mat& img) {
  cv::Mat g;
  if (img.channels() == 3) cv::cvtColor(img, g, cv::COLOR_BGR2GRAY);
  else g = img;
  return g > 127;
}

}  // namespace

// ---- World frame ----------------------------------------------------------

Eigen::Matrix3d ZUpFromWorld(const std::string& up) {
  // Rows: the new x, y, z axes expressed in the old world; z_new = up.
  Eigen::Matrix3d R;
  if (up == "+z" || up == "z") R.setIdentity();
  else if (up == "-z") R = Eigen::Vector3d(1, -1, -1).asDiagonal();  // 180 deg about x
  else if (up == "+y" || up == "y") R << 1, 0, 0, 0, 0, -1, 0, 1, 0;  // -90 deg about x: y -> z
  else if (up == "-y") R << 1, 0, 0, 0, 0, 1, 0, -1, 0;
  else if (up == "+x" || up == "x") R << 0, 0, -1, 0, 1, 0, 1, 0, 0;
  else if (up == "-x") R << 0, 0, 1, 0, 1, 0, -1, 0, 0;
  else throw std::invalid_argument("world up must be one of +x -x +y -y +z -z, got '" + up + "'");
  return R;
}

std::string DetectWorldUp(const calib::Rig& rig) {
  const char* names = "xyz";
  auto axis_name = [&](const Eigen::Vector3d& v) {
    int axis = 2;
    for (int a = 0; a < 2; ++a)
      if (std::abs(v[a]) > 1.5 * std::abs(v[axis])) axis = a;
    return std::string(v[axis] < 0 ? "-" : "+") + names[axis];
  };
  // Studio cameras are mounted upright (little roll): each image's "up"
  // direction (-y of the camera frame) seen in the world points roughly to
  // world up. Their mean decides when they agree.
  Eigen::Vector3d up = Eigen::Vector3d::Zero();
  for (const calib::Camera& c : rig.cameras) up += c.world_from_cam().linear() * Eigen::Vector3d(0, -1, 0);
  if (!rig.cameras.empty()) up /= rig.cameras.size();
  if (up.norm() > 0.5) return axis_name(up);
  // Fallback: cameras hang above a floor-plane origin, so "up" is the axis of
  // the largest mean offset of the camera centres (ties prefer z).
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const calib::Camera& c : rig.cameras) mean += c.center_in_world();
  if (!rig.cameras.empty()) mean /= rig.cameras.size();
  return axis_name(mean);
}

calib::Rig RigInZUpWorld(const calib::Rig& rig, const Eigen::Matrix3d& zup_from_world) {
  calib::Rig out = rig;
  Eigen::Isometry3d world_from_zup = Eigen::Isometry3d::Identity();
  world_from_zup.linear() = zup_from_world.transpose();
  for (calib::Camera& c : out.cameras)
    c = calib::Camera(c.name(), c.width(), c.height(), c.intrinsics(), c.cam_from_world() * world_from_zup);
  out.world_frame = rig.world_frame + " (rotated so that up is +z)";
  return out;
}

// ---- Inputs ---------------------------------------------------------------

struct FrameSources::Impl {
  std::vector<std::unique_ptr<cv::VideoCapture>> caps;
};

FrameSources::FrameSources(const std::vector<std::string>& paths) : paths_(paths), impl_(new Impl) {
  for (const std::string& p : paths) {
    if (p.find('%') == std::string::npos && !fs::exists(p)) {
      delete impl_;
      throw std::runtime_error(p + ": no such file (expected a video, an image or a printf-style sequence)");
    }
    auto cap = std::make_unique<cv::VideoCapture>(p);
    if (!cap->isOpened()) {
      delete impl_;
      throw std::runtime_error(p + ": OpenCV's VideoCapture cannot open it (unsupported codec or pattern?)");
    }
    impl_->caps.push_back(std::move(cap));
  }
}

FrameSources::~FrameSources() { delete impl_; }

bool FrameSources::Read(std::vector<cv::Mat>* frames) {
  frames->resize(impl_->caps.size());
  for (size_t i = 0; i < impl_->caps.size(); ++i) {
    cv::Mat f;
    if (!impl_->caps[i]->read(f) || f.empty()) return false;
    (*frames)[i] = f;  // VideoCapture returns a fresh buffer per read
  }
  return true;
}

std::vector<int> FrameSources::FrameCounts() const {
  std::vector<int> n;
  for (const auto& c : impl_->caps) {
    const double v = c->get(cv::CAP_PROP_FRAME_COUNT);
    n.push_back(v > 0 ? static_cast<int>(v) : -1);
  }
  return n;
}

// ---- Drawing --------------------------------------------------------------

cv::Mat DrawOverlay(const cv::Mat& image, const cv::Mat& observed, const cv::Mat& predicted) {
  cv::Mat out = ToBgr(image);
  std::vector<std::vector<cv::Point>> contours;
  if (!observed.empty()) {
    cv::findContours(observed.clone(), contours, cv::RETR_LIST, cv::CHAIN_APPROX_NONE);
    cv::drawContours(out, contours, -1, cv::Scalar(0, 255, 0), 1, cv::LINE_8);
  }
  if (!predicted.empty()) {
    contours.clear();
    cv::findContours(predicted.clone(), contours, cv::RETR_LIST, cv::CHAIN_APPROX_NONE);
    cv::drawContours(out, contours, -1, cv::Scalar(0, 0, 255), 1, cv::LINE_8);
  }
  return out;
}

cv::Mat DrawMismatch(const cv::Mat& observed, const cv::Mat& predicted, const cv::Mat& static_objects) {
  cv::Mat out(observed.size(), CV_8UC3, cv::Scalar(0, 0, 0));
  for (int y = 0; y < observed.rows; ++y) {
    const uint8_t* ob = observed.ptr<uint8_t>(y);
    const uint8_t* pr = predicted.empty() ? nullptr : predicted.ptr<uint8_t>(y);
    const uint8_t* st = static_objects.empty() ? nullptr : static_objects.ptr<uint8_t>(y);
    cv::Vec3b* o = out.ptr<cv::Vec3b>(y);
    for (int x = 0; x < observed.cols; ++x) {
      const bool a = ob[x] != 0, b = pr && pr[x] != 0;
      if (a && b) o[x] = cv::Vec3b(255, 255, 255);
      else if (a) o[x] = cv::Vec3b(0, 200, 0);
      else if (b) o[x] = cv::Vec3b(0, 0, 230);
      else if (st && st[x]) o[x] = cv::Vec3b(120, 60, 0);
    }
  }
  return out;
}

namespace {

// A contact-sheet cell: the crop scaled to the sheet's row height of 300 px (nearest neighbour when enlarging,
// so that single pixels stay visible).
cv::Mat ToSheetHeight(const cv::Mat& crop) {
  const double k = 300.0 / crop.rows;
  cv::Mat out;
  cv::resize(crop, out, cv::Size(std::max(1, static_cast<int>(std::lround(crop.cols * k))), 300), 0, 0,
             k > 1 ? cv::INTER_NEAREST : cv::INTER_AREA);
  return out;
}

cv::Mat Tile(const std::vector<cv::Mat>& views, double scale, const std::string& label) {
  // Views side by side in a grid of 2 columns when there are 4, else one row.
  const int n = static_cast<int>(views.size());
  const int cols = n == 4 ? 2 : n;
  const int rows = (n + cols - 1) / cols;
  const cv::Size cell(static_cast<int>(views[0].cols * scale), static_cast<int>(views[0].rows * scale));
  cv::Mat out(rows * cell.height, cols * cell.width, CV_8UC3, cv::Scalar(0, 0, 0));
  for (int i = 0; i < n; ++i) {
    cv::Mat r;
    cv::resize(views[i], r, cell, 0, 0, cv::INTER_AREA);
    r.copyTo(out(cv::Rect((i % cols) * cell.width, (i / cols) * cell.height, cell.width, cell.height)));
  }
  if (!label.empty())
    cv::putText(out, label, cv::Point(6, 18), cv::FONT_HERSHEY_SIMPLEX, 0.55, cv::Scalar(255, 255, 255), 1,
                cv::LINE_AA);
  return out;
}

cv::Mat Row(const std::vector<cv::Mat>& views, double scale, const std::string& label) {
  std::vector<cv::Mat> r;
  for (const cv::Mat& v : views) {
    cv::Mat s;
    cv::resize(v, s, cv::Size(), scale, scale, cv::INTER_AREA);
    r.push_back(s);
  }
  cv::Mat out;
  cv::hconcat(r, out);
  cv::putText(out, label, cv::Point(6, 18), cv::FONT_HERSHEY_SIMPLEX, 0.55, cv::Scalar(255, 255, 255), 1,
              cv::LINE_AA);
  return out;
}

// The fitted body seen from above and from the side (virtual cameras).
cv::Mat BodyViews(const BodyModel& model, const Pose& pose, const std::string& label) {
  KinematicsData fk(model);
  ForwardKinematics(model, pose, &fk);
  const std::vector<Eigen::Vector3d> joints = JointCentres(fk);
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  for (const auto& j : joints) centre += j;
  centre /= joints.size();
  calib::Intrinsics in;
  in.fx = in.fy = 1300;
  in.cx = 200;
  in.cy = 200;
  const double d = 8.0;
  const calib::Camera top("top", 400, 400, in,
                          calib::LookAt(centre + Eigen::Vector3d(0, 0, d), centre, Eigen::Vector3d::UnitY()));
  const calib::Camera side("side", 400, 400, in, calib::LookAt(centre + Eigen::Vector3d(d, 0, 0), centre));
  const calib::Camera front("front", 400, 400, in, calib::LookAt(centre + Eigen::Vector3d(0, d, 0), centre));
  std::vector<cv::Mat> views;
  for (const calib::Camera* c : {&top, &side, &front}) {
    cv::Mat labels;
    RenderPartLabels(model, fk, *c, &labels);
    cv::Mat img(labels.size(), CV_8UC3, cv::Scalar(40, 40, 40));
    for (int y = 0; y < labels.rows; ++y)
      for (int x = 0; x < labels.cols; ++x) {
        const int l = labels.at<uint8_t>(y, x);
        if (!l) continue;
        const std::string& name = model.parts()[l - 1].name;
        cv::Vec3b col(170, 170, 170);
        if (name.rfind("l_", 0) == 0) col = cv::Vec3b(220, 120, 60);   // left: blue
        if (name.rfind("r_", 0) == 0) col = cv::Vec3b(60, 120, 220);   // right: orange
        const int shade = 25 * (l % 3);
        img.at<cv::Vec3b>(y, x) = cv::Vec3b(std::max(0, col[0] - shade), std::max(0, col[1] - shade),
                                            std::max(0, col[2] - shade));
      }
    for (const auto& j : joints) {
      Eigen::Vector2d px;
      if (c->Project(j, &px)) cv::circle(img, cv::Point(px.x(), px.y()), 2, cv::Scalar(255, 255, 255), cv::FILLED);
    }
    // 0.5 m scale bar.
    const Eigen::Vector3d dir = c == &side ? Eigen::Vector3d(0, -1, 0) : Eigen::Vector3d(1, 0, 0);
    Eigen::Vector2d a, b;
    if (c->Project(centre, &a) && c->Project(centre + 0.5 * dir, &b))
      cv::line(img, cv::Point(10, 390), cv::Point(10 + static_cast<int>((b - a).norm()), 390),
               cv::Scalar(255, 255, 255), 2);
    cv::putText(img, c->name(), cv::Point(6, 380), cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(255, 255, 255), 1);
    views.push_back(img);
  }
  return Row(views, 1.0, label);
}

}  // namespace

// ---- Summary ----------------------------------------------------------------

TrackSummary Summarise(const std::vector<FrameRecord>& frames, int num_cameras) {
  TrackSummary s;
  s.frames = static_cast<int>(frames.size());
  std::vector<double> rms, steps, ms, ms_sil, ms_trk, iou_all, raw_iou_all;
  std::vector<std::vector<double>> iou(num_cameras);
  bool first = true;
  for (const FrameRecord& f : frames) {
    ms.push_back(f.ms_silhouette + f.ms_track);
    ms_sil.push_back(f.ms_silhouette);
    ms_trk.push_back(f.ms_track);
    if (!f.tracked) continue;
    // A frame counts as lost when it did not end tracking (failed initialisation, loss,
    // re-initialisation) or when it re-initialised after the first frame.
    if (f.status != TrackStatus::kTracking || (!first && f.initialised)) ++s.lost_frames;
    if (!first) {
      if (f.initialised) ++s.reinitialisations;
      if (f.jump_rejected) ++s.jump_rejections;
      steps.push_back(f.joint_step_mm);
    }
    first = false;
    rms.push_back(f.rms_px);
    for (int c = 0; c < num_cameras && c < static_cast<int>(f.iou_per_camera.size()); ++c) {
      iou[c].push_back(f.iou_per_camera[c]);
      iou_all.push_back(f.iou_per_camera[c]);
    }
    for (double v : f.raw_iou_per_camera) raw_iou_all.push_back(v);
  }
  s.median_rms_px = Median(rms);
  s.max_rms_px = rms.empty() ? 0 : *std::max_element(rms.begin(), rms.end());
  for (int c = 0; c < num_cameras; ++c) s.median_iou_per_camera.push_back(Median(iou[c]));
  s.median_iou = Median(iou_all);
  s.median_raw_iou = Median(raw_iou_all);
  s.p99_joint_step_mm = Percentile(steps, 99);
  s.max_joint_step_mm = steps.empty() ? 0 : *std::max_element(steps.begin(), steps.end());
  s.ms_per_frame = Median(ms);
  s.ms_silhouette = Median(ms_sil);
  s.ms_track = Median(ms_trk);
  return s;
}

std::string SummaryJson(const TrackSessionResult& r) {
  const TrackSummary& s = r.summary;
  nlohmann::json j;
  j["frames"] = s.frames;
  j["lost_frames"] = s.lost_frames;
  j["reinitialisations"] = s.reinitialisations;
  j["jump_rejections"] = s.jump_rejections;
  j["median_rms_px"] = s.median_rms_px;
  j["max_rms_px"] = s.max_rms_px;
  nlohmann::json iou;
  for (size_t c = 0; c < s.median_iou_per_camera.size(); ++c)
    iou[c < r.camera_names.size() ? r.camera_names[c] : "cam" + std::to_string(c)] = s.median_iou_per_camera[c];
  iou["overall"] = s.median_iou;
  j["median_iou"] = iou;
  j["p99_joint_step_mm"] = s.p99_joint_step_mm;
  j["max_joint_step_mm"] = s.max_joint_step_mm;
  j["ms_per_frame"] = s.ms_per_frame;
  j["ms_per_frame_stages"] = {{"silhouettes", s.ms_silhouette}, {"tracker", s.ms_track}};
  j["build"] = BuildInfoFields();  // what the timings were measured with
  j["cameras"] = r.camera_names;
  j["median_iou_raw_masks"] = s.median_raw_iou;
  j["subject_scale"] = s.subject_scale;
  j["subject_fit_log"] = s.subject_log;
  j["init_method"] = s.init_method;
  j["tracking_loss"] = s.tracking_loss;
  j["static_object_area_px"] = s.static_object_area_px;
  j["model_height_m"] = r.model.height_m();
  const bool tracked = !r.frames.empty() && r.frames.front().tracked;
  if (tracked) j["subject_model"] = "subject.body";  // written with the report (RunTrackSession)
  j["fps"] = r.fps;
  j["tracked"] = tracked;
  j["notes"] = s.notes;
  return j.dump(2) + "\n";
}

// ---- Session ----------------------------------------------------------------

namespace {

struct Segmenter {
  std::vector<BackgroundModel> models;  // empty when masks are given
  std::vector<cv::Mat> static_masks;    // per camera: static foreground (chair), may be empty

  // One camera per task on OpenCV's thread pool (BackgroundModel::Segment is const and the models are per camera,
  // so the masks do not depend on the threads); cv::setNumThreads(1) makes it serial.
  void Run(const std::vector<cv::Mat>& inputs, std::vector<cv::Mat>* masks) const {
    masks->resize(inputs.size());
    cv::parallel_for_(cv::Range(0, static_cast<int>(inputs.size())), [&](const cv::Range& range) {
      for (int c = range.start; c < range.end; ++c) {
        if (models.empty()) (*masks)[c] = ToMask(inputs[c]);
        else models[c].Segment(inputs[c], &(*masks)[c]);
      }
    });
  }
};

void CheckSizes(const std::vector<cv::Mat>& frames, const calib::Rig& rig, const std::vector<std::string>& paths) {
  for (size_t c = 0; c < frames.size(); ++c) {
    const calib::Camera& cam = rig.cameras[c];
    if (frames[c].cols != cam.width() || frames[c].rows != cam.height()) {
      std::ostringstream e;
      e << paths[c] << ": frames are " << frames[c].cols << "x" << frames[c].rows << " but camera " << c << " ("
        << cam.name() << ") of the calibration is " << cam.width() << "x" << cam.height()
        << "; give the inputs in the calibration's camera order";
      throw std::runtime_error(e.str());
    }
  }
}

using ProgressFn = std::function<void(const std::string&, bool)>;

// Renders the model at each pose into predicted[f][c].
void RenderAll(const BodyModel& model, const calib::Rig& rig, const std::vector<Pose>& poses,
               std::vector<std::vector<cv::Mat>>* predicted) {
  KinematicsData fk(model);
  predicted->assign(poses.size(), std::vector<cv::Mat>(rig.cameras.size()));
  for (size_t f = 0; f < poses.size(); ++f) {
    ForwardKinematics(model, poses[f], &fk);
    for (size_t c = 0; c < rig.cameras.size(); ++c) RenderSilhouette(model, fk, rig.cameras[c], &(*predicted)[f][c]);
  }
}

// Tracks the bootstrap frames from `start` (no re-initialisation); returns the poses.
std::vector<Pose> TrackFrames(const BodyModel& model, const calib::Rig& rig, const TrackerOptions& options,
                              const Pose& start, const std::vector<std::vector<cv::Mat>>& masks) {
  TrackerOptions to = options;
  to.auto_reinitialise = false;
  Tracker t(model, rig, to);
  t.SetPose(start);
  std::vector<Pose> poses;
  for (const auto& m : masks) {
    const FrameResult r = t.Track(m);
    if (r.status != TrackStatus::kTracking) t.SetPose(poses.empty() ? start : poses.back());
    poses.push_back(r.status == TrackStatus::kTracking ? r.pose : t.pose());
  }
  return poses;
}

// The tracker's chamfer statistics (RMS overall and per camera, signed distance in the predicted body's box)
// of `pose` against `masks`, without fitting: for a pose kept instead of the fitted one.
FitStats EvaluatePose(const BodyModel& model, const calib::Rig& rig, const TrackerOptions& to,
                      const std::vector<cv::Mat>& masks, const Pose& pose) {
  ContourFitProblem problem(model, rig);
  problem.options = ContourFitOptionsFrom(to);
  KinematicsData fk(model);
  ForwardKinematics(model, pose, &fk, false);
  PredictedSilhouettes sil;
  sil.Compute(model, fk, rig);
  std::vector<DistanceImage> images;
  ComputeDistanceImagesAroundBody(sil, masks, to.roi_margin_px, to.signed_distance, &images);
  problem.SetDistanceImages(&images);
  problem.UpdateVisibility(pose);
  FitStats st;
  problem.Evaluate(pose, false, &st);
  return st;
}

// Bootstrap on the first frames: initialisation (tracker initializer vs posture templates),
// static-object mask, subject fit. Sets result->model, *start (pose of frame 0) and *statics.
// *end_score (when not null): the chosen result's end score on the raw bootstrap masks, or on the first
// score_frames raw masks when score_frames > 0 (a common measure for bootstraps of different frame counts).
void Bootstrap(const TrackSessionOptions& session, const Segmenter& seg, TrackSessionResult* result,
               StaticObjectMask* statics, Pose* start, const ProgressFn& progress, double* end_score,
               int score_frames = 0) {
  TrackSessionOptions o = session;  // the bootstrap's tracker options
  if (!o.bootstrap_coverage) o.tracker.coverage_lost_fraction = 0;
  const calib::Rig& rig = o.rig;
  std::vector<std::vector<cv::Mat>> observed;
  {
    FrameSources src(o.masks.empty() ? o.videos : o.masks);
    std::vector<cv::Mat> inputs;
    while (static_cast<int>(observed.size()) < std::max({1, o.bootstrap_frames, score_frames}) &&
           (o.max_frames <= 0 || static_cast<int>(observed.size()) < o.max_frames) && src.Read(&inputs)) {
      if (observed.empty()) CheckSizes(inputs, rig, o.masks.empty() ? o.videos : o.masks);
      observed.emplace_back();
      seg.Run(inputs, &observed.back());
    }
  }
  if (observed.empty()) throw std::runtime_error(o.videos[0] + ": no frame could be read");
  std::vector<std::vector<cv::Mat>> scored = observed;  // the end score's frames
  if (score_frames > 0) scored.resize(std::min<size_t>(scored.size(), score_frames));
  observed.resize(std::min<size_t>(observed.size(), std::max(1, o.bootstrap_frames)));
  BodyModel model = result->model;
  std::ostringstream log;
  log.precision(3);
  auto score_of = [&](const BodyModel& m, const Pose& p, const std::vector<cv::Mat>& masks, double* iou_out) {
    // The same score as posture_init / subject_fit: (1 - IoU) + w * RMS at a refined pose.
    double iou = 0, rms = 0;
    const double sc = ScoreSubjectModel(m, rig, o.tracker, p, {masks}, o.subject_fit.rms_weight, &iou, &rms);
    if (iou_out) *iou_out = iou;
    return sc;
  };

  // 1. Initialisation on frame 0: the tracker's initializer, and the posture templates.
  struct Start {
    BodyModel model;
    Pose pose;
    double init_scale = 1;
    std::string method;
  };
  std::vector<Start> starts;  // starts[0]: the best on frame 0; then other posture candidates
  const int num_starts = std::max({1, o.bootstrap_candidates, o.bootstrap_select});
  const double t_init = NowMs();
  if (o.start_pose) {
    // A given start (e.g. a frame of an earlier run): no initialisation; the rest of the bootstrap as usual.
    starts.push_back({model, *o.start_pose, 1.0, "given start pose (" + o.start_pose_source + ")"});
    log << "start pose given: " << o.start_pose_source << "; ";
  } else {
    Tracker t(model, rig, o.tracker);
    const FrameResult r = t.Track(observed[0]);
    double iou = 0;
    const double sc = score_of(model, r.pose, observed[0], &iou);
    log << "initializer: status " << TrackStatusName(r.status) << ", rms " << r.rms_px << " px, score " << sc
        << " (IoU " << iou << "); ";
    starts.push_back({model, r.pose, 1.0, "initializer"});
    double best = sc;
    if (o.posture_init) {
      PostureInitOptions po = o.posture;
      if (o.bootstrap_screen > 1) po.keep_best = std::max(po.keep_best, o.bootstrap_screen);
      po.keep_best = std::max(po.keep_best, std::max(o.bootstrap_select, o.bootstrap_candidates));
      PostureInitResult pr = InitialiseFromPostures(model, rig, o.tracker, observed[0], po);
      if (pr.ok && o.bootstrap_screen > 1) {
        // Screening: the frame-0 score ranks the candidates poorly; re-rank the best bootstrap_screen by the
        // same score over all bootstrap frames (tracked from the candidate, raw masks).
        std::vector<std::pair<double, size_t>> order;
        for (size_t k = 0; k < pr.ranked.size() && static_cast<int>(k) < o.bootstrap_screen; ++k) {
          const auto& c = pr.ranked[k];
          const BodyModel scaled = WithGirth(model.Scaled(model.height_m() * c.scale), c.girth);
          order.push_back({ScoreSubjectModel(scaled, rig, o.tracker, c.pose, observed, o.subject_fit.rms_weight), k});
        }
        std::stable_sort(order.begin(), order.end());
        std::vector<PostureInitResult::Ranked> reranked;
        for (const auto& [sc, k] : order) reranked.push_back(pr.ranked[k]);
        log << "screened " << order.size() << " candidates on " << observed.size() << " frames (best "
            << order.front().first << ", was #" << order.front().second + 1 << "); ";
        pr.ranked = reranked;
      }
      if (pr.ok) {
        for (size_t k = 0; k < pr.ranked.size() && static_cast<int>(k) < num_starts; ++k) {
          const auto& c = pr.ranked[k];
          const BodyModel scaled = WithGirth(model.Scaled(model.height_m() * c.scale), c.girth);
          const double csc = score_of(scaled, c.pose, observed[0], &iou);
          log << "posture template #" << k + 1 << ": '" << c.posture << "' heading " << c.heading_deg
              << " deg, scale " << c.scale << " (visual hull height " << pr.hull_height << " m), girth " << c.girth
              << ", score " << csc << " (IoU " << iou << ")";
          if (po.hull_weight > 0) log << ", 3-D hull term " << c.hull << " (posture score " << c.score << ")";
          log << "; ";
          std::ostringstream name;
          name << "posture templates (" << c.posture << ", heading " << c.heading_deg << ", girth " << c.girth << ")";
          Start st{scaled, c.pose, c.scale, name.str()};
          if (k == 0 && csc < best) {  // the posture templates beat the initializer: drop it
            best = csc;
            starts.front() = st;
          } else {
            starts.push_back(st);
          }
        }
        log << pr.candidates << " posture candidates; ";
      } else {
        log << "posture templates failed: " << pr.message << "; ";
      }
    }
    starts.resize(std::min<size_t>(starts.size(), num_starts));
  }
  log << "initialisation " << Seconds(NowMs() - t_init) << "; ";

  // 2. Per start: static objects (the chair), the subject, the static objects again with the fitted model;
  //    the start whose end result scores best on the RAW bootstrap masks (the same for every start) wins.
  struct Fitted {
    BodyModel model;
    Pose pose;
    StaticObjectMask statics;
    double subject_scale = 1, score = 1e30;
    std::string subject_log, log;
  };
  // quick: one static-object pass and the overall scale only (select_scale_steps samples), for the selection.
  // The selection's frames: select_frames of the bootstrap frames, evenly spaced (all when 0).
  std::vector<std::vector<cv::Mat>> observed_quick;
  {
    const int nq = o.select_frames > 0 ? std::min<int>(o.select_frames, observed.size()) : observed.size();
    for (int i = 0; i < nq; ++i)
      observed_quick.push_back(observed[nq > 1 ? i * (observed.size() - 1) / (nq - 1) : 0]);
  }
  auto fit_start = [&](const Start& s0, bool quick) {
    const std::vector<std::vector<cv::Mat>>& frames = quick ? observed_quick : observed;
    Fitted out{s0.model, s0.pose, *statics, s0.init_scale, 1e30, "", ""};
    std::ostringstream flog;
    flog.precision(3);
    BodyModel& m = out.model;
    Pose& pose = out.pose;
    std::vector<std::vector<cv::Mat>> person = frames, predicted;
    auto update_statics = [&]() {
      const std::vector<Pose> poses = TrackFrames(m, rig, o.tracker, pose, person);
      RenderAll(m, rig, poses, &predicted);
      out.statics.Clear();
      for (size_t f = 0; f < frames.size(); ++f) out.statics.Accumulate(frames[f], predicted[f]);
      out.statics.Finish();
      for (size_t f = 0; f < frames.size(); ++f) out.statics.RemoveFrom(frames[f], &person[f]);
      pose = TrackFrames(m, rig, o.tracker, pose, {person[0]}).front();
    };
    double t_phase = NowMs();
    auto phase_done = [&](const char* what) {
      flog << what << " " << Seconds(NowMs() - t_phase) << "; ";
      t_phase = NowMs();
    };
    if (o.static_object_model) {
      for (int it = 0; it < (quick ? 1 : 2); ++it) update_statics();
      phase_done("static objects");
    }
    auto hull_shape_step = [&]() {
      // Part cross-sections from the visual hull of the person masks (hull_shape.h); the hull of a frame does
      // not depend on the model, so it is carved once per frame.
      const int nf = std::clamp(o.hull_shape_frames, 1, static_cast<int>(person.size()));
      std::vector<size_t> idx;
      for (int i = 0; i < nf; ++i) idx.push_back(nf > 1 ? i * (person.size() - 1) / (nf - 1) : 0);
      double dist = 0;
      for (const auto& cam : rig.cameras) dist += (cam.center_in_world() - pose.root_translation_m).norm();
      dist /= std::max<size_t>(1, rig.cameras.size());
      const double step = o.hull_shape_options.voxel_m;
      std::vector<std::vector<Eigen::Vector3d>> voxels;
      for (size_t f : idx)
        voxels.push_back(
            CarveVisualHullAround(rig, person[f], pose.root_translation_m, 0.5 * dist, step, 2 * step).OccupiedCentres());
      for (int it = 0; it < std::max(1, o.hull_shape_iterations); ++it) {
        const std::vector<Pose> poses = nf > 1 ? TrackFrames(m, rig, o.tracker, pose, person) : std::vector<Pose>{pose};
        std::vector<std::vector<PartSection>> per_frame;
        for (size_t i = 0; i < idx.size(); ++i)
          per_frame.push_back(EstimatePartSections(m, poses[idx[i]], voxels[i], &rig, o.hull_shape_options));
        std::string hlog;
        m = ApplyPartSections(m, MergePartSections(per_frame), o.hull_shape_options, &hlog);
        std::replace(hlog.begin(), hlog.end(), '\n', ';');
        flog << "hull shape " << it + 1 << " (" << voxels.front().size() << " voxels in frame " << idx.front()
             << "): " << hlog << " ";
        pose = TrackFrames(m, rig, o.tracker, pose, {person[0], person[0]}).back();
      }
    };
    if (o.hull_shape && o.hull_shape_before_fit && !quick) {
      hull_shape_step();
      phase_done("hull shape");
    }
    if (o.estimate_subject) {
      SubjectFitOptions so = o.subject_fit;
      so.fit_parts = so.fit_parts && o.estimate_parts && (!quick || o.select_parts);
      if (quick) {
        so.scale_steps = std::max(1, o.select_scale_steps);
        so.min_part_step = so.part_step;  // one step size of the descent
      }
      const SubjectFitResult fr = FitSubject(m, rig, o.tracker, pose, person, so);
      m = fr.model;
      pose = fr.pose;
      out.subject_scale = s0.init_scale * fr.scale;
      out.subject_log = fr.log;
      flog << "subject: scale " << fr.scale << ", score " << fr.score_base << " -> " << fr.score_final << " ("
           << fr.evaluations << " models); ";
      phase_done("subject fit");
    }
    if (o.hull_shape && !o.hull_shape_before_fit && !quick) {
      hull_shape_step();
      phase_done("hull shape");
    }
    if (o.static_object_model && !quick && (o.estimate_subject || o.hull_shape)) {
      update_statics();
      phase_done("static objects again");
    }
    double iou = 0, rms = 0;
    out.score = ScoreSubjectModel(m, rig, o.tracker, pose, frames, o.subject_fit.rms_weight, &iou, &rms);
    flog << "end score on the raw masks " << out.score << " (IoU " << iou << ", RMS " << rms << " px); ";
    out.log = flog.str();
    return out;
  };
  if (o.bootstrap_select > 1 && starts.size() > 1) {
    // Selection: short bootstrap per candidate, ranked by its end score on the raw masks.
    const size_t m = std::min<size_t>(starts.size(), o.bootstrap_select);
    std::vector<std::pair<double, size_t>> order;
    for (size_t k = 0; k < m; ++k) {
      const Fitted f = fit_start(starts[k], true);
      order.push_back({f.score, k});
      log << "select #" << k + 1 << " [" << starts[k].method << "]: quick end score " << f.score << "; ";
    }
    std::stable_sort(order.begin(), order.end());
    std::vector<Start> sorted;
    for (const auto& [sc, k] : order) sorted.push_back(starts[k]);
    log << "selected #" << order.front().second + 1 << "; ";
    starts = sorted;
  }
  starts.resize(std::min<size_t>(starts.size(), std::max(1, o.bootstrap_candidates)));
  progress("initialised: " + starts.front().method, true);

  Fitted best;
  int best_index = -1;
  for (size_t k = 0; k < starts.size(); ++k) {
    Fitted f = fit_start(starts[k], false);
    log << "start " << k + 1 << " [" << starts[k].method << "]: " << f.log;
    progress("start " + std::to_string(k + 1) + "/" + std::to_string(starts.size()) + " fitted: score " +
                 std::to_string(f.score),
             true);
    if (best_index < 0 || f.score < best.score) best = std::move(f), best_index = static_cast<int>(k);
  }
  log << "chosen: start " << best_index + 1 << "; ";
  result->summary.init_method = starts[best_index].method;
  result->summary.subject_scale = best.subject_scale;
  result->summary.subject_log = best.subject_log;
  *statics = best.statics;
  if (o.static_object_model) {
    result->summary.static_object_area_px.clear();
    for (int c = 0; c < statics->num_cameras(); ++c) result->summary.static_object_area_px.push_back(statics->area_px(c));
  }
  result->model = best.model;
  *start = best.pose;
  if (end_score)
    *end_score = scored.size() == observed.size()
                     ? best.score
                     : ScoreSubjectModel(best.model, rig, o.tracker, best.pose, scored, o.subject_fit.rms_weight);
  result->summary.notes += log.str();
}

}  // namespace

TrackSessionOptions TrackSessionDefaults() {
  TrackSessionOptions o;
  // The synthetic default of 4 px is below what a cone model reaches on 644x486 footage.
  o.tracker.lost_rms_px = 6.0;
  // Utrecht: 8 instead of 53 losses without it (the person barely moves; a prediction overshoots).
  o.tracker.constant_velocity = false;
  o.temporal_prior_weight = 3000;
  o.jump_reject_mm = 15;
  o.jump_min_gain_px = 0.5;
  // Head, neck and thorax cross-sections from the visual hull after the subject fit, 3 rounds (Utrecht 426
  // frames: 2.45 -> 2.03 px, IoU 0.845/0.769/0.842/0.814 -> 0.874/0.820/0.871/0.829 with 132 background frames;
  // 2.06 -> 2.01 px, 0.884/0.828/0.883/0.836 -> 0.888/0.837/0.890/0.840 with 40).
  o.hull_shape = true;
  o.hull_shape_options.parts = {"head", "neck", "thorax"};
  o.hull_shape_iterations = 3;
  // The tracker's LM settings before session 7 (no reverse term, no extrapolating line search, tracking
  // function tolerance = function_tolerance 3e-3): with the newer library defaults Utrecht tracks worse
  // (3.42 px in session 6; the reverse term alone 2.10-2.27 px, session 5).
  o.tracker.reverse_weight = 0;
  o.tracker.visibility_update_displacement_px = 0;
  o.tracker.lm_extrapolation_max = 0;
  o.tracker.lm_extrapolation_max_extra_rad = 1e9;
  o.tracker.lm_tracking_function_tolerance = -1;
  // ... and no twist soft limits, hence no reset re-fits (session 8; Utrecht with them 2.44 instead of 2.035 px:
  // tracker/BENCHMARKS.md "Session 8", U2).
  o.tracker.twist_soft_limit_weight = 0;
  // ... nor the roll alternatives of a nearly straight limb (session 20): the first 60 frames with 40 background
  // frames (utrecht_accuracy_test) 2.36 px median RMS with them, over the test's 2.2 px bound; the 426-frame run
  // with all background frames tried none of them (poses.csv byte-equal).
  o.tracker.roll_flip_interval = 0;
  // ... nor the initializer's twist-branch choice, which scores with those soft limits (session 10; the
  // initializer's start loses to the posture templates on Utrecht anyway).
  o.tracker.init_prefer_small_twist = false;
  // ... and the uniform rest prior: the model's per-DOF `rest` factors (the hands' and spine's swings eased) help
  // the synthetic CMU clips but not the seated person, whose hands lie on the thighs where no view separates them
  // (session 15, tracker/BENCHMARKS.md AB1: Utrecht 1.850 -> 2.609 px, max 1.96 -> 5.17, p99 joint step 8.9 -> 62.5
  // mm; with the hands at factor 0: 2.379 px, with the spine too: 2.123 px, p99 76.6 mm).
  o.tracker.rest_prior_model_scales = false;
  // Two whole bootstraps, Huber and Cauchy, the better end score kept (session 9: Utrecht 426 frames 2.035 ->
  // 1.85 px, IoU 0.874/0.820/0.871/0.829 -> 0.887/0.835/0.887/0.847, p99 step 14.2 -> 8.9 mm; over 4 bootstrap
  // inputs mean 2.49 -> 2.24 px, the better of the two losses' runs in 3 of 4 and equal in the fourth;
  // tracker/README.md).
  o.bootstrap_losses = {RobustLoss::kHuber, RobustLoss::kCauchy};
  return o;
}

TrackSessionResult RunTrackSession(const TrackSessionOptions& o) {
  const size_t n = o.videos.size();
  if (n == 0) throw std::runtime_error("no input video given");
  if (o.rig.cameras.size() != n) {
    std::ostringstream e;
    e << n << " inputs given but the calibration has " << o.rig.cameras.size()
      << " cameras: give one input per calibrated camera, in the same order";
    throw std::runtime_error(e.str());
  }
  if (!o.masks.empty() && o.masks.size() != n)
    throw std::runtime_error("--masks: " + std::to_string(o.masks.size()) + " given, one per camera (" +
                             std::to_string(n) + ") expected");
  if (o.masks.empty() && o.backgrounds.size() != n)
    throw std::runtime_error("--background: " + std::to_string(o.backgrounds.size()) +
                             " given, one per camera (" + std::to_string(n) + ") expected (or give --masks)");
  auto progress = [&](const std::string& s, bool final) {
    if (o.progress) o.progress(s, final);
  };

  TrackSessionResult result{o.model, o.rig, {}, {}, {}, {}, 25};
  for (const auto& c : o.rig.cameras) result.camera_names.push_back(c.name());
  if (!o.report_dir.empty()) fs::create_directories(o.report_dir);

  // Background models.
  Segmenter seg;
  if (o.masks.empty()) {
    FrameSources bg(o.backgrounds);
    seg.models.assign(n, BackgroundModel(o.silhouette));
    std::vector<cv::Mat> frames;
    int count = 0;
    while ((o.max_background_frames == 0 || count < o.max_background_frames) && bg.Read(&frames)) {
      if (count == 0) CheckSizes(frames, o.rig, o.backgrounds);
      for (size_t c = 0; c < n; ++c) seg.models[c].AddFrame(frames[c]);
      ++count;
    }
    if (count == 0) throw std::runtime_error("--background: no frame could be read from " + o.backgrounds[0]);
    for (auto& m : seg.models) m.Finish();
    progress("background learnt from " + std::to_string(count) + " frames per camera", true);
  }

  FrameSources src(o.masks.empty() ? o.videos : o.masks);
  std::unique_ptr<FrameSources> images;  // the videos, for overlays, when masks are the input
  if (!o.masks.empty()) images = std::make_unique<FrameSources>(o.videos);
  {
    cv::VideoCapture probe(o.videos[0]);
    const double fps = probe.get(cv::CAP_PROP_FPS);
    result.fps = o.fps > 0 ? o.fps : (fps > 1 && fps < 1000 ? fps : 25.0);
  }
  const std::vector<int> counts = src.FrameCounts();
  int total = o.max_frames;
  if (counts[0] > 0) total = total > 0 ? std::min(total, counts[0]) : counts[0];

  // Report outputs.
  std::ofstream frames_csv, poses_csv;
  cv::VideoWriter video;
  std::vector<cv::Mat> sheet_rows, mismatch_rows, body_views;
  std::vector<cv::Rect> crops;  // contact sheet crop per camera
  const bool report = !o.report_dir.empty();
  const auto param_names = o.model.ParamNames();
  if (report) {
    frames_csv.open(o.report_dir + "/frames.csv");
    frames_csv << "frame,status,initialised,jump_rejected,iterations,rms_px";
    for (const auto& c : result.camera_names) frames_csv << ",rms_px_" << c;
    for (const auto& c : result.camera_names) frames_csv << ",iou_" << c;
    for (const auto& c : result.camera_names) frames_csv << ",raw_iou_" << c;
    for (const auto& c : result.camera_names) frames_csv << ",mask_area_px_" << c;
    frames_csv << ",joint_step_mm,ms_silhouette,ms_track\n";
  }

  // Bootstrap: initialisation, static objects, subject fit on the first frames.
  StaticObjectMask statics(static_cast<int>(n), o.static_objects);
  Pose start_pose;
  RobustLoss track_loss = o.tracker.robust_loss;
  {
    const double tb = NowMs();
    // The bootstrap variants: every loss of bootstrap_losses (or the tracker's own) x every frame count of
    // bootstrap_frame_variants (or bootstrap_frames).
    struct Variant {
      RobustLoss loss;
      int frames;
    };
    std::vector<Variant> variants;
    const std::vector<RobustLoss> losses =
        o.bootstrap_losses.empty() ? std::vector<RobustLoss>{o.tracker.robust_loss} : o.bootstrap_losses;
    const std::vector<int> frame_counts =
        o.bootstrap_frame_variants.empty() ? std::vector<int>{o.bootstrap_frames} : o.bootstrap_frame_variants;
    for (int f : frame_counts)
      for (RobustLoss l : losses) variants.push_back({l, std::max(1, f)});
    auto variant_name = [&](const Variant& v) {
      std::string name = std::string(RobustLossName(v.loss)) + " loss";
      if (frame_counts.size() > 1) name += ", " + std::to_string(v.frames) + " frames";
      return name;
    };
    if (variants.size() == 1) {
      TrackSessionOptions b = o;
      b.tracker.robust_loss = track_loss = variants[0].loss;
      b.bootstrap_frames = variants[0].frames;
      Bootstrap(b, seg, &result, &statics, &start_pose, progress, nullptr);
    } else {
      // One whole bootstrap per variant; the best end score wins (the same measure, (1 - IoU) + w RMS on the raw
      // masks of the same frames (the largest frame count's), each at the pose its own loss refines: as that
      // loss will track). The bootstraps are independent (each reads its own frames; the segmenter is
      // read-only), so they run on up to bootstrap_threads threads; the result does not depend on the count.
      int score_frames = 0;
      for (const Variant& v : variants) score_frames = std::max(score_frames, v.frames);
      if (frame_counts.size() == 1) score_frames = 0;  // all on their own (identical) frames
      struct Run {
        TrackSessionResult result;
        StaticObjectMask statics;
        Pose pose;
        double score = 0;
        std::exception_ptr error;
      };
      const size_t runs_n = variants.size();
      std::vector<Run> runs;
      runs.reserve(runs_n);
      for (size_t k = 0; k < runs_n; ++k) {
        runs.push_back({result, StaticObjectMask(static_cast<int>(n), o.static_objects), Pose(), 0, nullptr});
        runs.back().result.summary.notes.clear();
      }
      std::mutex progress_mutex;
      auto run_one = [&](size_t k) {
        const std::string name = variant_name(variants[k]);
        auto tagged = [&](const std::string& line, bool final) {
          std::lock_guard<std::mutex> lock(progress_mutex);
          progress("bootstrap (" + name + "): " + line, final);
        };
        try {
          TrackSessionOptions b = o;
          b.tracker.robust_loss = variants[k].loss;
          b.bootstrap_frames = variants[k].frames;
          Bootstrap(b, seg, &runs[k].result, &runs[k].statics, &runs[k].pose, tagged, &runs[k].score, score_frames);
          tagged("end score " + std::to_string(runs[k].score), true);
        } catch (...) {
          runs[k].error = std::current_exception();
        }
      };
      const size_t threads = std::clamp<size_t>(
          o.bootstrap_threads > 0 ? o.bootstrap_threads : std::max(1u, std::thread::hardware_concurrency()), 1, runs_n);
      for (size_t first = 0; first < runs_n; first += threads) {
        std::vector<std::thread> pool;
        for (size_t k = first + 1; k < std::min(runs_n, first + threads); ++k) pool.emplace_back(run_one, k);
        run_one(first);
        for (auto& t : pool) t.join();
      }
      for (const Run& r : runs)
        if (r.error) std::rethrow_exception(r.error);
      size_t best = 0;
      std::string notes;
      for (size_t k = 0; k < runs_n; ++k) {
        std::ostringstream score;
        score << runs[k].score;
        notes += "bootstrap with the " + variant_name(variants[k]) + ": " + runs[k].result.summary.notes +
                 "end score " + score.str() + "; ";
        if (runs[k].score < runs[best].score) best = k;
      }
      track_loss = variants[best].loss;
      const std::string kept = result.summary.notes;
      result = std::move(runs[best].result);
      result.summary.notes = kept + notes + "chosen: the " +
                             (frame_counts.size() > 1 ? "bootstrap with the " + variant_name(variants[best])
                                                      : variant_name(variants[best]) + "'s bootstrap") +
                             ". ";
      statics = std::move(runs[best].statics);
      start_pose = runs[best].pose;
    }
    result.summary.notes += "bootstrap " + std::to_string(static_cast<int>(NowMs() - tb)) + " ms. ";
  }
  // Losses are handled here: the tracker's own re-initialisation is replaced by the posture
  // templates at the fitted scale (the incremental initializer fails on the seated, chair-merged
  // silhouettes), so that the re-initialised pose is one of the fitted model.
  TrackerOptions track_options = o.tracker;
  track_options.robust_loss = track_loss;
  track_options.auto_reinitialise = false;
  if (o.temporal_prior_weight > 0) track_options.prior_weight = o.temporal_prior_weight;
  if (o.tracking_reverse_weight > 0) track_options.reverse_weight = o.tracking_reverse_weight;
  if (o.tracking_robust_loss) track_options.robust_loss = *o.tracking_robust_loss;
  result.summary.tracking_loss = RobustLossName(track_options.robust_loss);
  auto tracker = std::make_unique<Tracker>(result.model, o.rig, track_options);
  tracker->SetPose(start_pose);
  PostureInitOptions reinit;
  reinit.scales = {1.0};
  if (report && tracker) {
    poses_csv.open(o.report_dir + "/poses.csv");
    poses_csv << "frame";
    for (const auto& p : param_names) poses_csv << "," << p;
    for (const auto& part : result.model.parts())
      poses_csv << "," << part.name << ".x," << part.name << ".y," << part.name << ".z";
    poses_csv << "\n";
    poses_csv << std::setprecision(9);
  }

  KinematicsData fk(result.model);
  std::vector<cv::Mat> inputs, frames_img, masks, predicted(n), track_masks, person_masks;
  std::vector<Eigen::Vector3d> prev_joints;
  double rms_ema = -1;  // running RMS of the tracked frames (jump rejection)
  const double t_start = NowMs();
  for (int f = 0; total <= 0 || f < total; ++f) {
    if (!src.Read(&inputs)) break;
    if (images) {
      if (!images->Read(&frames_img)) break;
    } else {
      frames_img = inputs;
    }
    if (f == 0) CheckSizes(inputs, o.rig, o.masks.empty() ? o.videos : o.masks);
    FrameRecord rec;
    rec.frame = f;
    double t0 = NowMs();
    seg.Run(inputs, &masks);
    double t1 = NowMs();
    rec.ms_silhouette = t1 - t0;
    for (const cv::Mat& m : masks) rec.mask_area_px.push_back(cv::countNonZero(m));
    if (tracker) {
      // Static objects: inside them the observation is replaced by the prediction at the start pose.
      if (statics.ready()) {
        statics.RemoveFrom(masks, &person_masks);
        if (o.static_fill) {
          ForwardKinematics(result.model, tracker->pose(), &fk);
          for (size_t c = 0; c < n; ++c) RenderSilhouette(result.model, fk, o.rig.cameras[c], &predicted[c]);
          statics.Apply(masks, predicted, &track_masks);
        } else {
          track_masks = person_masks;
        }
      } else {
        track_masks = masks;
        person_masks = masks;
      }
      const Pose start = tracker->pose();
      FrameResult fr = tracker->Track(track_masks);
      bool jump_rejected = false;
      if (o.jump_reject_mm > 0 && fr.status == TrackStatus::kTracking && !prev_joints.empty()) {
        // Temporal stability: a large joint motion that barely lowers the residual is a flip between two
        // local optima of an ambiguous limb, not a motion; keep the start pose (the previous estimate).
        ForwardKinematics(result.model, fr.pose, &fk);
        const std::vector<Eigen::Vector3d> fitted_joints = JointCentres(fk);
        ForwardKinematics(result.model, start, &fk);
        const std::vector<Eigen::Vector3d> start_joints = JointCentres(fk);
        double step = 0;
        for (size_t j = 0; j < fitted_joints.size(); ++j)
          step = std::max(step, 1000 * (fitted_joints[j] - start_joints[j]).norm());
        // Only while the start pose still explains the frame about as well as the recent frames did: when the
        // observation changed (the start pose's RMS rose), the fit's move is accepted.
        const bool start_still_fits = rms_ema > 0 && fr.initial_rms_px <= rms_ema + o.jump_min_gain_px;
        if (step > o.jump_reject_mm && start_still_fits && fr.initial_rms_px - fr.rms_px < o.jump_min_gain_px) {
          const FitStats st = EvaluatePose(result.model, o.rig, track_options, track_masks, start);
          tracker->SetPose(start);
          fr.pose = start;
          fr.rms_px = st.rms_px;
          fr.rms_px_per_camera = st.rms_px_per_camera;
          jump_rejected = true;
        }
      }
      if (fr.status != TrackStatus::kTracking && o.tracker.auto_reinitialise) {
        const PostureInitResult pr = InitialiseFromPostures(result.model, o.rig, track_options, track_masks, reinit);
        if (pr.ok) {
          tracker->SetPose(pr.pose);
          fr.pose = pr.pose;
          fr.rms_px = pr.rms_px;
          fr.initialised = true;
          fr.status = TrackStatus::kReinitialising;
        }
      }
      rec.ms_track = NowMs() - t1;
      rec.tracked = true;
      rec.status = fr.status;
      rec.initialised = fr.initialised || f == 0;  // frame 0: initialised by the bootstrap
      rec.jump_rejected = jump_rejected;
      if (fr.status == TrackStatus::kTracking) rms_ema = rms_ema < 0 ? fr.rms_px : 0.9 * rms_ema + 0.1 * fr.rms_px;
      rec.rms_px = fr.rms_px;
      rec.rms_px_per_camera = fr.rms_px_per_camera;
      rec.iterations = fr.iterations;
      rec.pose = fr.pose;
      ForwardKinematics(result.model, fr.pose, &fk);
      rec.joints_in_world = JointCentres(fk);
      for (size_t c = 0; c < n; ++c) {
        RenderSilhouette(result.model, fk, o.rig.cameras[c], &predicted[c]);
        rec.iou_per_camera.push_back(MaskIoU(predicted[c], person_masks[c]));
        rec.raw_iou_per_camera.push_back(MaskIoU(predicted[c], masks[c]));
      }
      if (!prev_joints.empty())
        for (size_t j = 0; j < rec.joints_in_world.size(); ++j)
          rec.joint_step_mm = std::max(rec.joint_step_mm, 1000 * (rec.joints_in_world[j] - prev_joints[j]).norm());
      prev_joints = rec.joints_in_world;
    }
    // Report rows.
    if (report) {
      frames_csv << f << "," << (rec.tracked ? TrackStatusName(rec.status) : "silhouette_only") << ","
                 << rec.initialised << "," << rec.jump_rejected << "," << rec.iterations << "," << rec.rms_px;
      for (size_t c = 0; c < n; ++c)
        frames_csv << "," << (c < rec.rms_px_per_camera.size() ? rec.rms_px_per_camera[c] : 0.0);
      for (size_t c = 0; c < n; ++c) frames_csv << "," << (c < rec.iou_per_camera.size() ? rec.iou_per_camera[c] : 0.0);
      for (size_t c = 0; c < n; ++c)
        frames_csv << "," << (c < rec.raw_iou_per_camera.size() ? rec.raw_iou_per_camera[c] : 0.0);
      for (size_t c = 0; c < n; ++c) frames_csv << "," << rec.mask_area_px[c];
      frames_csv << "," << rec.joint_step_mm << "," << rec.ms_silhouette << "," << rec.ms_track << "\n";
      if (rec.tracked) {
        const Eigen::VectorXd v = rec.pose.ToVector();
        poses_csv << f;
        for (int i = 0; i < v.size(); ++i) poses_csv << "," << v[i];
        for (const auto& j : rec.joints_in_world) poses_csv << "," << j.x() << "," << j.y() << "," << j.z();
        poses_csv << "\n";
      }
      const bool sheet = f % std::max(1, o.contact_sheet_every) == 0;
      const bool vid = o.write_video && (o.video_max_frames <= 0 || f < o.video_max_frames);
      if (sheet || vid) {
        std::vector<cv::Mat> views;
        for (size_t c = 0; c < n; ++c)
          views.push_back(DrawOverlay(frames_img[c], masks[c], rec.tracked ? predicted[c] : cv::Mat()));
        std::ostringstream label;
        label << "frame " << f;
        if (rec.tracked)
          label << "  " << TrackStatusName(rec.status) << "  rms " << std::fixed << std::setprecision(2)
                << rec.rms_px << " px";
        if (sheet) {
          // Crops around the person (box of the first frame's masks, fixed), at a common height.
          if (crops.empty())
            for (size_t c = 0; c < n; ++c) {
              cv::Rect box = cv::boundingRect(masks[c]);
              if (box.area() == 0) box = cv::Rect(0, 0, masks[c].cols, masks[c].rows);
              const int m = std::max(20, box.height / 5);
              box = cv::Rect(box.x - m, box.y - m, box.width + 2 * m, box.height + 2 * m) &
                    cv::Rect(0, 0, masks[c].cols, masks[c].rows);
              crops.push_back(box);
            }
          std::vector<cv::Mat> cropped;
          for (size_t c = 0; c < n; ++c) {
            cv::Mat v = views[c](crops[c]).clone();
            if (statics.ready()) {
              std::vector<std::vector<cv::Point>> cs;
              cv::findContours(statics.mask(static_cast<int>(c))(crops[c]).clone(), cs, cv::RETR_LIST,
                               cv::CHAIN_APPROX_NONE);
              cv::drawContours(v, cs, -1, cv::Scalar(255, 160, 0), 1, cv::LINE_8);
            }
            cropped.push_back(ToSheetHeight(v));
          }
          sheet_rows.push_back(Row(cropped, 1.0, label.str()));
          if (rec.tracked) {
            std::vector<cv::Mat> diffs;
            for (size_t c = 0; c < n; ++c) {
              const cv::Mat v = DrawMismatch(person_masks[c], predicted[c],
                                             statics.ready() ? statics.mask(static_cast<int>(c)) : cv::Mat());
              diffs.push_back(ToSheetHeight(v(crops[c])));
            }
            mismatch_rows.push_back(Row(diffs, 1.0, label.str()));
          }
        }
        if (vid) {
          cv::Mat tile = Tile(views, n == 4 ? 0.5 : 1.0, label.str());
          if (!video.isOpened()) {
            video.open(o.report_dir + "/overlays.avi", cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), result.fps,
                       tile.size());
            if (!video.isOpened()) result.summary.notes += "overlays.avi could not be opened for writing. ";
          }
          if (video.isOpened()) video.write(tile);
        }
      }
      if (f == 0) {
        for (size_t c = 0; c < n; ++c) {
          cv::imwrite(o.report_dir + "/silhouette_" + result.camera_names[c] + "_f0.png", masks[c]);
          if (rec.tracked)
            cv::imwrite(o.report_dir + "/prediction_" + result.camera_names[c] + "_f0.png", predicted[c]);
        }
      }
    }
    result.frames.push_back(std::move(rec));
    const FrameRecord& r = result.frames.back();
    std::ostringstream line;
    line << "frame " << f + 1 << "/" << (total > 0 ? std::to_string(total) : "?") << "  ";
    if (r.tracked)
      line << TrackStatusName(r.status) << "  rms " << std::fixed << std::setprecision(2) << r.rms_px << " px  iter "
           << r.iterations << "  ";
    line << std::fixed << std::setprecision(1) << (r.ms_silhouette + r.ms_track) << " ms/frame";
    progress(line.str(), false);
  }
  if (result.frames.empty()) throw std::runtime_error(o.videos[0] + ": no frame could be read");
  result.summary = [&] {
    TrackSummary s = Summarise(result.frames, static_cast<int>(n));
    s.notes = result.summary.notes;
    s.subject_scale = result.summary.subject_scale;
    s.subject_log = result.summary.subject_log;
    s.init_method = result.summary.init_method;
    s.tracking_loss = result.summary.tracking_loss;
    s.static_object_area_px = result.summary.static_object_area_px;
    return s;
  }();
  progress("tracked " + std::to_string(result.frames.size()) + " frames in " +
               std::to_string(static_cast<int>((NowMs() - t_start) / 1000)) + " s",
           true);

  if (report) {
    const std::string d = o.report_dir;
    result.files = {d + "/summary.json", d + "/frames.csv"};
    if (poses_csv.is_open()) result.files.push_back(d + "/poses.csv");
    if (!sheet_rows.empty()) {
      cv::Mat sheet;
      cv::vconcat(sheet_rows, sheet);
      cv::imwrite(d + "/contact_sheet.png", sheet);
      result.files.push_back(d + "/contact_sheet.png");
    }
    if (!mismatch_rows.empty()) {
      cv::Mat sheet;
      cv::vconcat(mismatch_rows, sheet);
      cv::imwrite(d + "/mismatch_sheet.png", sheet);
      result.files.push_back(d + "/mismatch_sheet.png");
    }
    if (video.isOpened()) {
      video.release();
      result.files.push_back(d + "/overlays.avi");
    }
    if (tracker) {
      std::vector<cv::Mat> rows;
      const int nf = static_cast<int>(result.frames.size());
      for (int k : {0, nf / 3, 2 * nf / 3, nf - 1})
        rows.push_back(BodyViews(result.model, result.frames[k].pose, "frame " + std::to_string(k)));
      cv::Mat bv;
      cv::vconcat(rows, bv);
      cv::imwrite(d + "/body_views.png", bv);
      result.files.push_back(d + "/body_views.png");
      // The model the frames were tracked with (after the subject fit and the hull shape): `--model` of a later
      // run of the same subject (with --no-subject-fit) starts from it.
      std::ofstream model_file(d + "/subject.body");
      std::string text = result.model.ToText();
      text.insert(text.find('\n') + 1, "# the subject model fitted by conetrack track: " + result.summary.init_method + "\n");
      model_file << text;
      if (!model_file) throw std::runtime_error(d + "/subject.body: cannot write");
      result.files.push_back(d + "/subject.body");
    }
    std::ofstream(d + "/summary.json") << SummaryJson(result);
  }
  return result;
}

}  // namespace conetrack::tracker
