#include "tracker/tracker.h"

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>

#include "tracker/chamfer.h"
#include "tracker/coverage.h"
#include "tracker/initializer.h"
#include "tracker/reverse_term.h"
#include "tracker/solver.h"
#include "tracker/unexplained_hull.h"
#include "tracker/visibility.h"

namespace conetrack::tracker {

std::vector<double> TwistSoftLimitWeights(const BodyModel& model, const TrackerOptions& options) {
  std::vector<double> w;
  if (!(options.twist_soft_limit_weight > 0)) return w;
  w.assign(model.num_joint_dofs(), 0.0);
  for (int d = 0; d < model.num_joint_dofs(); ++d)
    if (model.IsTwist(d)) w[d] = options.twist_soft_limit_weight;
  return w;
}

bool TrackerOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = "TrackerOptions: " + m;
    return false;
  };
  if (max_iterations < 1) return fail("max_iterations must be >= 1, got " + std::to_string(max_iterations));
  if (!(robust_cap_px > 0)) return fail("robust_cap_px must be > 0, got " + std::to_string(robust_cap_px));
  if (samples_per_ruling < 1 || samples_per_ruling > 64)
    return fail("samples_per_ruling must be in [1, 64], got " + std::to_string(samples_per_ruling));
  if (roi_margin_px < 2) return fail("roi_margin_px must be >= 2, got " + std::to_string(roi_margin_px));
  if (!(visibility_margin_px >= 0)) return fail("visibility_margin_px must be >= 0");
  if (!(function_tolerance > 0) || !(step_tolerance > 0)) return fail("function_tolerance and step_tolerance must be > 0");
  if (!(initial_lambda > 0)) return fail("initial_lambda must be > 0");
  if (!(lm_diagonal_floor >= 0) || !(lm_min_lambda >= 0)) return fail("lm_diagonal_floor and lm_min_lambda must be >= 0");
  if (!(prior_weight >= 0) || !(rest_prior_weight >= 0)) return fail("prior_weight and rest_prior_weight must be >= 0");
  if (!(twist_soft_limit_weight >= 0)) return fail("twist_soft_limit_weight must be >= 0");
  if (twist_reset_interval < 0) return fail("twist_reset_interval must be >= 0");
  if (roll_flip_interval < 0) return fail("roll_flip_interval must be >= 0, got " + std::to_string(roll_flip_interval));
  if (!(roll_flip_rms_factor >= 0))
    return fail("roll_flip_rms_factor must be >= 0, got " + std::to_string(roll_flip_rms_factor));
  if (!(roll_flip_partial_deg >= 0) || roll_flip_partial_deg > 180 || !(roll_flip_partial_max_bend_deg >= 0))
    return fail("roll_flip_partial_deg must be in [0, 180] and roll_flip_partial_max_bend_deg >= 0");
  if (!(roll_flip_max_residual_deg >= 0))
    return fail("roll_flip_max_residual_deg must be >= 0, got " + std::to_string(roll_flip_max_residual_deg));
  if (!(twist_soft_limit_margin >= 0) || twist_soft_limit_margin >= 0.5)
    return fail("twist_soft_limit_margin must be in [0, 0.5), got " + std::to_string(twist_soft_limit_margin));
  if (!(lost_rms_px > 0) || !(lost_jump_factor > 1)) return fail("lost_rms_px must be > 0 and lost_jump_factor > 1");
  if (!(second_start_rms_factor >= 0)) return fail("second_start_rms_factor must be >= 0");
  if (!(rms_jump_recovery_factor >= 0) || !(rms_jump_recovery_floor_px >= 0))
    return fail("rms_jump_recovery_factor and rms_jump_recovery_floor_px must be >= 0");
  if (min_points < 0) return fail("min_points must be >= 0");
  if (!(coverage_lost_fraction >= 0) || coverage_lost_fraction > 1)
    return fail("coverage_lost_fraction must be in [0, 1], got " + std::to_string(coverage_lost_fraction));
  if (!(coverage_dilate_px >= 0)) return fail("coverage_dilate_px must be >= 0");
  if (!(lm_extrapolation_max >= 0) || !(lm_stop_displacement_px >= 0) || !(lm_stop_joint_step_rad > 0))
    return fail("lm_extrapolation_max and lm_stop_displacement_px must be >= 0, lm_stop_joint_step_rad > 0");
  if (!(acceleration_prediction >= 0) || acceleration_prediction > 2)
    return fail("acceleration_prediction must be in [0, 2], got " + std::to_string(acceleration_prediction));
  if (!(coarse_to_fine_relative >= 0)) return fail("coarse_to_fine_relative must be >= 0");
  if (init_heading_samples < 1 || init_starts_per_chain < 1)
    return fail("init_heading_samples and init_starts_per_chain must be >= 1");
  if (!(init_twist_rms_tolerance >= 0) || !(init_twist_disagreement_tolerance >= 0))
    return fail("init_twist_rms_tolerance and init_twist_disagreement_tolerance must be >= 0");
  if (!(init_twist_margin >= 0) || init_twist_margin > 1)
    return fail("init_twist_margin must be in [0, 1], got " + std::to_string(init_twist_margin));
  if (!(reverse_weight >= 0)) return fail("reverse_weight must be >= 0, got " + std::to_string(reverse_weight));
  if (!(reverse_max_distance_px > 0))
    return fail("reverse_max_distance_px must be > 0, got " + std::to_string(reverse_max_distance_px));
  if (reverse_sample_step_px < 1 || reverse_sample_step_px > 64)
    return fail("reverse_sample_step_px must be in [1, 64], got " + std::to_string(reverse_sample_step_px));
  if (!(coverage_hull_lost_m3 >= 0) || !(coverage_hull_min_fraction >= 0))
    return fail("coverage_hull_lost_m3 and coverage_hull_min_fraction must be >= 0");
  if (!(visibility_update_displacement_px >= 0))
    return fail("visibility_update_displacement_px must be >= 0, got " +
                std::to_string(visibility_update_displacement_px));
  if (error) error->clear();
  return true;
}

