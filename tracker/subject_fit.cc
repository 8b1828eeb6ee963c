// Subject fitting and static foreground objects; see subject_fit.h.
#include "tracker/subject_fit.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <sstream>
#include <stdexcept>

#include <opencv2/imgproc.hpp>

#include "tracker/render.h"
#include "tracker/silhouette.h"

namespace conetrack::tracker {

// ---- StaticObjectMask --------------------------------------------------------

bool StaticObjectOptions::IsValid(std::string* error) const {
  std::string e;
  if (!(explain_margin_px >= 0)) e = "explain_margin_px must be >= 0";
  else if (!(min_fraction > 0 && min_fraction <= 1)) e = "min_fraction must be in (0, 1]";
  else if (min_area_px < 0) e = "min_area_px must be >= 0";
  if (error) *error = e.empty() ? "" : "StaticObjectOptions: " + e;
  return e.empty();
}

StaticObjectMask::StaticObjectMask(int num_cameras, StaticObjectOptions options)
    : options_(options), counts_(num_cameras), masks_(num_cameras) {
  std::string error;
  if (!options.IsValid(&error)) throw std::invalid_argument(error);
}

void StaticObjectMask::Clear() {
  for (auto& c : counts_) c.release();
  for (auto& m : masks_) m.release();
  frames_ = 0;
  ready_ = false;
}

void StaticObjectMask::Accumulate(const std::vector<cv::Mat>& observed, const std::vector<cv::Mat>& predicted) {
  if (observed.size() != counts_.size() || predicted.size() != counts_.size())
    throw std::invalid_argument("StaticObjectMask::Accumulate: one observed and one predicted mask per camera");
  const int r = static_cast<int>(std::ceil(options_.explain_margin_px));
  const cv::Mat kernel =
      r > 0 ? cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(2 * r + 1, 2 * r + 1)) : cv::Mat();
  cv::Mat explained, unexplained;
  for (size_t c = 0; c < counts_.size(); ++c) {
    if (observed[c].size() != predicted[c].size())
      throw std::invalid_argument("StaticObjectMask::Accumulate: observed and predicted sizes differ in camera " +
                                  std::to_string(c));
    if (counts_[c].empty()) counts_[c] = cv::Mat::zeros(observed[c].size(), CV_16UC1);
    if (r > 0) cv::dilate(predicted[c], explained, kernel);
    else explained = predicted[c];
    unexplained = (observed[c] != 0) & (explained == 0);
    cv::add(counts_[c], cv::Scalar(1), counts_[c], unexplained);
  }
  ++frames_;
}

void StaticObjectMask::Finish() {
  if (frames_ == 0) return;
  const double need = std::max(1.0, options_.min_fraction * frames_ - 1e-9);
  for (size_t c = 0; c < counts_.size(); ++c) {
    if (counts_[c].empty()) continue;
    cv::Mat m = counts_[c] >= need;
    // Drop specks: connected pieces below min_area_px.
    cv::Mat labels, stats, centroids;
    const int n = cv::connectedComponentsWithStats(m, labels, stats, centroids, 8, CV_32S);
    for (int i = 1; i < n; ++i)
      if (stats.at<int>(i, cv::CC_STAT_AREA) < options_.min_area_px) m.setTo(0, labels == i);
    masks_[c] = m;
  }
  ready_ = true;
}

int StaticObjectMask::area_px(int camera) const {
  const cv::Mat& m = masks_.at(camera);
  return m.empty() ? 0 : cv::countNonZero(m);
}

void StaticObjectMask::Apply(const std::vector<cv::Mat>& observed, const std::vector<cv::Mat>& predicted,
                             std::vector<cv::Mat>* out) const {
  out->resize(observed.size());
  for (size_t c = 0; c < observed.size(); ++c) {
    if (!ready_ || c >= masks_.size() || masks_[c].empty()) {
      if (&(*out)[c] != &observed[c]) (*out)[c] = observed[c].clone();
      continue;
    }
    const cv::Mat& C = masks_[c];
    cv::Mat m = observed[c].clone();
    m.setTo(0, C);
    if (c < predicted.size() && !predicted[c].empty()) m.setTo(255, C & predicted[c]);
    (*out)[c] = m;
  }
}

void StaticObjectMask::RemoveFrom(const std::vector<cv::Mat>& observed, std::vector<cv::Mat>* out) const {
  Apply(observed, {}, out);
}

