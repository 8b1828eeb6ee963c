#include "tracker/evaluation.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <limits>
#include <nlohmann/json.hpp>
#include <numeric>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <stdexcept>

#include "calib/synthetic_rig.h"
#include "tracker/build_info.h"
#include "tracker/bvh.h"
#include "tracker/contour_draw.h"
#include "tracker/plot.h"
#include "tracker/retarget.h"

namespace conetrack::tracker {
namespace {

constexpr double kRadToDeg = 180.0 / M_PI;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

double Mean(const std::vector<double>& v) {
  return v.empty() ? 0.0 : std::accumulate(v.begin(), v.end(), 0.0) / static_cast<double>(v.size());
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  const size_t n = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + n, v.end());
  if (v.size() % 2) return v[n];
  const double hi = v[n];
  return 0.5 * (hi + *std::max_element(v.begin(), v.begin() + n));
}

double Max(const std::vector<double>& v) { return v.empty() ? 0.0 : *std::max_element(v.begin(), v.end()); }

using Clock = std::chrono::steady_clock;

// The DOFs whose trajectories the report plots (paper Figs. 6 and 7).
std::vector<TrackedDof> PlottedDofs(const BodyModel& m) {
  std::vector<TrackedDof> out;
  for (const char* n : {"l_forearm.flex", "l_forearm.twist", "r_forearm.flex", "r_forearm.twist", "l_upperarm.flex",
                        "l_upperarm.abd", "l_upperarm.twist", "r_upperarm.flex", "r_upperarm.abd", "r_upperarm.twist"}) {
    const int d = m.DofIndex(n);
    if (d >= 0) out.push_back({n, d});
  }
  return out;
}

std::string Fixed(double v, int decimals) {
  std::ostringstream o;
  o << std::fixed << std::setprecision(decimals) << v;
  return o.str();
}

}  // namespace

double WrapAngle(double a) {
  a = std::remainder(a, 2 * M_PI);  // [-pi, pi]
  return a <= -M_PI ? a + 2 * M_PI : a;
}

PoseError ComparePoses(const BodyModel& est_model, const Pose& estimate, const BodyModel& truth_model,
                       const Pose& truth) {
  if (est_model.num_parts() != truth_model.num_parts() || est_model.num_joint_dofs() != truth_model.num_joint_dofs() ||
      estimate.joint_angles_rad.size() != est_model.num_joint_dofs() ||
      truth.joint_angles_rad.size() != truth_model.num_joint_dofs())
    throw std::invalid_argument("ComparePoses: the estimate and the truth have different parts or DOFs");
  PoseError e;
  const int nd = est_model.num_joint_dofs();
  e.angle_error_deg.resize(nd);
  e.joint_error_mm.resize(est_model.num_parts());
  for (int d = 0; d < nd; ++d) {
    const double err = std::abs(WrapAngle(estimate.joint_angles_rad[d] - truth.joint_angles_rad[d])) * kRadToDeg;
    e.angle_error_deg[d] = err;
    e.mean_angle_error_deg += err;
    e.max_angle_error_deg = std::max(e.max_angle_error_deg, err);
  }
  if (nd > 0) e.mean_angle_error_deg /= nd;
  int n_no_twist = 0;
  for (int d = 0; d < nd; ++d) {
    const std::string& name = est_model.dofs()[d].name;
    if (name.size() >= 6 && name.compare(name.size() - 6, 6, ".twist") == 0) continue;
    e.mean_angle_error_no_twist_deg += e.angle_error_deg[d];
    ++n_no_twist;
  }
  if (n_no_twist > 0) e.mean_angle_error_no_twist_deg /= n_no_twist;
  KinematicsData a(est_model), b(truth_model);
  ForwardKinematics(est_model, estimate, &a);
  ForwardKinematics(truth_model, truth, &b);
  const int np = est_model.num_parts();
  for (int p = 0; p < np; ++p) {
    const double d = 1000.0 * (a.world_from_part[p].translation() - b.world_from_part[p].translation()).norm();
    e.joint_error_mm[p] = d;
    e.mpjpe_mm += d;
    e.max_joint_error_mm = std::max(e.max_joint_error_mm, d);
  }
  if (np > 0) e.mpjpe_mm /= np;
  for (int p = 0; p < np; ++p) {
    auto axis = [](const BodyModel& m, const KinematicsData& k, int part) {
      const Cone& c = m.parts()[part].cone;
      const Eigen::Vector3d end = k.world_from_part[part] * (c.part_from_cone * Eigen::Vector3d(0, 0, c.z2));
      return Eigen::Vector3d(end - k.world_from_part[part].translation());
    };
    const Eigen::Vector3d u = axis(est_model, a, p), v = axis(truth_model, b, p);
    if (u.norm() > 1e-9 && v.norm() > 1e-9)
      e.mean_bone_direction_error_deg +=
          std::acos(std::clamp(u.normalized().dot(v.normalized()), -1.0, 1.0)) * kRadToDeg / np;
  }
  e.root_position_error_mm = 1000.0 * (estimate.root_translation_m - truth.root_translation_m).norm();
  e.root_rotation_error_deg =
      RotationVector(estimate.root_rotation * truth.root_rotation.transpose()).norm() * kRadToDeg;
  return e;
}

