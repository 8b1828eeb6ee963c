// bench_tracker: speed and quality of the tracker core on a clean synthetic
// sequence (tracking model = rendering model, no noise, no calibration error).
//
// Renders the built-in motion (or a BVH file retargeted to the model) on the
// default six-camera 800x600 ring rig, tracks it frame by frame from the
// previous solution (frame 0: the true pose, or --auto-init), and prints:
//  - per-frame ms, split into distance images (outlines and column sweeps, all cameras; the pixels' distances
//    are computed on demand inside the fit, tracker/chamfer.h)
//    and fit (contour prediction + visibility + LM), on one core;
//  - quality: mean absolute joint-angle error over the 48 joint DOFs, MPJPE of
//    the 19 joint centres, RMS chamfer distance after fitting, median and
//    mean LM iterations, lost frames (MPJPE > 100 mm);
//  - the cost of the analytic Jacobian (dD/dPhi, every contour point, 54
//    columns, ContourFitProblem::Residuals) against a numeric central-difference
//    Jacobian (108 residual evaluations) at the same poses, in the same run,
//    and of the solver's screw-space J^T J accumulation (Evaluate with_jacobian).
//
// Usage: bench_tracker [--frames N] [--bvh FILE] [--no-sliding] [--no-visibility]
//                      [--auto-init] [--unsigned] [--samples S] [--prior W] [--rest W] [--uniform-rest] [--twist-soft-limit W]
//                      [--twist-reset N] [--no-limit-reset] [--roll-flip N] [--jump-recovery F]
//                      [--floor F] [--min-lambda L] [--ftol T] [--max-iterations N] [--margin PX]
//                      [--visibility-updates N] [--rematch-px P] [--no-jacobian-check] [--coverage F]
//                      [--no-coverage-recovery] [--coverage-hull-l L] [--csv FILE] [--verbose]
//                      LM / prediction experiments: [--extrapolate A] [--extrapolate-rho R] [--extrapolate-extra-deg D]
//                      [--stop-px P] [--stop-joint-deg D] [--track-min-lambda L] [--initial-lambda L]
//                      [--acceleration W] [--no-constant-velocity] [--model FILE.body]
//                      reverse term: [--reverse-weight W] [--reverse-cap PX] [--reverse-step PX]
// Benchmarks print figures; nothing here is a timed test.
#include <opencv2/core.hpp>
#include <time.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "calib/synthetic_rig.h"
#include "tracker/bvh.h"
#include "tracker/chamfer.h"
#include "tracker/coverage.h"
#include "tracker/visibility.h"
#include "tracker/motion.h"
#include "tracker/render.h"
#include "tracker/retarget.h"
#include "tracker/solver.h"
#include "tracker/tracker.h"

using namespace conetrack;
using namespace conetrack::tracker;
using Clock = std::chrono::steady_clock;

namespace {

double Ms(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double, std::milli>(b - a).count(); }

// CPU time of the calling thread (ms): robust to other processes sharing the cores, unlike wall time.
double ThreadCpuMs() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

[[noreturn]] void Usage(const char* why) {
  std::fprintf(stderr,
               "bench_tracker: %s\nusage: bench_tracker [--frames N] [--bvh FILE] [--no-sliding] [--no-visibility]\n"
               "                     [--auto-init] [--unsigned] [--samples S] [--prior W] [--rest W] [--uniform-rest] [--floor F]\n"
               "                     [--twist-soft-limit W] [--twist-reset N] [--no-limit-reset] [--roll-flip N] [--jump-recovery F]\n"
               "                     [--second-start F]\n"
               "                     [--min-lambda L] [--ftol T] [--max-iterations N] [--margin PX]\n"
               "                     [--visibility-updates N] [--rematch-px P] [--no-jacobian-check] [--csv FILE]\n"
               "                     [--verbose]\n"
               "                     [--reverse-weight W] [--reverse-cap PX] [--reverse-step PX] [--coverage-hull-l L]\n",
               why);
  std::exit(2);
}

}  // namespace