const char* RobustLossName(RobustLoss loss) {
  switch (loss) {
    case RobustLoss::kNone: return "none";
    case RobustLoss::kHuber: return "huber";
    case RobustLoss::kCauchy: return "cauchy";
    case RobustLoss::kTruncated: return "truncated";
  }
  return "?";
}

bool ParseRestScales(const std::string& name, bool* model_scales) {
  if (name != "model" && name != "uniform") return false;
  *model_scales = name == "model";
  return true;
}

const char* TrackStatusName(TrackStatus s) {
  switch (s) {
    case TrackStatus::kInitialising: return "initialising";
    case TrackStatus::kTracking: return "tracking";
    case TrackStatus::kLost: return "lost";
    case TrackStatus::kReinitialising: return "reinitialising";
  }
  return "?";
}

class TrackerImpl {
 public:
  TrackerImpl(BodyModel m, calib::Rig r, TrackerOptions o)
      : model(std::move(m)), rig(std::move(r)), options(o), problem(model, rig), lm(model.num_params()),
        initializer(model, rig, options), fk(model), coverage(CoverageFor(options)) {
    std::string err;
    if (!options.IsValid(&err)) throw std::invalid_argument(err);
    if (rig.cameras.empty()) throw std::invalid_argument("Tracker: the rig has no camera");
    problem.options = ContourFitOptionsFrom(options);
    images.resize(rig.cameras.size());
    problem.SetDistanceImages(&images);
    outlines.resize(rig.cameras.size());
    saved_outlines.resize(rig.cameras.size());
    if (options.reverse_weight > 0) problem.SetObservedOutlines(&outlines);
    pose = Pose::Zero(model);
    torso_parts = TorsoParts(model);
    torso_free.assign(model.num_params(), false);
    for (int j = 0; j < BodyModel::kRootParams; ++j) torso_free[j] = true;
    for (int p : torso_parts)
      for (int d : model.parts()[p].dofs) torso_free[BodyModel::kRootParams + d] = true;
    rest_prior.assign(model.num_joint_dofs(), 0.0);
    for (int d = 0; d < model.num_joint_dofs(); ++d) {
      const double h = 0.5 * (model.dofs()[d].upper_rad - model.dofs()[d].lower_rad);
      const double scale = options.rest_prior_model_scales ? model.dofs()[d].rest_prior_scale : 1.0;
      rest_prior[d] = scale * options.rest_prior_weight / std::max(h * h, 1e-4);
    }
    twist_soft_limit = TwistSoftLimitWeights(model, options);
    twist_reset_frame.assign(model.num_joint_dofs(), -(1L << 40));
    roll_flip_frame.assign(model.num_parts(), -(1L << 40));
    partial_roll_frame.assign(model.num_parts(), -(1L << 40));
    // A hinge: a part with exactly one swing DOF (the forearm's flexion beside its twist; the knee).
    for (int c = 1; c < model.num_parts(); ++c) {
      int swing = -1, swings = 0;
      for (int d : model.parts()[c].dofs)
        if (!model.IsTwist(d)) swing = d, ++swings;
      if (swings == 1 && model.parts()[c].parent > 0) roll_flip_limbs.emplace_back(model.parts()[c].parent, swing);
    }
  }