// ---- Subject fitting -----------------------------------------------------------

bool SubjectFitOptions::IsValid(std::string* error) const {
  std::string e;
  if (!(min_scale > 0 && max_scale >= min_scale)) e = "need 0 < min_scale <= max_scale";
  else if (scale_steps < 1) e = "scale_steps must be >= 1";
  else if (!(part_step > 0 && min_part_step > 0 && min_part_step <= part_step))
    e = "need 0 < min_part_step <= part_step";
  else if (!(max_part_change > 0 && max_part_change < 1)) e = "max_part_change must be in (0, 1)";
  else if (!(max_axis_change > 0 && max_axis_change < 1)) e = "max_axis_change must be in (0, 1)";
  else if (!(rms_weight >= 0)) e = "rms_weight must be >= 0";
  if (error) *error = e.empty() ? "" : "SubjectFitOptions: " + e;
  return e.empty();
}

double ScoreSubjectModel(const BodyModel& model, const calib::Rig& rig, const TrackerOptions& options,
                         const Pose& start, const std::vector<std::vector<cv::Mat>>& masks, double rms_weight,
                         double* mean_iou, double* mean_rms_px, Pose* first_pose) {
  TrackerOptions o = options;
  o.auto_reinitialise = false;
  o.constant_velocity = false;  // the fitting frames need not be consecutive
  Tracker tracker(model, rig, o);
  tracker.SetPose(start);
  KinematicsData fk(model);
  cv::Mat rendered;
  double sum_iou = 0, sum_rms = 0;
  int n_iou = 0, n_rms = 0;
  for (size_t f = 0; f < masks.size(); ++f) {
    FrameResult r = tracker.Track(masks[f]);
    if (r.status != TrackStatus::kTracking) {
      // Lost: the candidate explains the frames badly. Score it at the start pose.
      tracker.SetPose(start);
      r.pose = start;
      r.rms_px = std::max(r.rms_px, options.lost_rms_px);
    }
    if (f == 0 && first_pose) *first_pose = r.pose;
    sum_rms += r.rms_px;
    ++n_rms;
    ForwardKinematics(model, r.pose, &fk);
    for (size_t c = 0; c < rig.cameras.size(); ++c) {
      RenderSilhouette(model, fk, rig.cameras[c], &rendered);
      sum_iou += MaskIoU(rendered, masks[f][c]);
      ++n_iou;
    }
  }
  const double iou = n_iou ? sum_iou / n_iou : 0;
  const double rms = n_rms ? sum_rms / n_rms : 0;
  if (mean_iou) *mean_iou = iou;
  if (mean_rms_px) *mean_rms_px = rms;
  return (1 - iou) + rms_weight * rms;
}

std::vector<SubjectFitResult::Group> SubjectPartGroups(const BodyModel& model, bool split_torso, bool per_side) {
  std::map<std::string, std::vector<int>> by_name;
  std::vector<std::string> order;
  for (int p = 0; p < model.num_parts(); ++p) {
    std::string name = model.parts()[p].name;
    if (!per_side && (name.rfind("l_", 0) == 0 || name.rfind("r_", 0) == 0)) name = name.substr(2);
    if (!split_torso && (name == "pelvis" || name == "abdomen" || name == "thorax")) name = "torso";
    if (!by_name.count(name)) order.push_back(name);
    by_name[name].push_back(p);
  }
  std::vector<SubjectFitResult::Group> groups;
  for (const auto& n : order) groups.push_back({n, by_name[n], 1.0, 1.0, 1.0, 1.0});
  return groups;
}

namespace {

BodyModel ApplyGroups(const BodyModel& scaled, const std::vector<SubjectFitResult::Group>& groups) {
  BodyModel m = scaled;
  for (const auto& g : groups)
    if (g.length_scale != 1 || g.radius_scale != 1 || g.a_scale != 1 || g.b_scale != 1)
      for (int p : g.parts)
        m = m.WithPartScale(p, g.length_scale, g.radius_scale * g.a_scale, g.radius_scale * g.b_scale);
  return m;
}

}  // namespace