int main(int argc, char** argv) {
  int frames = 300;
  std::string bvh_path, csv_path, model_path;
  TrackerOptions options;
  bool auto_init = false, verbose = false, jacobian_check = true;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) Usage(("missing value after " + a).c_str());
      return argv[++i];
    };
    if (a == "--frames") frames = std::atoi(value().c_str());
    else if (a == "--bvh") bvh_path = value();
    else if (a == "--csv") csv_path = value();
    else if (a == "--no-sliding") options.use_sliding = false;
    else if (a == "--no-visibility") options.visibility = false;
    else if (a == "--auto-init") auto_init = true;
    else if (a == "--unsigned") options.signed_distance = false;
    else if (a == "--samples") options.samples_per_ruling = std::atoi(value().c_str());
    else if (a == "--prior") options.prior_weight = std::atof(value().c_str());
    else if (a == "--rest") options.rest_prior_weight = std::atof(value().c_str());
    else if (a == "--rest-observed") options.rest_prior_observed_px2 = std::atof(value().c_str());
    else if (a == "--uniform-rest") options.rest_prior_model_scales = false;
    else if (a == "--twist-soft-limit") options.twist_soft_limit_weight = std::atof(value().c_str());
    else if (a == "--twist-reset") options.twist_reset_interval = std::atoi(value().c_str());
    else if (a == "--no-limit-reset") options.limit_reset = false;
    else if (a == "--roll-flip") options.roll_flip_interval = std::atoi(value().c_str());
    else if (a == "--jump-recovery") options.rms_jump_recovery_factor = std::atof(value().c_str());
    else if (a == "--second-start") options.second_start_rms_factor = std::atof(value().c_str());
    else if (a == "--floor") options.lm_diagonal_floor = std::atof(value().c_str());
    else if (a == "--min-lambda") options.lm_min_lambda = std::atof(value().c_str());
    else if (a == "--ftol") options.function_tolerance = std::atof(value().c_str());
    else if (a == "--extrapolate") options.lm_extrapolation_max = std::atof(value().c_str());
    else if (a == "--extrapolate-rho") options.lm_extrapolation_min_rho = std::atof(value().c_str());
    else if (a == "--track-min-lambda") options.lm_tracking_min_lambda = std::atof(value().c_str());
    else if (a == "--extrapolate-extra-deg") options.lm_extrapolation_max_extra_rad = std::atof(value().c_str()) * M_PI / 180;
    else if (a == "--model") model_path = value();
    else if (a == "--track-ftol") options.lm_tracking_function_tolerance = std::atof(value().c_str());
    else if (a == "--acceleration") options.acceleration_prediction = std::atof(value().c_str());
    else if (a == "--initial-lambda") options.initial_lambda = std::atof(value().c_str());
    else if (a == "--stop-px") options.lm_stop_displacement_px = std::atof(value().c_str());
    else if (a == "--stop-joint-deg") options.lm_stop_joint_step_rad = std::atof(value().c_str()) * M_PI / 180;
    else if (a == "--no-constant-velocity") options.constant_velocity = false;
    else if (a == "--max-iterations") options.max_iterations = std::atoi(value().c_str());
    else if (a == "--visibility-updates") options.max_visibility_updates = std::atoi(value().c_str());
    else if (a == "--rematch-px") options.visibility_update_displacement_px = std::atof(value().c_str());
    else if (a == "--margin") options.visibility_margin_px = std::atof(value().c_str());
    else if (a == "--no-jacobian-check") jacobian_check = false;
    else if (a == "--coverage") options.coverage_lost_fraction = std::atof(value().c_str());
    else if (a == "--coverage-hull-l") options.coverage_hull_lost_m3 = std::atof(value().c_str()) / 1000;
    else if (a == "--no-coverage-recovery") options.coverage_recovery = false;
    else if (a == "--reverse-weight") options.reverse_weight = std::atof(value().c_str());
    else if (a == "--reverse-cap") options.reverse_max_distance_px = std::atof(value().c_str());
    else if (a == "--reverse-step") options.reverse_sample_step_px = std::atoi(value().c_str());
    else if (a == "--verbose") verbose = true;
    else Usage(("unknown option " + a).c_str());
  }
  if (frames < 2) Usage("--frames must be >= 2");
  std::string err;
  if (!options.IsValid(&err)) Usage(err.c_str());
  cv::setNumThreads(1);  // one core

  BodyModel model = model_path.empty() ? BodyModel::DefaultAdult() : BodyModel::Load(model_path);
  Motion motion;
  if (bvh_path.empty()) {
    motion = BuiltinMotion(model, 30, frames);
  } else {
    RetargetOptions ro;
    ro.target_fps = 30;
    ro.max_frames = frames;
    RetargetResult rr = RetargetBvh(LoadBvh(bvh_path), model, ro);
    model = rr.model;
    motion = rr.motion;
    std::printf("%s\n", rr.report.Summary().c_str());
  }
  frames = std::min(frames, motion.num_frames());
  const calib::Rig rig = calib::MakeRingRig();
  std::printf("sequence: %s, %d frames at %.0f fps, %zu cameras %dx%d, sliding %s, visibility %s, %s distance, "
              "%d samples/ruling, prior %.0f, rest prior %.1f, LM floor %.0f min lambda %.0e ftol %.0e\n",
              bvh_path.empty() ? "built-in motion" : bvh_path.c_str(), frames, motion.fps, rig.cameras.size(),
              rig.cameras[0].width(), rig.cameras[0].height(), options.use_sliding ? "on" : "off",
              options.visibility ? "on" : "off", options.signed_distance ? "signed" : "unsigned",
              options.samples_per_ruling, options.prior_weight, options.rest_prior_weight, options.lm_diagonal_floor,
              options.lm_min_lambda, options.function_tolerance);

  Tracker tracker(model, rig, options);
  KinematicsData fk_true(model), fk_est(model);
  std::vector<cv::Mat> masks(rig.cameras.size());
  std::vector<double> iters, ms_total, ms_dt, ms_fit, angle_err, mpjpe, rms, cpu_ms;
  std::vector<double> worst_dof(model.num_joint_dofs(), 0.0), sum_dof(model.num_joint_dofs(), 0.0);
  int lost = 0, lost_status = 0, reinit = 0, coverage_flagged = 0, recovered = 0, lost_flagged = 0;
  std::vector<double> lm_solves, coverage_cpu_ms, unexplained, reverse_rms, reverse_matches;
  SilhouetteCoverage coverage_probe;  // the coverage test's own cost, measured apart (same computation as Track's)
  PredictedSilhouettes probe_silhouettes;
  CoverageStats probe_stats;
  FILE* csv = csv_path.empty() ? nullptr : std::fopen(csv_path.c_str(), "w");
  if (csv) std::fprintf(csv, "frame,status,iterations,initial_rms_px,rms_px,angle_err_deg,mpjpe_mm,ms_dt,ms_fit\n");
  for (int f = 0; f < frames; ++f) {
    const Pose& truth = motion.poses[f];
    ForwardKinematics(model, truth, &fk_true, false);
    for (size_t c = 0; c < rig.cameras.size(); ++c) RenderSilhouette(model, fk_true, rig.cameras[c], &masks[c]);
    if (f == 0 && !auto_init) tracker.SetPose(truth);
    const double cpu0 = ThreadCpuMs();
    const FrameResult r = tracker.Track(masks);
    const double cpu = ThreadCpuMs() - cpu0;
    ForwardKinematics(model, r.pose, &fk_est, false);
    double e = 0;
    for (int d = 0; d < model.num_joint_dofs(); ++d) {
      const double ad = std::abs(r.pose.joint_angles_rad[d] - truth.joint_angles_rad[d]) * 180 / M_PI;
      e += ad;
      sum_dof[d] += ad;
      worst_dof[d] = std::max(worst_dof[d], ad);
    }
    e /= model.num_joint_dofs();
    double j = 0;
    for (int p = 0; p < model.num_parts(); ++p)
      j += (fk_true.world_from_part[p].translation() - fk_est.world_from_part[p].translation()).norm();
    j = 1000 * j / model.num_parts();
    if (j > 100) ++lost;
    if (r.coverage_lost) ++coverage_flagged;
    if (r.recovered) ++recovered;
    if (j > 100 && (r.coverage_lost || r.status != TrackStatus::kTracking)) ++lost_flagged;
    if (r.unexplained_fraction >= 0) unexplained.push_back(r.unexplained_fraction);
    {
      const double c0 = ThreadCpuMs();
      probe_silhouettes.Compute(model, fk_est, rig);
      coverage_probe.Compute(probe_silhouettes, masks, &probe_stats);
      coverage_cpu_ms.push_back(ThreadCpuMs() - c0);
    }
    if (r.status != TrackStatus::kTracking) ++lost_status;
    if (r.initialised) ++reinit;
    const bool timed = !r.initialised;  // initialisation frames are not tracking frames
    if (timed) {
      iters.push_back(r.iterations);
      lm_solves.push_back(r.lm_solves);
      ms_total.push_back(r.ms_total);
      ms_dt.push_back(r.ms_distance_transform);
      ms_fit.push_back(r.ms_fit);
      cpu_ms.push_back(cpu);
    }
    angle_err.push_back(e);
    mpjpe.push_back(j);
    rms.push_back(r.rms_px);
    if (r.num_reverse_matches > 0) reverse_rms.push_back(r.reverse_rms_px), reverse_matches.push_back(r.num_reverse_matches);
    if (csv)
      std::fprintf(csv, "%d,%s,%d,%.4f,%.4f,%.4f,%.3f,%.3f,%.3f\n", f, TrackStatusName(r.status), r.iterations,
                   r.initial_rms_px, r.rms_px, e, j, r.ms_distance_transform, r.ms_fit);
    if (verbose || f % 50 == 0)
      std::printf("frame %4d %-14s it %2d rms %.3f -> %.3f px  err %.3f deg  mpjpe %.2f mm  dt %.2f fit %.2f ms\n", f,
                  TrackStatusName(r.status), r.iterations, r.initial_rms_px, r.rms_px, e, j, r.ms_distance_transform,
                  r.ms_fit);
  }
  if (csv) std::fclose(csv);
  auto mean = [](const std::vector<double>& v) {
    double s = 0;
    for (double x : v) s += x;
    return v.empty() ? 0.0 : s / v.size();
  };
  std::printf("\nquality: mean_angle_error_deg %.3f  mpjpe_mm %.2f  rms_px %.3f  median_iterations %.1f  "
              "mean_iterations %.2f  lost_frames %d (status not tracking: %d, initialisations: %d)\n",
              mean(angle_err), mean(mpjpe), mean(rms), Median(iters), mean(iters), lost, lost_status, reinit);
  std::printf("lost-track detection: coverage test flagged %d frames (threshold %.3f), %d recovered by chain re-fits, "
              "%d of the %d lost frames flagged; unexplained fraction mean %.4f max %.4f; LM solves per tracked frame "
              "mean %.2f\n",
              coverage_flagged, options.coverage_lost_fraction, recovered, lost_flagged, lost, mean(unexplained),
              unexplained.empty() ? 0.0 : *std::max_element(unexplained.begin(), unexplained.end()), mean(lm_solves));
  if (options.reverse_weight > 0)
    std::printf("reverse term (weight %.3g, cap %.1f px, step %d px): reverse rms mean %.3f px over %zu frames, "
                "matched observed samples per frame mean %.0f\n",
                options.reverse_weight, options.reverse_max_distance_px, options.reverse_sample_step_px,
                mean(reverse_rms), reverse_rms.size(), mean(reverse_matches));
  std::printf("coverage test cost (thread CPU, predicted silhouettes + coverage, measured apart): %.3f ms/frame\n",
              mean(coverage_cpu_ms));
  std::printf("speed (tracking frames, one core): %.2f ms/frame (median %.2f) = distance images %.2f + fit %.2f\n",
              mean(ms_total), Median(ms_total), mean(ms_dt), mean(ms_fit));
  std::printf("speed (thread CPU time of Track(), unaffected by other processes' load): %.2f ms/frame (median %.2f)\n",
              mean(cpu_ms), Median(cpu_ms));
  std::printf("joint DOFs with the largest mean error (deg):");
  std::vector<int> order(model.num_joint_dofs());
  for (int d = 0; d < model.num_joint_dofs(); ++d) order[d] = d;
  std::sort(order.begin(), order.end(), [&](int a, int b) { return sum_dof[a] > sum_dof[b]; });
  for (int k = 0; k < 8; ++k)
    std::printf(" %s %.2f (max %.1f)", model.dofs()[order[k]].name.c_str(), sum_dof[order[k]] / frames,
                worst_dof[order[k]]);
  std::printf("\n");

  // Analytic against numeric Jacobian, same problem, same poses, same run.
  if (jacobian_check) {
    ContourFitProblem problem(model, rig);
    problem.options.use_sliding = options.use_sliding;
    problem.options.visibility = options.visibility;
    problem.options.samples_per_ruling = options.samples_per_ruling;
    std::vector<DistanceImage> images(rig.cameras.size());
    problem.SetDistanceImages(&images);
    const int n = model.num_params();
    Eigen::VectorXd r, rp, rm;
    Eigen::MatrixXd J, Jn(1, 1);
    std::vector<char> valid, vp;
    double ms_analytic = 0, ms_numeric = 0, ms_jtj = 0;
    std::vector<double> row_rel;
    int samples = 0;
    const int reps = 3;
    for (int f = 0; f < frames; f += std::max(1, frames / 10)) {
      ForwardKinematics(model, motion.poses[f], &fk_true, false);
      for (size_t c = 0; c < rig.cameras.size(); ++c) {
        RenderSilhouette(model, fk_true, rig.cameras[c], &masks[c]);
        images[c].Compute(masks[c], cv::Rect(), options.signed_distance);
      }
      Pose pose = motion.poses[f];
      Eigen::VectorXd off = Eigen::VectorXd::Constant(n, 0.02);
      pose.Plus(off);  // off the optimum: non-zero residuals everywhere
      problem.UpdateVisibility(pose);
      auto t0 = Clock::now();
      for (int k = 0; k < reps; ++k) problem.Residuals(pose, &r, &J, &valid);
      auto t1 = Clock::now();
      for (int k = 0; k < reps; ++k) problem.Evaluate(pose, true);
      auto t2 = Clock::now();
      Jn.setZero(r.size(), n);
      const double e = 1e-6;
      for (int k = 0; k < reps; ++k)
        for (int jj = 0; jj < n; ++jj) {
          Pose qp = pose, qm = pose;
          Eigen::VectorXd d = Eigen::VectorXd::Zero(n);
          d[jj] = e;
          qp.Plus(d);
          d[jj] = -e;
          qm.Plus(d);
          problem.Residuals(qp, &rp, nullptr, &vp);
          problem.Residuals(qm, &rm, nullptr, &vp);
          Jn.col(jj) = (rp - rm) / (2 * e);
        }
      auto t3 = Clock::now();
      ms_analytic += Ms(t0, t1) / reps;
      ms_jtj += Ms(t1, t2) / reps;
      ms_numeric += Ms(t2, t3) / reps;
      // Agreement on rows away from distance-image kinks (the bilinear surface is only piecewise smooth).
      for (int row = 0; row < r.size(); ++row)
        if (valid[row] && vp[row] && J.row(row).norm() > 1e-3)
          row_rel.push_back((J.row(row) - Jn.row(row)).norm() / J.row(row).norm());
      ++samples;
    }
    std::printf("jacobian: analytic dD/dPhi %.3f ms, numeric central differences %.3f ms (ratio analytic/numeric %.4f), "
                "solver's screw-space J^T J %.3f ms (ratio %.4f), over %d poses, %ld points\n",
                ms_analytic / samples, ms_numeric / samples, ms_analytic / ms_numeric, ms_jtj / samples,
                ms_jtj / ms_numeric, samples, static_cast<long>(r.size()));
    std::sort(row_rel.begin(), row_rel.end());
    if (!row_rel.empty())
      std::printf("jacobian rows, |analytic - numeric| / |analytic|: median %.1e, 99th percentile %.1e, max %.1e over %zu "
                  "rows (the largest are rows whose point crosses a distance-image cell edge within the FD step)\n",
                  row_rel[row_rel.size() / 2], row_rel[row_rel.size() * 99 / 100], row_rel.back(), row_rel.size());
  }
  return 0;
}