  FrameResult Track(const std::vector<cv::Mat>& masks);
  // TrackerOptions::twist_reset_interval / limit_reset: re-fits from *fitted with every twist that ended in its soft
  // zone set to 0 with all DOFs of the parts it carries, and every swing DOF that ended at a hard limit set to 0
  // with all DOFs of its part and of the parts it carries (each DOF at most once per twist_reset_interval frames);
  // keeps the re-fit when its RMS is lower. Returns the LM iterations spent.
  int TryResetRefit(const LmOptions& lo, Pose* fitted, FitStats* st, FrameResult* res);
  // TrackerOptions::roll_flip_interval, on a fit above roll_flip_rms_factor x the running RMS: for every limb whose
  // hinge ended the frame where its mirrored bend is also inside the limits, a re-fit from the limb's half-turn flip
  // (HalfTurnLimb); for every limb bent by at most roll_flip_partial_max_bend_deg, re-fits from the limb turned by
  // +-roll_flip_partial_deg about its bone (RollAboutBone). Each kept when its RMS is lower. Returns the LM
  // iterations spent.
  int TryRollFlip(const LmOptions& lo, Pose* fitted, FitStats* st, FrameResult* res);
  // TrackerOptions::rms_jump_recovery_factor, on a frame flagged FrameResult::rms_jump: chain re-fits, then the
  // tracking solve; sets res->recovered when kept; returns the LM iterations.
  // The distance images afterwards are those around the recovered pose.
  int TryJumpRecovery(const std::vector<cv::Mat>& masks, const LmOptions& lo, Pose* fitted, FitStats* st,
                      FrameResult* res);
  // The frame fitted again from `from` and compared with *fitted on the distance images around `from`: true (and
  // *fitted, *st replaced) when the new fit has the lower RMS. Otherwise, with restore, the distance images (and
  // outline samples) of before the call are put back (kept aside, not computed again). Adds the LM iterations to
  // *iterations.
  bool RefitFrom(const Pose& from, const std::vector<cv::Mat>& masks, const LmOptions& lo, Pose* fitted, FitStats* st,
                 FrameResult* res, int* iterations, bool restore, const char* kind);
  // CONETRACK_ALT_TRACE (set in the environment when the tracker is made): one line on stderr per alternative fit
  // of a tracked frame (the coarse-to-fine fallback, second start, twist / limit reset, roll flip and partial
  // roll, jump recovery; frames counted from the tracker's first Track() call, from 0): the RMS it competed with,
  // its own, whether it was kept, its LM iterations, for a reset the DOFs it reset, for a roll flip the limb and
  // the flip's residual, and its RMS after each iteration (LmOptions::record_rms_history; none for the two-stage
  // coarse-to-fine fit). For tuning those triggers (tracker/BENCHMARKS.md, sessions 18 and 21).
  void TraceAlternative(const char* kind, double incumbent_px, double alternative_px, const LmSummary& s,
                        const std::string& what = "") const {
    if (!trace_alternatives) return;
    std::string history;
    char value[32];
    for (double r : s.rms_px_history) {
      std::snprintf(value, sizeof value, " %.4f", r);
      history += value;
    }
    std::fprintf(stderr, "alt: frame %ld %s: rms %.4f -> %.4f px (%s), %d iterations%s%s, rms after each:%s\n",
                 track_calls - 1, kind, incumbent_px, alternative_px, alternative_px < incumbent_px ? "kept" : "lost",
                 s.iterations, what.empty() ? "" : ", ", what.c_str(), history.c_str());
  }
  // TrackerOptions::second_start_rms_factor: the frame fitted again from the previous solution (`pose`); the lower
  // RMS wins. Returns the LM iterations spent.
  int TrySecondStart(const std::vector<cv::Mat>& masks, const LmOptions& lo, Pose* fitted, FitStats* st,
                     FrameResult* res);
  FrameResult Initialise(const std::vector<cv::Mat>& masks, TrackStatus status);
  static CoverageOptions CoverageFor(const TrackerOptions& o) {
    CoverageOptions c;
    c.dilate_px = o.coverage_dilate_px;
    return c;
  }
  // Coverage of `pose` against masks (fills the FrameResult fields); returns the unexplained fraction.
  double MeasureCoverage(const Pose& pose, const std::vector<cv::Mat>& masks, FrameResult* res) {
    ForwardKinematics(model, pose, &fk, false);
    coverage_silhouettes.Compute(model, fk, rig);
    coverage.Compute(coverage_silhouettes, masks, &coverage_stats);
    res->unexplained_fraction = coverage_stats.unexplained;
    res->iou = coverage_stats.iou;
    res->unexplained_per_camera = coverage_stats.unexplained_per_camera;
    res->unexplained_hull_m3 = -1;
    return coverage_stats.unexplained;
  }
  // After MeasureCoverage at a pose (fk and coverage hold it): whether the coverage test flags it, by the
  // unexplained fraction or (coverage_hull_lost_m3 > 0) by the multi-view unexplained volume.
  bool CoverageFlags(const std::vector<cv::Mat>& masks, FrameResult* res) {
    const double u = res->unexplained_fraction;
    if (u > options.coverage_lost_fraction) return true;
    if (!(options.coverage_hull_lost_m3 > 0) || !(u > options.coverage_hull_min_fraction)) return false;
    // The sampled region: the joint centres' box grown by an arm's length (a missing limb lies there).
    Eigen::AlignedBox3d bounds;
    for (int p = 0; p < model.num_parts(); ++p) bounds.extend(fk.world_from_part[p].translation());
    const double margin = 0.45 * model.height_m();
    bounds.min().array() -= margin;
    bounds.max().array() += margin;
    res->unexplained_hull_m3 = unexplained_hull.Measure(rig, masks, coverage, bounds).volume_m3;
    return res->unexplained_hull_m3 > options.coverage_hull_lost_m3;
  }
  bool CoverageOn() const { return options.coverage_lost_fraction > 0; }
  // The distance images (and, with the reverse term, the observed outline samples) inside the predicted body's box
  // at `at` plus the margin. The problem's silhouettes at `at` give the box; a fit from `at` reuses them.
  void PrepareImages(const Pose& at, const std::vector<cv::Mat>& masks) {
    problem.ComputeSilhouettes(at);
    ComputeDistanceImagesAroundBody(problem.silhouettes(), masks, options.roi_margin_px, options.signed_distance,
                                    &images);
    if (options.reverse_weight > 0)
      for (size_t c = 0; c < masks.size(); ++c) {
        outlines[c].clear();
        SampleObservedOutline(masks[c], images[c].roi(), options.reverse_sample_step_px, &outlines[c]);
      }
  }