SubjectFitResult FitSubject(const BodyModel& base, const calib::Rig& rig, const TrackerOptions& options,
                            const Pose& start, const std::vector<std::vector<cv::Mat>>& masks,
                            const SubjectFitOptions& fo) {
  std::string error;
  if (!fo.IsValid(&error)) throw std::invalid_argument(error);
  if (masks.empty()) throw std::invalid_argument("FitSubject: no frame to fit");
  SubjectFitResult res{base, 1.0, SubjectPartGroups(base, fo.fit_axes && fo.split_torso, fo.per_side), 0, 0, 0, 0, 0, start, 0, ""};
  std::ostringstream log;
  log.precision(4);
  auto score = [&](const BodyModel& m, double* iou = nullptr, double* rms = nullptr, Pose* first = nullptr) {
    ++res.evaluations;
    return ScoreSubjectModel(m, rig, options, start, masks, fo.rms_weight, iou, rms, first);
  };
  double iou = 0, rms = 0;
  res.score_base = score(base, &iou, &rms);
  log << "base model: score " << res.score_base << " (IoU " << iou << ", RMS " << rms << " px)\n";

  // (a) Overall scale: samples, then a parabola through the best one and its neighbours.
  const int n = fo.scale_steps;
  std::vector<double> s(n), v(n);
  int best = 0;
  for (int i = 0; i < n; ++i) {
    s[i] = n == 1 ? fo.min_scale : fo.min_scale + (fo.max_scale - fo.min_scale) * i / (n - 1);
    v[i] = std::abs(s[i] - 1.0) < 1e-12 ? res.score_base : score(base.Scaled(base.height_m() * s[i]));
    if (v[i] < v[best]) best = i;
  }
  double scale = s[best], best_score = v[best];
  if (best > 0 && best < n - 1) {
    const double den = v[best - 1] - 2 * v[best] + v[best + 1];
    if (den > 1e-12) {
      const double h = s[best + 1] - s[best];
      const double sp = s[best] + 0.5 * h * (v[best - 1] - v[best + 1]) / den;
      const double vp = score(base.Scaled(base.height_m() * sp));
      if (vp < best_score) scale = sp, best_score = vp;
    }
  }
  res.scale = scale;
  res.score_scaled = best_score;
  log << "overall scale " << scale << " (height " << base.height_m() * scale << " m): score " << best_score << "\n";
  const BodyModel scaled = base.Scaled(base.height_m() * scale);

  // (b) Part groups: coordinate descent on (length, radius) per group, halving the step.
  double current = best_score;
  if (fo.fit_parts) {
    for (double step = fo.part_step; step >= fo.min_part_step - 1e-12; step *= 0.5) {
      bool improved = true;
      for (int round = 0; improved && round < 2; ++round) {
        improved = false;
        for (auto& g : res.groups) {
          const bool axes = fo.fit_axes && std::find(fo.axes_groups.begin(), fo.axes_groups.end(), g.name) !=
                                               fo.axes_groups.end();
          for (int which = 0; which < (axes ? 4 : 2); ++which) {
            double& value = which == 0 ? g.length_scale
                            : which == 1 ? g.radius_scale
                            : which == 2 ? g.a_scale
                                         : g.b_scale;
            const double limit = which >= 2 ? fo.max_axis_change : fo.max_part_change;
            for (double dir : {+1.0, -1.0}) {
              bool moved = false;
              // One step, or (extend_moves) steps in the same direction while the score keeps falling.
              for (int k = 0; k < (fo.extend_moves ? 8 : 1); ++k) {
                const double old = value;
                const double cand = old * (1 + dir * step);
                if (std::abs(cand - 1) > limit) break;
                value = cand;
                const double sc = score(ApplyGroups(scaled, res.groups));
                if (sc < current - 1e-4) {
                  current = sc;
                  improved = moved = true;
                  static const char* const kWhat[] = {" length ", " radius ", " a ", " b "};
                  log << g.name << kWhat[which] << cand << ": score " << sc << "\n";
                  continue;
                }
                value = old;
                break;
              }
              if (moved) break;  // keep it; next parameter
            }
          }
        }
      }
    }
  }
  res.model = ApplyGroups(scaled, res.groups);
  res.score_final = score(res.model, &res.iou_final, &res.rms_final_px, &res.pose);
  log << "final: score " << res.score_final << " (IoU " << res.iou_final << ", RMS " << res.rms_final_px << " px), "
      << res.evaluations << " models scored\n";
  res.log = log.str();
  return res;
}

}  // namespace conetrack::tracker