bool EvalOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = m;
    return false;
  };
  if (motion.empty()) return fail("--motion: empty (give a BVH file or 'builtin')");
  if (frames < 0) return fail("--frames must be >= 0 (0: the whole motion), got " + std::to_string(frames));
  if (start_frame < 0) return fail("--start must be >= 0, got " + std::to_string(start_frame));
  if (!(fps > 0 && fps <= 1000)) return fail("--fps must be in (0, 1000], got " + Fixed(fps, 3));
  if (rig.cameras.empty() && (cameras < 1 || cameras > 64))
    return fail("--cameras must be in [1, 64], got " + std::to_string(cameras));
  if (!(lost_threshold_mm > 0)) return fail("the lost threshold must be > 0 mm");
  if (!(bvh_scale_m_per_unit >= 0)) return fail("--bvh-scale must be > 0 (or 0 for automatic)");
  std::string e;
  if (!tracker.IsValid(&e)) return fail(e);
  if (!scene.IsValid(&e)) return fail("synthetic scene: " + e);
  if (subject_fit_frames < 0) return fail("--subject-fit must be >= 0 frames, got " + std::to_string(subject_fit_frames));
  if (subject_fit_frames > 0 && !subject_fit.IsValid(&e)) return fail("subject fit: " + e);
  if (subject_fit_frames == 0 && subject_fit.per_side)
    return fail("--subject-per-side calibrates the subject: it needs --subject-fit N (N > 0)");
  if (error) error->clear();
  return true;
}

EvalSummary SummariseEval(const std::vector<EvalFrame>& frames, double lost_threshold_mm) {
  EvalSummary s;
  s.frames = static_cast<int>(frames.size());
  std::vector<double> no_twist, bone_dir;
  std::vector<double> angle, mpjpe, rms, iters, ms, ms_dt, ms_fit, init_ms, angle_b, mpjpe_b, rms0, points, unexplained, ious, solves;
  for (const EvalFrame& f : frames) {
    auto accumulate = [](const std::vector<double>& v, std::vector<double>* sum) {
      if (sum->empty()) sum->assign(v.size(), 0.0);
      for (size_t k = 0; k < v.size() && k < sum->size(); ++k) (*sum)[k] += v[k];
    };
    accumulate(f.after.angle_error_deg, &s.angle_error_deg_per_dof);
    accumulate(f.after.joint_error_mm, &s.joint_error_mm_per_part);
    angle.push_back(f.after.mean_angle_error_deg);
    no_twist.push_back(f.after.mean_angle_error_no_twist_deg);
    bone_dir.push_back(f.after.mean_bone_direction_error_deg);
    mpjpe.push_back(f.after.mpjpe_mm);
    rms.push_back(f.rms_px);
    s.max_angle_error_deg = std::max(s.max_angle_error_deg, f.after.max_angle_error_deg);
    if (f.after.mpjpe_mm > lost_threshold_mm) ++s.lost_frames;
    if (f.after.max_joint_error_mm > lost_threshold_mm) ++s.frames_any_joint_over_threshold;
    const bool status_flag = f.status == TrackStatus::kLost || f.status == TrackStatus::kReinitialising;
    if (status_flag) ++s.tracker_lost_frames;
    if (f.coverage_lost) ++s.coverage_flagged_frames;
    if (f.recovered) ++s.recovered_frames;
    if (f.twist_reset) ++s.twist_reset_frames;
    if (f.twist_reset_kept) ++s.twist_reset_kept_frames;
    if (f.roll_flip) ++s.roll_flip_frames;
    if (f.roll_flip_kept) ++s.roll_flip_kept_frames;
    if (f.rms_jump) ++s.rms_jump_frames;
    if (f.second_start > 0) ++s.second_start_frames;
    if (f.second_start > 1) ++s.second_start_kept;
    if (status_flag || f.coverage_lost) {
      ++s.flagged_frames;
      if (f.after.mpjpe_mm > lost_threshold_mm) ++s.lost_frames_flagged;
    }
    if (f.unexplained_fraction >= 0) {
      unexplained.push_back(f.unexplained_fraction);
      ious.push_back(f.iou);
    }
    if (f.initialised) {
      ++s.initialisations;
      init_ms.push_back(f.ms_track);
      continue;
    }
    ++s.tracked_frames;
    iters.push_back(f.iterations);
    solves.push_back(f.lm_solves);
    if (f.coarse_to_fine) ++s.coarse_to_fine_frames;
    ms.push_back(f.ms_track);
    ms_dt.push_back(f.ms_distance_transform);
    ms_fit.push_back(f.ms_fit);
    rms0.push_back(f.initial_rms_px);
    points.push_back(f.num_points);
    if (std::isfinite(f.before.mean_angle_error_deg)) {
      angle_b.push_back(f.before.mean_angle_error_deg);
      mpjpe_b.push_back(f.before.mpjpe_mm);
    }
  }
  for (double& v : s.angle_error_deg_per_dof) v /= s.frames;
  for (double& v : s.joint_error_mm_per_part) v /= s.frames;
  s.mean_angle_error_deg = Mean(angle);
  s.mean_unexplained_fraction = Mean(unexplained);
  s.max_unexplained_fraction = Max(unexplained);
  s.mean_iou = Mean(ious);
  s.mean_angle_error_no_twist_deg = Mean(no_twist);
  s.mean_bone_direction_error_deg = Mean(bone_dir);
  s.median_angle_error_deg = Median(angle);
  s.mpjpe_mm = Mean(mpjpe);
  s.median_mpjpe_mm = Median(mpjpe);
  s.max_mpjpe_mm = Max(mpjpe);
  s.mean_angle_error_before_deg = Mean(angle_b);
  s.mpjpe_before_mm = Mean(mpjpe_b);
  s.rms_px = Mean(rms);
  s.median_rms_px = Median(rms);
  s.initial_rms_px = Mean(rms0);
  s.median_iterations = Median(iters);
  s.mean_iterations = Mean(iters);
  s.mean_lm_solves = Mean(solves);
  s.tracker_ms_per_frame = Mean(ms);
  s.median_tracker_ms = Median(ms);
  s.ms_distance_transform = Mean(ms_dt);
  s.ms_fit = Mean(ms_fit);
  s.init_ms = Mean(init_ms);
  s.mean_points = Mean(points);
  return s;
}