  BodyModel model;
  calib::Rig rig;
  TrackerOptions options;
  ContourFitProblem problem;
  LmSolver lm;
  Initializer initializer;
  KinematicsData fk;
  SilhouetteCoverage coverage;
  UnexplainedHull unexplained_hull;
  PredictedSilhouettes coverage_silhouettes;
  CoverageStats coverage_stats;
  std::vector<DistanceImage> images;
  std::vector<std::vector<Eigen::Vector2d>> outlines;  // reverse term: observed outline samples per camera
  // RefitFrom's spare buffers: the images and outlines of before a refit that may be rejected (swapped, not copied;
  // the problem keeps pointing at `images` and `outlines`).
  std::vector<DistanceImage> saved_images;
  std::vector<std::vector<Eigen::Vector2d>> saved_outlines;
  Pose pose, prev_pose, prev2_pose, start;
  bool has_pose = false, has_prev = false, has_prev2 = false;  // prev2: the frame before prev (acceleration)
  double running_rms = -1;
  std::vector<double> rest_prior;  // per joint DOF (px^2/rad^2)
  std::vector<double> twist_soft_limit;  // per joint DOF (px^2/rad^2), empty when off
  long frame_index = 0;                  // tracked frames (twist reset bookkeeping)
  std::vector<long> twist_reset_frame;   // per joint DOF: frame_index of its last twist reset
  // TryRollFlip: (limb part, its child's hinge DOF) pairs, and per part the frame_index of its last flip.
  std::vector<std::pair<int, int>> roll_flip_limbs;
  std::vector<long> roll_flip_frame, partial_roll_frame;
  const bool trace_alternatives = std::getenv("CONETRACK_ALT_TRACE") != nullptr;
  long track_calls = 0;  // Track() calls so far (the trace's frame numbers)
  std::vector<int> torso_parts;    // coarse-to-fine fallback: parts and parameters of its first stage
  std::vector<bool> torso_free;
};