namespace {

struct LoadedMotion {
  BodyModel model = BodyModel::DefaultAdult();
  Motion motion;
  std::vector<std::string> warnings, notes;
};

LoadedMotion LoadMotion(const EvalOptions& o) {
  LoadedMotion lm;
  if (!o.model_file.empty()) {
    if (!std::filesystem::exists(o.model_file))
      throw std::invalid_argument("--model: no such file '" + o.model_file + "'");
    lm.model = BodyModel::Load(o.model_file);
  }
  if (o.motion == "builtin") {
    const int n = o.frames > 0 ? o.frames : static_cast<int>(std::lround(BuiltinMotionCycleSeconds() * o.fps)) + 1;
    lm.motion = BuiltinMotion(lm.model, o.fps, o.start_frame + n);
  } else {
    if (!std::filesystem::exists(o.motion))
      throw std::invalid_argument("--motion: no such file '" + o.motion + "' (give a BVH file or 'builtin')");
    const Bvh bvh = LoadBvh(o.motion);
    RetargetOptions ro;
    ro.target_fps = o.fps;
    ro.scale_m_per_unit = o.bvh_scale_m_per_unit;
    ro.roll_free_round_parts = !o.keep_bvh_roll;
    ro.roll_joints = !o.keep_wrist_roll;
    ro.swing_only_parts = !o.keep_foot_roll;
    ro.bounded_fit = !o.clamped_truth;
    std::optional<RetargetMapping> mapping;
    if (!o.mapping_file.empty()) mapping = LoadRetargetMapping(o.mapping_file);
    RetargetResult r = RetargetBvh(bvh, lm.model, ro, mapping ? &*mapping : nullptr);
    lm.model = r.model;
    lm.motion = std::move(r.motion);
    lm.warnings = r.report.warnings;
    std::istringstream lines(r.report.Summary());
    for (std::string line; std::getline(lines, line);)
      if (line.rfind("warning: ", 0) != 0) lm.notes.push_back(line);
  }
  if (o.start_frame >= lm.motion.num_frames())
    throw std::invalid_argument("--start " + std::to_string(o.start_frame) + ": the motion has only " +
                                std::to_string(lm.motion.num_frames()) + " frames at " + Fixed(o.fps, 1) + " fps");
  lm.motion.poses.erase(lm.motion.poses.begin(), lm.motion.poses.begin() + o.start_frame);
  if (o.frames > 0 && lm.motion.num_frames() > o.frames) lm.motion.poses.resize(o.frames);
  if (o.frames > lm.motion.num_frames())
    lm.warnings.push_back("the motion has only " + std::to_string(lm.motion.num_frames()) + " frames (from frame " +
                          std::to_string(o.start_frame) + "), fewer than the " + std::to_string(o.frames) +
                          " asked for");
  return lm;
}

std::vector<int> OverlayFrames(const EvalOptions& o, int n) {
  std::vector<int> f;
  if (!o.overlay_frames.empty()) {
    for (int k : o.overlay_frames)
      if (k >= 0 && k < n) f.push_back(k);
  } else if (n > 0) {
    for (int k = 0; k < 4; ++k) f.push_back(static_cast<int>(std::lround(k * (n - 1) / 3.0)));
  }
  std::sort(f.begin(), f.end());
  f.erase(std::unique(f.begin(), f.end()), f.end());
  return f;
}

// One tracking pass over the whole motion.
// `tm`: the model tracked with (the scene's, or the subject calibration's); `start`: frame 0's start pose (null:
// automatic initialisation on frame 0).
EvalRun TrackRun(const SyntheticScene& scene, const BodyModel& tm, const Pose* start_pose, const Motion& motion,
                 const TrackerOptions& topt, const EvalOptions& o, const std::string& run_label,
                 const std::vector<int>* overlay_frames, std::vector<EvalResult::OverlaySource>* overlays) {
  EvalRun run;
  run.tracker = topt;
  Tracker tracker(tm, scene.tracker_rig(), topt);
  const BodyModel& rm = scene.render_model();
  SyntheticScene::Frame frame;
  // The tracker's start pose, replicated from its documented behaviour
  // (tracker.h): the previous estimate plus a constant-velocity step.
  bool have_pose = false, have_prev = false;
  Pose pose, prev;
  if (start_pose) {
    tracker.SetPose(*start_pose);
    pose = *start_pose;
    have_pose = true;
  }
  const int n = motion.num_frames();
  std::vector<double> angle_so_far;
  auto last_progress = Clock::now();
  for (int f = 0; f < n; ++f) {
    const Pose& truth = motion.poses[f];
    const bool want_images =
        overlay_frames && std::binary_search(overlay_frames->begin(), overlay_frames->end(), f);
    scene.Render(truth, f, &frame, want_images);

    EvalFrame ef;
    ef.frame = f;
    ef.truth = truth;
    if (have_pose) {
      Pose start = pose;
      if (topt.constant_velocity && have_prev) {
        start.Plus(pose.Minus(prev));
        start.ClampToLimits(tm);
      }
      ef.before = ComparePoses(tm, start, rm, truth);
    } else {
      ef.before.mean_angle_error_deg = ef.before.mpjpe_mm = kNaN;
      ef.before.max_angle_error_deg = ef.before.max_joint_error_mm = kNaN;
      ef.before.root_position_error_mm = ef.before.root_rotation_error_deg = kNaN;
    }
    const auto t0 = Clock::now();
    const FrameResult res = tracker.Track(frame.masks);
    ef.ms_track = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
    ef.status = res.status;
    ef.initialised = res.initialised;
    ef.iterations = res.iterations;
    ef.initial_rms_px = res.initialised ? kNaN : res.initial_rms_px;
    ef.rms_px = res.rms_px;
    ef.ms_distance_transform = res.ms_distance_transform;
    ef.ms_fit = res.ms_fit;
    ef.num_points = res.num_points;
    ef.num_hidden = res.num_hidden;
    ef.lm_solves = res.lm_solves;
    ef.coarse_to_fine = res.coarse_to_fine;
    ef.unexplained_fraction = res.unexplained_fraction;
    ef.unexplained_hull_m3 = res.unexplained_hull_m3;
    ef.iou = res.iou;
    ef.coverage_lost = res.coverage_lost;
    ef.recovered = res.recovered;
    ef.twist_reset = res.twist_reset;
    ef.twist_reset_kept = res.twist_reset_kept;
    ef.roll_flip = res.roll_flip;
    ef.roll_flip_kept = res.roll_flip_kept;
    ef.rms_jump = res.rms_jump;
    ef.second_start = res.second_start;
    ef.estimate = res.pose;
    ef.after = ComparePoses(tm, res.pose, rm, truth);

    if (res.initialised) {
      have_pose = res.status == TrackStatus::kTracking;
      have_prev = false;
      pose = res.pose;
    } else if (res.status == TrackStatus::kTracking) {
      prev = pose;
      pose = res.pose;
      have_prev = !res.recovered;  // the tracker keeps no velocity across a recovery (tracker.cc)
    } else {
      have_pose = have_prev = false;
    }
    if (want_images && overlays) {  // deep copies: the frame's buffers are reused by the next Render()
      EvalResult::OverlaySource src;
      src.frame = f;
      for (const auto& m : frame.images) src.images.push_back(m.clone());
      for (const auto& m : frame.masks) src.masks.push_back(m.clone());
      overlays->push_back(std::move(src));
    }
    angle_so_far.push_back(ef.after.mean_angle_error_deg);
    run.frames.push_back(std::move(ef));

    if (o.progress && (f + 1 == n || Clock::now() - last_progress > std::chrono::milliseconds(250))) {
      last_progress = Clock::now();
      const EvalSummary s = SummariseEval(run.frames, o.lost_threshold_mm);
      std::ostringstream line;
      line << "eval" << run_label << ": frame " << f + 1 << "/" << n << " | angle " << Fixed(s.mean_angle_error_deg, 2)
           << " deg | mpjpe " << Fixed(s.mpjpe_mm, 1) << " mm | rms " << Fixed(s.rms_px, 2) << " px | it "
           << Fixed(s.median_iterations, 0) << " | lost " << s.lost_frames << " | " << Fixed(s.tracker_ms_per_frame, 1)
           << " ms/frame";
      o.progress(line.str(), f + 1 == n);
    }
  }
  run.summary = SummariseEval(run.frames, o.lost_threshold_mm);
  return run;
}

}  // namespace

EvalResult RunEvaluation(const EvalOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) throw std::invalid_argument(error);
  LoadedMotion lm = LoadMotion(options);
  EvalResult result;
  result.motion_name = lm.motion.name.empty() ? options.motion : lm.motion.name;
  result.options = options;
  result.tracking_model = lm.model;
  result.warnings = lm.warnings;
  result.notes = lm.notes;
  result.rig = options.rig.cameras.empty() ? calib::MakeRingRig(options.cameras) : options.rig;
  const SyntheticScene scene(lm.model, result.rig, options.scene);
  result.render_model = scene.render_model();
  result.render_part_scales = scene.part_scales();
  result.tracker_rig = scene.tracker_rig();
  result.plotted_dofs = PlottedDofs(lm.model);
  for (const auto& w : CheckMotionInViews(scene.render_model(), lm.motion, result.rig)) result.warnings.push_back(w);

  std::optional<Pose> start;
  if (options.subject_fit_frames > 0) {
    // Subject calibration on the first frames, from the automatic initialisation of frame 0.
    const auto t0 = Clock::now();
    const int nf = std::min(options.subject_fit_frames, lm.motion.num_frames());
    std::vector<std::vector<cv::Mat>> masks(nf);
    SyntheticScene::Frame frame;
    for (int f = 0; f < nf; ++f) {
      scene.Render(lm.motion.poses[f], f, &frame, false);
      for (const auto& m : frame.masks) masks[f].push_back(m.clone());
    }
    Tracker init(lm.model, scene.tracker_rig(), options.tracker);
    const FrameResult first = init.Track(masks[0]);
    if (options.progress) options.progress("subject calibration on " + std::to_string(nf) + " frames ...", false);
    result.subject_fit = FitSubject(lm.model, scene.tracker_rig(), options.tracker, first.pose, masks, options.subject_fit);
    result.subject_fit_ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
    result.tracking_model = result.subject_fit->model;
    start = result.subject_fit->pose;
    if (options.progress) {
      std::ostringstream line;
      line << "subject calibration on " << nf << " frames: scale " << Fixed(result.subject_fit->scale, 3) << ", score "
           << Fixed(result.subject_fit->score_base, 3) << " -> " << Fixed(result.subject_fit->score_final, 3) << " ("
           << result.subject_fit->evaluations << " models, " << Fixed(result.subject_fit_ms / 1000, 1) << " s)";
      options.progress(line.str(), true);
    }
  }
  const BodyModel& tm = result.tracking_model;
  const Pose* start_pose = start ? &*start : nullptr;
  const std::vector<int> overlay = OverlayFrames(options, lm.motion.num_frames());
  const bool two = options.compare_sliding;
  result.run = TrackRun(scene, tm, start_pose, lm.motion, options.tracker, options,
                        two ? std::string(" [") + (options.tracker.use_sliding ? "sliding" : "no sliding") + "]" : "",
                        options.report_dir.empty() ? nullptr : &overlay, &result.overlay_sources);
  if (two) {
    TrackerOptions t = options.tracker;
    t.use_sliding = !t.use_sliding;
    result.ablation = TrackRun(scene, tm, start_pose, lm.motion, t, options,
                               std::string(" [") + (t.use_sliding ? "sliding" : "no sliding") + "]", nullptr, nullptr);
  }
  if (!options.report_dir.empty()) result.files = WriteEvalReport(result, options.report_dir);
  return result;
}