using Clock = std::chrono::steady_clock;
static double Ms(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

int TrackerImpl::TryResetRefit(const LmOptions& lo, Pose* fitted, FitStats* st, FrameResult* res) {
  const int nj = model.num_joint_dofs();
  // Which DOFs trigger (no copy of the pose on the frames where none does, i.e. almost all).
  auto triggers = [&](int d) {
    if (frame_index - twist_reset_frame[d] < options.twist_reset_interval) return false;
    const Dof& dof = model.dofs()[d];
    const double x = fitted->joint_angles_rad[d];
    if (twist_soft_limit[d] > 0) return SoftLimitExcess(dof, options.twist_soft_limit_margin, x) != 0;
    // A swing DOF at a hard limit far from the zero pose.
    const double tol = M_PI / 180, far = M_PI / 6;
    return options.limit_reset &&
           ((x < dof.lower_rad + tol && dof.lower_rad < -far) || (x > dof.upper_rad - tol && dof.upper_rad > far));
  };
  int first = 0;
  while (first < nj && !triggers(first)) ++first;
  if (first == nj) return 0;
  Pose alt = *fitted;
  for (int d = first; d < nj; ++d) {
    if (d > first && !triggers(d)) continue;
    twist_reset_frame[d] = frame_index;
    // 0 for the DOFs of the parts d carries; for a twist its own part keeps its other DOFs (the forearm its
    // flexion), for a swing DOF its whole part starts from 0.
    const int p = model.dofs()[d].part;
    const bool twist = twist_soft_limit[d] > 0;
    for (int e = 0; e < nj; ++e) {
      const int q = model.dofs()[e].part;
      if (model.ParamMovesPart(BodyModel::kRootParams + d, q) && (q != p || !twist || e == d))
        alt.joint_angles_rad[e] = 0;
    }
  }
  FitStats alt_st;
  const LmSummary s = lm.Solve(&problem, lo, {}, &alt, &alt_st);
  if (trace_alternatives) {
    std::string dofs = "from 0:";
    for (int d = first; d < nj; ++d)
      if (twist_reset_frame[d] == frame_index)
        dofs += " " + model.dofs()[d].name + (twist_soft_limit[d] > 0 ? " (twist)" : " (limit)");
    TraceAlternative("reset", st->rms_px, alt_st.rms_px, s, dofs);
  }
  ++res->lm_solves;
  res->twist_reset = true;
  if (alt_st.rms_px < st->rms_px) {
    *fitted = alt;
    *st = alt_st;
    res->twist_reset_kept = true;
  }
  return s.iterations;
}

int TrackerImpl::TryRollFlip(const LmOptions& lo, Pose* fitted, FitStats* st, FrameResult* res) {
  int iterations = 0;
  // A fit at the noise floor has nothing to gain: only a residual above the running RMS.
  if (!(running_rms > 0) ||
      st->rms_px <= options.roll_flip_rms_factor * std::max(running_rms, options.rms_jump_recovery_floor_px))
    return 0;
  // One alternative: the frame fitted from `alt`, kept when its RMS is lower.
  auto try_from = [&](Pose alt, const char* kind, const std::string& what) {
    FitStats alt_st;
    const LmSummary s = lm.Solve(&problem, lo, {}, &alt, &alt_st);
    iterations += s.iterations;
    ++res->lm_solves;
    res->roll_flip = true;
    TraceAlternative(kind, st->rms_px, alt_st.rms_px, s, what);
    if (!(alt_st.rms_px < st->rms_px)) return false;
    *fitted = alt;
    *st = alt_st;
    res->roll_flip_kept = true;
    return true;
  };
  bool fk_current = false;
  for (const auto& [limb, hinge] : roll_flip_limbs) {
    const Dof& h = model.dofs()[hinge];
    const double f = fitted->joint_angles_rad[hinge];
    // The mirrored bend -f must be inside the hinge's limits too.
    if (-f < h.lower_rad || -f > h.upper_rad || frame_index - roll_flip_frame[limb] < options.roll_flip_interval)
      continue;
    if (!fk_current) ForwardKinematics(model, *fitted, &fk, false);
    fk_current = true;
    Pose alt = *fitted;
    const double residual = HalfTurnLimb(model, fk, limb, &alt);
    if (residual > options.roll_flip_max_residual_deg * M_PI / 180) continue;  // the joints cannot turn it
    roll_flip_frame[limb] = frame_index;
    if (try_from(alt, "roll flip",
                 model.parts()[limb].name + " (flip residual " + std::to_string(residual * 180 / M_PI) + " deg)"))
      fk_current = false;
  }
  // The partial rolls: the limb turned rigidly by +-roll_flip_partial_deg about its bone (its elbow's bend turns
  // with it), for a bend up to roll_flip_partial_max_bend_deg.
  const double partial = options.roll_flip_partial_deg * M_PI / 180;
  if (partial > 0)
    for (const auto& [limb, hinge] : roll_flip_limbs) {
      if (std::abs(fitted->joint_angles_rad[hinge]) > options.roll_flip_partial_max_bend_deg * M_PI / 180 ||
          frame_index - partial_roll_frame[limb] < options.roll_flip_interval)
        continue;
      if (!fk_current) ForwardKinematics(model, *fitted, &fk, false);
      fk_current = true;
      const Pose base = *fitted;  // both turns start from the pose fk holds
      for (const double sign : {1.0, -1.0}) {
        Pose alt = base;
        // A turn the upper arm's limits cannot take is not tried.
        if (RollAboutBone(model, fk, limb, sign * partial, &alt) > options.roll_flip_max_residual_deg * M_PI / 180)
          continue;
        partial_roll_frame[limb] = frame_index;
        if (try_from(alt, "partial roll",
                     model.parts()[limb].name + (sign > 0 ? " +" : " -") +
                         std::to_string(options.roll_flip_partial_deg) + " deg"))
          fk_current = false;
      }
    }
  return iterations;
}

bool TrackerImpl::RefitFrom(const Pose& from, const std::vector<cv::Mat>& masks, const LmOptions& lo, Pose* fitted,
                            FitStats* st, FrameResult* res, int* iterations, bool restore, const char* kind) {
  // Both fits on the distance images around `from` (it may lie outside the box of the images *st was measured on).
  if (restore) {
    std::swap(images, saved_images);
    std::swap(outlines, saved_outlines);
  }
  Pose alt = from;
  PrepareImages(alt, masks);
  FitStats alt_st, cur_st;
  const LmSummary s = lm.Solve(&problem, lo, {}, &alt, &alt_st);
  *iterations += s.iterations;
  ++res->lm_solves;
  problem.UpdateVisibility(*fitted);
  problem.Evaluate(*fitted, false, &cur_st);
  TraceAlternative(kind, cur_st.rms_px, alt_st.rms_px, s);
  if (alt_st.rms_px < cur_st.rms_px) {
    *fitted = alt;
    *st = alt_st;
    return true;
  }
  if (restore) {
    // The problem's hidden points and reverse matches stay those of the comparison above (on the alternative's
    // images): whatever uses the problem next (a solve, the coverage recovery, the next frame) starts with an
    // UpdateVisibility of its own, which depends on the pose, the images and the outlines only.
    std::swap(images, saved_images);
    std::swap(outlines, saved_outlines);
  }
  return false;
}

int TrackerImpl::TrySecondStart(const std::vector<cv::Mat>& masks, const LmOptions& lo, Pose* fitted, FitStats* st,
                                FrameResult* res) {
  int iterations = 0;
  // When the first fit stays: back to the images around the predicted start, on which *st was measured (the later
  // reset re-fits compare against it).
  res->second_start = RefitFrom(pose, masks, lo, fitted, st, res, &iterations, true, "second start") ? 2 : 1;
  return iterations;
}

int TrackerImpl::TryJumpRecovery(const std::vector<cv::Mat>& masks, const LmOptions& lo, Pose* fitted, FitStats* st,
                                 FrameResult* res) {
  const InitResult rec = initializer.Recover(masks, *fitted);
  ++res->lm_solves;
  int iterations = rec.iterations;
  if (!rec.ok || !(rec.disagreement < rec.swap_disagreement)) return iterations;
  if (RefitFrom(rec.pose, masks, lo, fitted, st, res, &iterations, false, "jump recovery")) res->recovered = true;
  return iterations;
}

FrameResult TrackerImpl::Initialise(const std::vector<cv::Mat>& masks, TrackStatus status) {
  FrameResult res;
  const auto t0 = Clock::now();
  const InitResult init = initializer.Run(masks);
  res.initialised = true;
  res.ms_fit = Ms(t0, Clock::now());
  res.ms_total = res.ms_fit;
  res.iterations = init.iterations;
  if (!init.ok) {
    res.status = TrackStatus::kLost;
    res.pose = pose;
    has_pose = false;
    return res;
  }
  pose = init.pose;
  has_pose = true;
  has_prev = has_prev2 = false;
  running_rms = -1;
  res.pose = pose;
  res.rms_px = res.initial_rms_px = init.rms_px;
  res.lm_solves = 1;
  if (CoverageOn()) {
    MeasureCoverage(pose, masks, &res);
    res.coverage_lost = CoverageFlags(masks, &res);
  }
  res.status = init.rms_px <= options.lost_rms_px ? TrackStatus::kTracking : status;
  if (res.status != TrackStatus::kTracking) has_pose = false;  // try again next frame
  return res;
}

FrameResult TrackerImpl::Track(const std::vector<cv::Mat>& masks) {
  if (masks.size() != rig.cameras.size())
    throw std::invalid_argument("Tracker::Track: " + std::to_string(masks.size()) + " masks for a rig of " +
                                std::to_string(rig.cameras.size()) + " cameras");
  for (size_t c = 0; c < masks.size(); ++c) {
    const calib::Camera& cam = rig.cameras[c];
    if (masks[c].type() != CV_8UC1 || masks[c].cols != cam.width() || masks[c].rows != cam.height())
      throw std::invalid_argument("Tracker::Track: mask " + std::to_string(c) + " (camera " + cam.name() +
                                  ") must be CV_8UC1 " + std::to_string(cam.width()) + "x" +
                                  std::to_string(cam.height()));
  }
  ++track_calls;
  if (!has_pose) return Initialise(masks, TrackStatus::kInitialising);

  FrameResult res;
  const auto t0 = Clock::now();
  // Start pose: the previous solution, optionally with a constant-velocity prediction.
  start = pose;
  if (options.constant_velocity && has_prev) {
    Eigen::VectorXd v = pose.Minus(prev_pose);
    if (options.acceleration_prediction > 0 && has_prev2)
      v += options.acceleration_prediction * (v - prev_pose.Minus(prev2_pose));
    start.Plus(v);
    start.ClampToLimits(model);
  }
  // Distance transforms inside the predicted body's box + margin.
  PrepareImages(start, masks);
  const auto t1 = Clock::now();
  res.ms_distance_transform = Ms(t0, t1);

  Pose fitted = start;
  LmOptions lo;
  lo.max_iterations = options.max_iterations;
  lo.function_tolerance =
      options.lm_tracking_function_tolerance > 0 ? options.lm_tracking_function_tolerance : options.function_tolerance;
  lo.step_tolerance = options.step_tolerance;
  lo.initial_lambda = options.initial_lambda;
  lo.update_visibility_each_step = true;
  lo.max_visibility_updates = options.max_visibility_updates;
  lo.visibility_update_displacement_px = options.visibility_update_displacement_px;
  lo.prior_weight = options.prior_weight;
  lo.max_step_rad = options.max_step_rad;
  lo.diagonal_floor = options.lm_diagonal_floor;
  lo.min_lambda = options.lm_tracking_min_lambda >= 0 ? options.lm_tracking_min_lambda : options.lm_min_lambda;
  lo.extrapolation_max = options.lm_extrapolation_max;
  lo.extrapolation_min_rho = options.lm_extrapolation_min_rho;
  lo.extrapolation_max_extra_rad = options.lm_extrapolation_max_extra_rad;
  lo.stop_displacement_px = options.lm_stop_displacement_px;
  lo.stop_joint_step_rad = options.lm_stop_joint_step_rad;
  lo.rest_prior = rest_prior;
  lo.rest_prior_observed_px2 = options.rest_prior_observed_px2;
  lo.soft_limit = twist_soft_limit;
  lo.soft_limit_margin = options.twist_soft_limit_margin;
  lo.record_rms_history = trace_alternatives;  // printed by TraceAlternative
  FitStats st;
  const LmSummary sum = lm.Solve(&problem, lo, {}, &fitted, &st);
  res.initial_rms_px = sum.initial_rms_px;
  int iterations = sum.iterations;
  res.lm_solves = 1;
  // Far from the solution (a large residual at the start that the fit did not remove): coarse to fine from the
  // start pose, the root and torso first (limbs still drawn, as occluders), then everything; keep the better.
  const double c2f_accept = std::max(options.coarse_to_fine_accept_rms_px,
                                     running_rms > 0 ? options.coarse_to_fine_relative * running_rms : 0.0);
  if (options.coarse_to_fine_rms_px > 0 && sum.initial_rms_px > options.coarse_to_fine_rms_px &&
      st.rms_px > c2f_accept) {
    Pose alt = start;
    std::fill(problem.active_parts.begin(), problem.active_parts.end(), false);
    for (int p : torso_parts) problem.active_parts[p] = true;
    const LmSummary s1 = lm.Solve(&problem, lo, torso_free, &alt);
    std::fill(problem.active_parts.begin(), problem.active_parts.end(), true);
    FitStats alt_st;
    const LmSummary s2 = lm.Solve(&problem, lo, {}, &alt, &alt_st);
    iterations += s1.iterations + s2.iterations;
    res.lm_solves += 2;
    res.coarse_to_fine = true;
    LmSummary both;  // for the trace: the two stages' iterations, and no single history to print
    both.iterations = s1.iterations + s2.iterations;
    TraceAlternative("coarse-to-fine", st.rms_px, alt_st.rms_px, both);
    if (alt_st.rms_px < st.rms_px) {
      fitted = alt;
      st = alt_st;
    }
  }
  if (options.second_start_rms_factor > 0 && options.constant_velocity && has_prev && running_rms > 0 &&
      st.rms_px > options.second_start_rms_factor * std::max(running_rms, options.rms_jump_recovery_floor_px))
    iterations += TrySecondStart(masks, lo, &fitted, &st, &res);
  ++frame_index;
  if (options.twist_reset_interval > 0 && !twist_soft_limit.empty())
    iterations += TryResetRefit(lo, &fitted, &st, &res);
  if (options.roll_flip_interval > 0) iterations += TryRollFlip(lo, &fitted, &st, &res);
  if (options.rms_jump_recovery_factor > 0 && running_rms > 0 &&
      st.rms_px > options.rms_jump_recovery_factor * std::max(running_rms, options.rms_jump_recovery_floor_px)) {
    res.rms_jump = true;
    // Without coverage_recovery only flagged, as the coverage test.
    if (options.coverage_recovery) iterations += TryJumpRecovery(masks, lo, &fitted, &st, &res);
  }
  // Silhouette coverage: observed foreground that no predicted part explains (a limb folded into the torso, a
  // wrong leg) is invisible to the model-to-image chamfer; re-fit the limb chains when it is too large.
  bool coverage_lost = false;
  bool flagged = false;
  if (CoverageOn()) {
    MeasureCoverage(fitted, masks, &res);
    flagged = CoverageFlags(masks, &res);
  }
  if (flagged) {
    res.coverage_lost = coverage_lost = true;
    if (options.coverage_recovery) {
      const InitResult rec = initializer.Recover(masks, fitted);
      iterations += rec.iterations;
      ++res.lm_solves;
      FrameResult cov;
      const double u = rec.ok ? MeasureCoverage(rec.pose, masks, &cov) : 1.0;
      if (rec.ok && u < res.unexplained_fraction && rec.disagreement < rec.swap_disagreement) {
        fitted = rec.pose;
        res.recovered = true;
        res.unexplained_fraction = cov.unexplained_fraction;
        res.iou = cov.iou;
        res.unexplained_per_camera = cov.unexplained_per_camera;
        coverage_lost = CoverageFlags(masks, &cov);
        res.unexplained_hull_m3 = cov.unexplained_hull_m3;
        // The tracker's statistics at the recovered pose, with distance images that cover it.
        PrepareImages(fitted, masks);
        problem.UpdateVisibility(fitted);
        problem.Evaluate(fitted, false, &st);
      }
    }
  }
  const auto t2 = Clock::now();
  res.ms_fit = Ms(t1, t2);
  res.ms_total = Ms(t0, t2);
  res.iterations = iterations;
  res.rms_px = st.rms_px;
  res.rms_px_per_camera = st.rms_px_per_camera;
  res.num_points = st.num_points;
  res.num_hidden = st.num_hidden;
  res.reverse_rms_px = st.reverse_rms_px;
  res.num_reverse_matches = st.num_reverse_matches;
  res.pose = fitted;

  const bool jump = running_rms > 0 && st.rms_px > options.lost_jump_factor * std::max(running_rms, 0.5);
  const bool lost = st.rms_px > options.lost_rms_px || jump || st.num_points < options.min_points;
  if (!lost && coverage_lost && !res.recovered && options.coverage_recovery && options.auto_reinitialise) {
    // The chain re-fits did not explain the silhouettes: re-initialise the body, kept only if it explains more.
    const Pose keep_pose = pose, keep_prev = prev_pose;
    const bool keep_has_prev = has_prev, keep_has_prev2 = has_prev2;
    const double keep_running = running_rms;
    FrameResult re = Initialise(masks, TrackStatus::kReinitialising);
    if (re.status == TrackStatus::kTracking && re.unexplained_fraction >= 0 &&
        re.unexplained_fraction < res.unexplained_fraction) {
      re.ms_distance_transform += res.ms_distance_transform;
      re.ms_total += res.ms_total;
      re.iterations += res.iterations;
      re.lm_solves += res.lm_solves;
      re.initial_rms_px = res.initial_rms_px;
      re.coverage_lost = true;
      return re;
    }
    pose = keep_pose, prev_pose = keep_prev, has_prev = keep_has_prev, running_rms = keep_running;
    has_prev2 = keep_has_prev2;
    has_pose = true;
    res.ms_fit += re.ms_fit;
    res.ms_total += re.ms_fit;
    res.iterations += re.iterations;
    res.lm_solves += re.lm_solves;
  }
  if (lost) {
    res.status = TrackStatus::kLost;
    if (options.auto_reinitialise) {
      FrameResult re = Initialise(masks, TrackStatus::kReinitialising);
      re.ms_distance_transform += res.ms_distance_transform;
      re.ms_total += res.ms_total;
      re.iterations += res.iterations;
      re.lm_solves += res.lm_solves;
      re.initial_rms_px = res.initial_rms_px;
      re.coverage_lost = re.coverage_lost || res.coverage_lost;
      if (re.status != TrackStatus::kTracking) re.status = TrackStatus::kReinitialising;
      return re;
    }
    has_pose = false;
    return res;
  }
  res.status = TrackStatus::kTracking;
  prev2_pose = prev_pose;
  has_prev2 = has_prev && !res.recovered;
  prev_pose = pose;
  has_prev = !res.recovered;  // no velocity across a recovery's jump
  pose = fitted;
  running_rms = running_rms < 0 ? st.rms_px : 0.8 * running_rms + 0.2 * st.rms_px;
  return res;
}

Tracker::Tracker(BodyModel model, calib::Rig rig, TrackerOptions options)
    : impl_(std::make_unique<TrackerImpl>(std::move(model), std::move(rig), options)) {}
Tracker::~Tracker() = default;
Tracker::Tracker(Tracker&&) noexcept = default;
Tracker& Tracker::operator=(Tracker&&) noexcept = default;

FrameResult Tracker::Track(const std::vector<cv::Mat>& masks) { return impl_->Track(masks); }

void Tracker::SetPose(const Pose& pose) {
  impl_->pose = pose;
  impl_->has_pose = true;
  impl_->has_prev = false;
  impl_->running_rms = -1;
}

void Tracker::Reset() {
  impl_->has_pose = false;
  impl_->has_prev = false;
  impl_->running_rms = -1;
}

const BodyModel& Tracker::model() const { return impl_->model; }
const calib::Rig& Tracker::rig() const { return impl_->rig; }
const TrackerOptions& Tracker::options() const { return impl_->options; }
const Pose& Tracker::pose() const { return impl_->pose; }

}  // namespace conetrack::tracker