namespace {

nlohmann::json SummaryObject(const EvalRun& run, const BodyModel& model) {
  const EvalSummary& s = run.summary;
  nlohmann::json j;
  nlohmann::json per_dof = nlohmann::json::object(), per_part = nlohmann::json::object();
  for (size_t d = 0; d < s.angle_error_deg_per_dof.size() && d < model.dofs().size(); ++d)
    per_dof[model.dofs()[d].name] = std::round(s.angle_error_deg_per_dof[d] * 1000) / 1000;
  for (size_t p = 0; p < s.joint_error_mm_per_part.size() && p < model.parts().size(); ++p)
    per_part[model.parts()[p].name] = std::round(s.joint_error_mm_per_part[p] * 10) / 10;
  j["angle_error_deg_per_dof"] = per_dof;
  j["joint_error_mm_per_part"] = per_part;
  j["use_sliding"] = run.tracker.use_sliding;
  j["frames"] = s.frames;
  j["mean_angle_error_deg"] = s.mean_angle_error_deg;
  j["median_angle_error_deg"] = s.median_angle_error_deg;
  j["mean_angle_error_no_twist_deg"] = s.mean_angle_error_no_twist_deg;
  j["mean_bone_direction_error_deg"] = s.mean_bone_direction_error_deg;
  j["max_angle_error_deg"] = s.max_angle_error_deg;
  j["mpjpe_mm"] = s.mpjpe_mm;
  j["median_mpjpe_mm"] = s.median_mpjpe_mm;
  j["max_mpjpe_mm"] = s.max_mpjpe_mm;
  j["mean_angle_error_before_deg"] = s.mean_angle_error_before_deg;
  j["mpjpe_before_mm"] = s.mpjpe_before_mm;
  j["rms_px"] = s.rms_px;
  j["median_rms_px"] = s.median_rms_px;
  j["initial_rms_px"] = s.initial_rms_px;
  j["median_iterations"] = s.median_iterations;
  j["mean_iterations"] = s.mean_iterations;
  j["mean_lm_solves"] = s.mean_lm_solves;
  j["coarse_to_fine_frames"] = s.coarse_to_fine_frames;
  j["lost_frames"] = s.lost_frames;
  j["frames_any_joint_over_100mm"] = s.frames_any_joint_over_threshold;
  j["tracker_lost_frames"] = s.tracker_lost_frames;
  j["coverage_flagged_frames"] = s.coverage_flagged_frames;
  j["recovered_frames"] = s.recovered_frames;
  j["twist_reset_frames"] = s.twist_reset_frames;
  j["twist_reset_kept_frames"] = s.twist_reset_kept_frames;
  j["roll_flip_frames"] = s.roll_flip_frames;
  j["roll_flip_kept_frames"] = s.roll_flip_kept_frames;
  j["rms_jump_frames"] = s.rms_jump_frames;
  j["second_start_frames"] = s.second_start_frames;
  j["second_start_kept"] = s.second_start_kept;
  j["flagged_frames"] = s.flagged_frames;
  j["lost_frames_flagged"] = s.lost_frames_flagged;
  j["mean_unexplained_fraction"] = s.mean_unexplained_fraction;
  j["max_unexplained_fraction"] = s.max_unexplained_fraction;
  j["mean_iou"] = s.mean_iou;
  j["initialisations"] = s.initialisations;
  j["tracked_frames"] = s.tracked_frames;
  j["tracker_ms_per_frame"] = s.tracker_ms_per_frame;
  j["median_tracker_ms"] = s.median_tracker_ms;
  j["ms_distance_transform"] = s.ms_distance_transform;
  j["ms_fit"] = s.ms_fit;
  j["init_ms"] = s.init_ms;
  j["mean_points"] = s.mean_points;
  j["build"] = BuildInfoFields();  // what the timings were measured with
  return j;
}

}  // namespace

std::string EvalSummaryJson(const EvalResult& r) {
  nlohmann::json j = SummaryObject(r.run, r.tracking_model);
  j.erase("use_sliding");
  const EvalOptions& o = r.options;
  j["motion"] = r.motion_name;
  j["truth_keeps_bvh_roll"] = o.keep_bvh_roll;  // retarget.h step 5 off (the truth before 2026-12-23)
  j["truth_keeps_wrist_roll"] = o.keep_wrist_roll;  // retarget.h step 6 off (the truth of sessions 1-8)
  j["truth_keeps_foot_roll"] = o.keep_foot_roll;    // retarget.h step 7 off (the truth of sessions 1-8)
  j["truth_clamped_per_angle"] = o.clamped_truth;   // retarget.h step 8 off (the truth of sessions 1-15)
  j["fps"] = o.fps;
  j["cameras"] = static_cast<int>(r.rig.cameras.size());
  if (!r.rig.cameras.empty()) {
    j["image_width"] = r.rig.cameras[0].width();
    j["image_height"] = r.rig.cameras[0].height();
  }
  j["joint_dofs"] = r.tracking_model.num_joint_dofs();
  j["subject_height_m"] = r.tracking_model.height_m();
  if (r.options.scene.shape_mismatch > 0) {
    nlohmann::json ps;
    for (size_t p = 0; p < r.render_part_scales.size() && p < r.render_model.parts().size(); ++p)
      ps[r.render_model.parts()[p].name] = {r.render_part_scales[p].first, r.render_part_scales[p].second};
    j["render_part_scales"] = ps;  // (length, radius) factors of the shape mismatch
  }
  if (r.subject_fit) {
    nlohmann::json sf;
    sf["frames"] = r.options.subject_fit_frames;
    sf["scale"] = r.subject_fit->scale;
    sf["score_base"] = r.subject_fit->score_base;
    sf["score_final"] = r.subject_fit->score_final;
    sf["iou_final"] = r.subject_fit->iou_final;
    sf["rms_final_px"] = r.subject_fit->rms_final_px;
    sf["models_scored"] = r.subject_fit->evaluations;
    sf["ms"] = r.subject_fit_ms;
    sf["log"] = r.subject_fit->log;
    nlohmann::json groups;
    for (const auto& g : r.subject_fit->groups) groups[g.name] = {g.length_scale, g.radius_scale};
    sf["groups"] = groups;  // (length, radius) scale per part group, on top of the overall scale
    j["subject_fit"] = sf;
  }
  j["use_sliding"] = r.run.tracker.use_sliding;
  // The rest prior as tracked (TrackerOptions::rest_prior_weight, rest_prior_model_scales): runs with and without
  // the model's per-DOF factors are told apart.
  j["rest_prior"] = {{"weight", r.run.tracker.rest_prior_weight},
                     {"model_scales", r.run.tracker.rest_prior_model_scales}};
  j["shape_mismatch"] = o.scene.shape_mismatch;
  j["shape_mismatch_symmetric"] = o.scene.shape_mismatch_symmetric;
  j["noise"] = {{"boundary_jitter_px", o.scene.noise.boundary_jitter_px},
                {"holes_per_view", o.scene.noise.holes_per_view},
                {"blobs_per_view", o.scene.noise.blobs_per_view}};
  j["calibration_error"] = {{"rotation_deg", o.scene.calibration_error.rotation_deg},
                            {"translation_mm", o.scene.calibration_error.translation_mm},
                            {"focal_percent", o.scene.calibration_error.focal_percent}};
  j["seed"] = o.scene.seed;
  j["lost_threshold_mm"] = o.lost_threshold_mm;
  j["warnings"] = r.warnings;
  j["notes"] = r.notes;
  if (r.ablation) j["ablation"] = SummaryObject(*r.ablation, r.tracking_model);
  return j.dump(2) + "\n";
}

namespace {

void WriteFileOrThrow(const std::string& path, const std::string& text) {
  std::ofstream out(path);
  out << text;
  if (!out) throw std::runtime_error(path + ": cannot write");
}

void WritePng(const std::string& path, const cv::Mat& img, std::vector<std::string>* files) {
  if (!cv::imwrite(path, img)) throw std::runtime_error(path + ": cannot write the PNG");
  files->push_back(path);
}

std::string Csv(double v, int decimals) { return std::isfinite(v) ? Fixed(v, decimals) : std::string("nan"); }

std::vector<double> Column(const std::vector<EvalFrame>& fr, const std::function<double(const EvalFrame&)>& f) {
  std::vector<double> v;
  v.reserve(fr.size());
  for (const auto& e : fr) v.push_back(f(e));
  return v;
}

const cv::Scalar kBlue(200, 90, 20), kRed(40, 40, 210), kGreen(40, 150, 40), kBlack(30, 30, 30), kOrange(0, 140, 255),
    kPurple(160, 60, 140);

}  // namespace

std::vector<std::string> WriteEvalReport(const EvalResult& r, const std::string& dir) {
  std::vector<std::string> files;
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec || !std::filesystem::is_directory(dir))
    throw std::runtime_error(dir + ": cannot create the report folder (" + ec.message() + ")");

  const std::string summary = dir + "/summary.json";
  WriteFileOrThrow(summary, EvalSummaryJson(r));
  files.push_back(summary);

  // per_frame.csv
  {
    std::ostringstream o;
    o << "frame,status,initialised,iterations,initial_rms_px,rms_px,angle_err_before_deg,angle_err_deg,"
         "max_angle_err_deg,mpjpe_before_mm,mpjpe_mm,max_joint_err_mm,root_pos_err_mm,root_rot_err_deg,"
         "num_points,num_hidden,ms_track,ms_distance_transform,ms_fit,lm_solves,unexplained_fraction,iou,"
         "coverage_lost,recovered,unexplained_hull_l,twist_reset,rms_jump,second_start,roll_flip";
    for (const auto& d : r.plotted_dofs) o << "," << d.name << "_true_deg," << d.name << "_est_deg";
    if (r.ablation) o << ",ablation_iterations,ablation_rms_px,ablation_angle_err_deg,ablation_mpjpe_mm";
    o << "\n";
    for (size_t i = 0; i < r.run.frames.size(); ++i) {
      const EvalFrame& f = r.run.frames[i];
      o << f.frame << "," << TrackStatusName(f.status) << "," << (f.initialised ? 1 : 0) << "," << f.iterations << ","
        << Csv(f.initial_rms_px, 4) << "," << Csv(f.rms_px, 4) << "," << Csv(f.before.mean_angle_error_deg, 4) << ","
        << Csv(f.after.mean_angle_error_deg, 4) << "," << Csv(f.after.max_angle_error_deg, 3) << ","
        << Csv(f.before.mpjpe_mm, 3) << "," << Csv(f.after.mpjpe_mm, 3) << "," << Csv(f.after.max_joint_error_mm, 3)
        << "," << Csv(f.after.root_position_error_mm, 3) << "," << Csv(f.after.root_rotation_error_deg, 4) << ","
        << f.num_points << "," << f.num_hidden << "," << Csv(f.ms_track, 3) << "," << Csv(f.ms_distance_transform, 3)
        << "," << Csv(f.ms_fit, 3) << "," << f.lm_solves << "," << Csv(f.unexplained_fraction, 4) << ","
        << Csv(f.iou, 4) << "," << (f.coverage_lost ? 1 : 0) << "," << (f.recovered ? 1 : 0) << ","
        << Csv(f.unexplained_hull_m3 >= 0 ? 1000 * f.unexplained_hull_m3 : -1.0, 3) << ","
        << (f.twist_reset_kept ? 2 : f.twist_reset ? 1 : 0) << "," << (f.rms_jump ? 1 : 0) << ","
        << f.second_start << "," << (f.roll_flip_kept ? 2 : f.roll_flip ? 1 : 0);
      for (const auto& d : r.plotted_dofs)
        o << "," << Csv(f.truth.joint_angles_rad[d.dof] * kRadToDeg, 3) << ","
          << Csv(f.estimate.joint_angles_rad[d.dof] * kRadToDeg, 3);
      if (r.ablation && i < r.ablation->frames.size()) {
        const EvalFrame& a = r.ablation->frames[i];
        o << "," << a.iterations << "," << Csv(a.rms_px, 4) << "," << Csv(a.after.mean_angle_error_deg, 4) << ","
          << Csv(a.after.mpjpe_mm, 3);
      }
      o << "\n";
    }
    const std::string path = dir + "/per_frame.csv";
    WriteFileOrThrow(path, o.str());
    files.push_back(path);
  }
  // joint_angles.csv: every joint DOF's true and estimated angle per frame (degrees), for per-DOF analysis
  // (per_frame.csv holds only the plotted elbow and shoulder DOFs).
  {
    std::ostringstream o;
    o << "frame";
    const auto& dofs = r.tracking_model.dofs();
    for (const auto& d : dofs) o << "," << d.name << "_true_deg," << d.name << "_est_deg";
    o << "\n";
    for (const EvalFrame& f : r.run.frames) {
      o << f.frame;
      for (size_t d = 0; d < dofs.size(); ++d)
        o << "," << Csv(f.truth.joint_angles_rad[d] * kRadToDeg, 3) << ","
          << Csv(f.estimate.joint_angles_rad[d] * kRadToDeg, 3);
      o << "\n";
    }
    const std::string path = dir + "/joint_angles.csv";
    WriteFileOrThrow(path, o.str());
    files.push_back(path);
  }

  const auto& fr = r.run.frames;
  const std::vector<double> x = Column(fr, [](const EvalFrame& f) { return static_cast<double>(f.frame); });
  // Fig. 5: (a) image error before and after fitting, (b) parameter error, (c) joint-centre error.
  {
    PlotOptions a{"(a) RMS chamfer distance of the contours before (start pose) and after fitting", "frame", "px"};
    a.y_from_zero = true;
    const cv::Mat pa = PlotLines({{"before fitting", x, Column(fr, [](const EvalFrame& f) { return f.initial_rms_px; }), kRed},
                                  {"after fitting", x, Column(fr, [](const EvalFrame& f) { return f.rms_px; }), kBlue}},
                                 a);
    PlotOptions b{"(b) mean absolute joint-angle error (48 DOF) before and after fitting", "frame", "degrees"};
    b.y_from_zero = true;
    const cv::Mat pb = PlotLines(
        {{"before fitting", x, Column(fr, [](const EvalFrame& f) { return f.before.mean_angle_error_deg; }), kRed, true},
         {"after fitting", x, Column(fr, [](const EvalFrame& f) { return f.after.mean_angle_error_deg; }), kBlue}},
        b);
    PlotOptions c{"(c) mean joint-centre error (MPJPE) after fitting; max over joints dashed", "frame", "mm"};
    c.y_from_zero = true;
    const cv::Mat pc =
        PlotLines({{"MPJPE", x, Column(fr, [](const EvalFrame& f) { return f.after.mpjpe_mm; }), kBlue},
                   {"max joint", x, Column(fr, [](const EvalFrame& f) { return f.after.max_joint_error_mm; }), kOrange, true}},
                  c);
    WritePng(dir + "/fig5_errors.png", StackVertically({pa, pb, pc}), &files);
  }
  // Figs. 6 and 7: true (black) against estimated (colour, dashed) trajectories.
  auto dof_plot = [&](const std::string& name, const std::string& title) {
    std::vector<PlotSeries> s;
    const cv::Scalar colours[] = {kBlue, kGreen, kPurple};
    int k = 0;
    for (const auto& d : r.plotted_dofs) {
      if (d.name.rfind(name + ".", 0) != 0) continue;
      const int dof = d.dof;
      const std::string short_name = d.name.substr(name.size() + 1);
      s.push_back({short_name + " true", x, Column(fr, [dof](const EvalFrame& f) { return f.truth.joint_angles_rad[dof] * kRadToDeg; }),
                   kBlack, false, 1});
      s.push_back({short_name + " estimated", x,
                   Column(fr, [dof](const EvalFrame& f) { return f.estimate.joint_angles_rad[dof] * kRadToDeg; }),
                   colours[k++ % 3], true, 2});
    }
    return PlotLines(s, {title, "frame", "degrees"});
  };
  WritePng(dir + "/fig6_elbows.png",
           StackVertically({dof_plot("l_forearm", "left elbow: ground truth (black) and estimated (dashed)"),
                            dof_plot("r_forearm", "right elbow: ground truth (black) and estimated (dashed)")}),
           &files);
  WritePng(dir + "/fig7_shoulders.png",
           StackVertically({dof_plot("l_upperarm", "left shoulder: ground truth (black) and estimated (dashed)"),
                            dof_plot("r_upperarm", "right shoulder: ground truth (black) and estimated (dashed)")}),
           &files);
  // Fig. 13: RMS and iterations with the sliding term (solid) and without (dashed).
  {
    const EvalRun* with = &r.run;
    const EvalRun* without = nullptr;
    if (r.ablation) {
      if (r.run.tracker.use_sliding)
        without = &*r.ablation;
      else
        with = &*r.ablation, without = &r.run;
    } else if (!r.run.tracker.use_sliding) {
      with = nullptr, without = &r.run;
    }
    auto series = [&](const std::function<double(const EvalFrame&)>& f) {
      std::vector<PlotSeries> s;
      if (with) s.push_back({"with sliding (B)", x, Column(with->frames, f), kBlue});
      if (without) s.push_back({"without sliding", x, Column(without->frames, f), kRed, true});
      return s;
    };
    PlotOptions a{"(a) RMS chamfer distance after fitting", "frame", "px"};
    a.y_from_zero = true;
    PlotOptions b{"(b) LM iterations per frame (initialisation frames left out)", "frame", "iterations"};
    b.y_from_zero = true;
    WritePng(dir + "/fig13_sliding.png",
             StackVertically({PlotLines(series([](const EvalFrame& f) { return f.rms_px; }), a),
                              PlotLines(series([](const EvalFrame& f) {
                                          return f.initialised ? kNaN : static_cast<double>(f.iterations);
                                        }),
                                        b)}),
             &files);
  }
  // Overlays: every camera, observed outline (red) and fitted extremal contours (green).
  KinematicsData fk(r.tracking_model);
  for (const auto& src : r.overlay_sources) {
    const EvalFrame& f = r.run.frames.at(src.frame);
    ForwardKinematics(r.tracking_model, f.estimate, &fk);
    const int nc = static_cast<int>(src.images.size());
    const int cols = std::min(3, nc), rows = (nc + cols - 1) / cols;
    const int w = r.tracker_rig.cameras[0].width(), h = r.tracker_rig.cameras[0].height();
    cv::Mat tile(rows * h, cols * w, CV_8UC3, cv::Scalar(0, 0, 0));
    for (int c = 0; c < nc; ++c) {
      cv::Mat view;
      cv::cvtColor(src.images[c], view, cv::COLOR_GRAY2BGR);
      ContourDrawOptions d;
      d.outline_color = cv::Scalar(0, 0, 255);
      d.contour_color = cv::Scalar(0, 255, 0);
      DrawObservedOutline(src.masks[c], &view, d);
      DrawPredictedContours(r.tracking_model, fk, r.tracker_rig.cameras[c], &view, d);
      const std::string label = r.tracker_rig.cameras[c].name() + "  frame " + std::to_string(f.frame) + "  " +
                                TrackStatusName(f.status) + "  rms " + Fixed(f.rms_px, 2) + " px  MPJPE " +
                                Fixed(f.after.mpjpe_mm, 1) + " mm";
      cv::putText(view, label, cv::Point(10, 24), cv::FONT_HERSHEY_SIMPLEX, 0.6, cv::Scalar(255, 255, 255), 2, cv::LINE_AA);
      cv::putText(view, label, cv::Point(10, 24), cv::FONT_HERSHEY_SIMPLEX, 0.6, cv::Scalar(20, 20, 20), 1, cv::LINE_AA);
      if (view.cols == w && view.rows == h) view.copyTo(tile(cv::Rect((c % cols) * w, (c / cols) * h, w, h)));
    }
    char name[64];
    std::snprintf(name, sizeof(name), "/overlay_%04d.png", f.frame);
    WritePng(dir + name, tile, &files);
  }
  return files;
}

}  // namespace conetrack::tracker
