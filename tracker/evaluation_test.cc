#include "tracker/evaluation.h"
#include "tracker/build_info.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "tracker/plot.h"
#include "tracker/retarget.h"

namespace conetrack::tracker {
namespace {

constexpr double kDeg = M_PI / 180.0;

TEST(EvaluationTest, KnownJointAnglePerturbationGivesItsMeanAbsoluteError) {
  const BodyModel m = BodyModel::DefaultAdult();
  const Pose truth = Pose::Zero(m);
  PoseError e = ComparePoses(m, truth, m, truth);
  EXPECT_EQ(e.mean_angle_error_deg, 0);
  EXPECT_EQ(e.mpjpe_mm, 0);
  ASSERT_EQ(m.num_joint_dofs(), 48);
  // +-3 degrees on every joint DOF: a mean absolute error of exactly 3.
  Pose est = truth;
  for (int d = 0; d < 48; ++d) est.joint_angles_rad[d] = (d % 2 ? 3 : -3) * kDeg;
  e = ComparePoses(m, est, m, truth);
  EXPECT_NEAR(e.mean_angle_error_deg, 3.0, 1e-12);
  EXPECT_NEAR(e.max_angle_error_deg, 3.0, 1e-12);
  EXPECT_EQ(e.root_position_error_mm, 0);
  EXPECT_GT(e.mpjpe_mm, 0);
  // One DOF off by 12 degrees: 12 / 48 = 0.25 degrees on average.
  est = truth;
  est.joint_angles_rad[m.DofIndex("l_forearm.flex")] = 12 * kDeg;
  e = ComparePoses(m, est, m, truth);
  EXPECT_NEAR(e.mean_angle_error_deg, 0.25, 1e-12);
  int twists = 0;
  for (const auto& d : m.dofs()) twists += d.name.find(".twist") != std::string::npos;
  EXPECT_NEAR(e.mean_angle_error_no_twist_deg, 12.0 / (48 - twists), 1e-12);
  // A bend of the elbow about x turns the axes of the forearm and the hand
  // (zero pose: part frames = world axes) by the angle between v and Rx(12) v.
  double expected_dir = 0;
  const Eigen::Matrix3d Rx = Eigen::AngleAxisd(12 * kDeg, Eigen::Vector3d::UnitX()).toRotationMatrix();
  for (const char* part : {"l_forearm", "l_hand"}) {
    const Cone& c = m.parts()[m.PartIndex(part)].cone;
    const Eigen::Vector3d v = (c.part_from_cone * Eigen::Vector3d(0, 0, c.z2)).normalized();
    expected_dir += std::acos(std::clamp(v.dot(Rx * v), -1.0, 1.0)) / kDeg / 19;
  }
  EXPECT_NEAR(e.mean_bone_direction_error_deg, expected_dir, 1e-5);  // acos near 1: ~1e-7 deg of rounding
  EXPECT_GT(expected_dir, 2 * 11.0 / 19);
  // A twist leaves the no-twist mean at zero.
  est = truth;
  est.joint_angles_rad[m.DofIndex("l_forearm.twist")] = 12 * kDeg;
  EXPECT_EQ(ComparePoses(m, est, m, truth).mean_angle_error_no_twist_deg, 0);
  // Angles are compared modulo 360 degrees: +179 against -179 is 2 degrees off.
  Pose a = truth, b = truth;
  a.joint_angles_rad[0] = 179 * kDeg;
  b.joint_angles_rad[0] = -179 * kDeg;
  EXPECT_NEAR(ComparePoses(m, a, m, b).mean_angle_error_deg, 2.0 / 48, 1e-9);
  EXPECT_NEAR(WrapAngle(3 * M_PI), M_PI, 1e-12);
  EXPECT_NEAR(WrapAngle(-M_PI), M_PI, 1e-12);
  EXPECT_NEAR(WrapAngle(-0.5), -0.5, 1e-15);
}

TEST(EvaluationTest, KnownRootMotionGivesTheExpectedJointCentreError) {
  const BodyModel m = BodyModel::DefaultAdult();
  const Pose truth = Pose::Zero(m);
  // A translation of (30, -40, 0) mm moves every joint centre by 50 mm.
  Pose est = truth;
  est.root_translation_m += Eigen::Vector3d(0.030, -0.040, 0);
  PoseError e = ComparePoses(m, est, m, truth);
  EXPECT_NEAR(e.mpjpe_mm, 50.0, 1e-9);
  EXPECT_NEAR(e.max_joint_error_mm, 50.0, 1e-9);
  EXPECT_NEAR(e.root_position_error_mm, 50.0, 1e-9);
  EXPECT_EQ(e.mean_angle_error_deg, 0);
  // A 10-degree turn about the vertical through the root joint moves joint p by
  // 2 sin(5 deg) times its horizontal distance from the root (zero-pose positions
  // from the model file, independent of the forward kinematics).
  est = truth;
  est.root_rotation = Eigen::AngleAxisd(10 * kDeg, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  double expected = 0, expected_max = 0;
  const Eigen::Vector3d root = m.parts()[0].joint_in_world_zero;
  for (const auto& p : m.parts()) {
    const double d = 1000 * 2 * std::sin(5 * kDeg) * (p.joint_in_world_zero - root).head<2>().norm();
    expected += d / m.num_parts();
    expected_max = std::max(expected_max, d);
  }
  e = ComparePoses(m, est, m, truth);
  EXPECT_NEAR(e.mpjpe_mm, expected, 1e-9);
  EXPECT_NEAR(e.max_joint_error_mm, expected_max, 1e-9);
  EXPECT_NEAR(e.root_rotation_error_deg, 10.0, 1e-9);
  EXPECT_EQ(e.root_position_error_mm, 0);
  // Different models (shape mismatch) are fine; different DOF counts are not.
  const BodyModel scaled = m.Scaled(1.9);
  EXPECT_GT(ComparePoses(scaled, Pose::Zero(scaled), m, truth).mpjpe_mm, 10.0);
  Pose bad = truth;
  bad.joint_angles_rad.resize(10);
  EXPECT_THROW(ComparePoses(m, bad, m, truth), std::invalid_argument);
}

TEST(EvaluationTest, SummaryStatistics) {
  std::vector<EvalFrame> fr(5);
  const double mpjpe[] = {40, 10, 20, 150, 30};
  const double angle[] = {4, 1, 2, 9, 3};
  const int iters[] = {50, 3, 5, 4, 9};
  const double ms[] = {500, 8, 10, 12, 30};
  for (int i = 0; i < 5; ++i) {
    fr[i].frame = i;
    fr[i].after.mpjpe_mm = mpjpe[i];
    fr[i].after.max_joint_error_mm = mpjpe[i] + 60;
    fr[i].after.mean_angle_error_deg = angle[i];
    fr[i].after.max_angle_error_deg = 2 * angle[i];
    fr[i].before.mean_angle_error_deg = angle[i] + 1;
    fr[i].before.mpjpe_mm = mpjpe[i] + 5;
    fr[i].iterations = iters[i];
    fr[i].ms_track = ms[i];
    fr[i].rms_px = 0.5 * i;
    fr[i].status = TrackStatus::kTracking;
  }
  fr[0].initialised = true;  // the initialisation frame: its iterations and time are reported apart
  fr[3].status = TrackStatus::kLost;
  const EvalSummary s = SummariseEval(fr, 100);
  EXPECT_EQ(s.frames, 5);
  EXPECT_EQ(s.tracked_frames, 4);
  EXPECT_EQ(s.initialisations, 1);
  EXPECT_DOUBLE_EQ(s.mean_angle_error_deg, 19.0 / 5);
  EXPECT_DOUBLE_EQ(s.median_angle_error_deg, 3);
  EXPECT_DOUBLE_EQ(s.max_angle_error_deg, 18);
  EXPECT_DOUBLE_EQ(s.mpjpe_mm, 250.0 / 5);
  EXPECT_DOUBLE_EQ(s.median_mpjpe_mm, 30);
  EXPECT_DOUBLE_EQ(s.rms_px, 1.0);
  EXPECT_DOUBLE_EQ(s.median_iterations, 4.5);  // of 3, 5, 4, 9
  EXPECT_DOUBLE_EQ(s.mean_iterations, 21.0 / 4);
  EXPECT_EQ(s.lost_frames, 1);                        // 150 mm > 100 mm
  EXPECT_EQ(s.frames_any_joint_over_threshold, 1);    // max joints 100 (not over), 70, 80, 210, 90
  EXPECT_EQ(s.tracker_lost_frames, 1);
  EXPECT_DOUBLE_EQ(s.tracker_ms_per_frame, 60.0 / 4);
  EXPECT_DOUBLE_EQ(s.init_ms, 500);
  EXPECT_DOUBLE_EQ(s.mean_angle_error_before_deg, (2 + 3 + 10 + 4) / 4.0);
}

TEST(EvaluationTest, OptionsAreCheckedWithClearMessages) {
  EvalOptions o;
  std::string err;
  EXPECT_TRUE(o.IsValid(&err)) << err;
  o.frames = -3;
  EXPECT_FALSE(o.IsValid(&err));
  EXPECT_NE(err.find("--frames"), std::string::npos) << err;
  o = EvalOptions();
  o.fps = 0;
  EXPECT_FALSE(o.IsValid(&err));
  EXPECT_NE(err.find("--fps"), std::string::npos) << err;
  o = EvalOptions();
  o.cameras = 0;
  EXPECT_FALSE(o.IsValid(&err));
  EXPECT_NE(err.find("--cameras"), std::string::npos) << err;
  o = EvalOptions();
  o.scene.shape_mismatch = 0.7;
  EXPECT_FALSE(o.IsValid(&err));
  EXPECT_NE(err.find("shape_mismatch"), std::string::npos) << err;
  o = EvalOptions();
  o.subject_fit.per_side = true;  // without --subject-fit
  EXPECT_FALSE(o.IsValid(&err));
  EXPECT_NE(err.find("--subject-per-side"), std::string::npos) << err;
  o.subject_fit_frames = 8;
  EXPECT_TRUE(o.IsValid(&err)) << err;
  o = EvalOptions();
  o.motion = "/nonexistent/clip.bvh";
  try {
    RunEvaluation(o);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/clip.bvh"), std::string::npos) << e.what();
  }
}

// --model FILE: the file's model renders and tracks; a missing or malformed file is an error naming it (and the
// line).
TEST(EvaluationTest, ModelFileIsUsedAndCheckedWithClearMessages) {
  const auto tmp = std::filesystem::temp_directory_path();
  const std::string good = (tmp / "conetrack_eval_test_model.body").string();
  const std::string bad = (tmp / "conetrack_eval_test_bad.body").string();
  std::string text = BodyModel::DefaultAdultText();
  const std::string from = "radii 0.042 0.038", to = "radii 0.047 0.031";  // l/r forearm: elliptical sections
  ASSERT_NE(text.find(from), std::string::npos);
  for (size_t at; (at = text.find(from)) != std::string::npos;) text.replace(at, from.size(), to);
  std::ofstream(good) << text;
  std::ofstream(bad) << "conetrack-body 1\nname broken\npart pelvis - joint 0 0\n";
  EvalOptions o;
  o.frames = 3;
  o.model_file = good;
  const EvalResult r = RunEvaluation(o);
  const int p = r.tracking_model.PartIndex("l_forearm");
  ASSERT_GE(p, 0);
  EXPECT_NEAR(r.tracking_model.parts()[p].cone.a, 0.047, 1e-12);
  EXPECT_NEAR(r.tracking_model.parts()[p].cone.b, 0.031, 1e-12);
  EXPECT_NEAR(r.render_model.parts()[p].cone.b, 0.031, 1e-12);
  EXPECT_EQ(r.run.frames.size(), 3u);
  o.model_file = bad;
  try {
    RunEvaluation(o);
    FAIL() << "a malformed model was accepted";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(bad + ":3"), std::string::npos) << e.what();
  }
  o.model_file = (tmp / "conetrack_no_such_model.body").string();
  try {
    RunEvaluation(o);
    FAIL() << "a missing model was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("--model"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(o.model_file), std::string::npos) << e.what();
  }
  std::filesystem::remove(good);
  std::filesystem::remove(bad);
}

// `--clamped-truth` (EvalOptions::clamped_truth) selects the retargeting of sessions 1-15: a BVH whose right hand
// turns outside the model's limits (flexion 100-170 deg, twist +-75, deviation +-55) gets fits re-solved inside the
// limits by default (retarget.h step 8) and none with the option; summary.json says which truth was used.
TEST(EvaluationTest, ClampedTruthSelectsPerAngleClamping) {
  const BodyModel m = BodyModel::DefaultAdult();
  Motion bent = BuiltinMotion(m, 30, 30);
  const int flex = m.DofIndex("r_hand.flex"), twist = m.DofIndex("r_hand.twist"), dev = m.DofIndex("r_hand.dev");
  for (int f = 0; f < bent.num_frames(); ++f) {
    const double u = f / 29.0;
    bent.poses[f].joint_angles_rad[flex] = (100 + 70 * u) * kDeg;
    bent.poses[f].joint_angles_rad[twist] = 75 * std::sin(7 * u) * kDeg;
    bent.poses[f].joint_angles_rad[dev] = 55 * std::cos(5 * u) * kDeg;
  }
  const auto tmp = std::filesystem::temp_directory_path();
  const std::string bvh = (tmp / "conetrack_eval_test_bent.bvh").string();
  std::ofstream(bvh) << MotionToBvh(m, bent);
  EvalOptions o;
  o.motion = bvh;
  o.frames = 2;
  auto resolved = [](const EvalResult& r) {
    for (const std::string& line : r.notes)
      if (line.find("re-solved inside") != std::string::npos) return line;
    return std::string();
  };
  for (const bool clamped : {false, true}) {
    SCOPED_TRACE(clamped ? "--clamped-truth" : "default");
    o.clamped_truth = clamped;
    o.report_dir = (tmp / (clamped ? "conetrack_eval_test_clamped" : "conetrack_eval_test_bounded")).string();
    std::filesystem::remove_all(o.report_dir);
    const EvalResult r = RunEvaluation(o);
    ASSERT_EQ(r.run.frames.size(), 2u);
    for (const EvalFrame& f : r.run.frames)
      for (int d = 0; d < r.tracking_model.num_joint_dofs(); ++d) {
        EXPECT_GE(f.truth.joint_angles_rad[d], r.tracking_model.dofs()[d].lower_rad - 1e-12);
        EXPECT_LE(f.truth.joint_angles_rad[d], r.tracking_model.dofs()[d].upper_rad + 1e-12);
      }
    const std::string line = resolved(r);
    if (clamped) {
      EXPECT_EQ(line, "");
    } else {
      EXPECT_NE(line, "");
      EXPECT_EQ(line.find(" 0 of them re-solved"), std::string::npos) << line;
      std::printf("%s\n", line.c_str());
    }
    std::ifstream js(o.report_dir + "/summary.json");
    ASSERT_TRUE(js);
    EXPECT_EQ(nlohmann::json::parse(js)["truth_clamped_per_angle"].get<bool>(), clamped);
    std::filesystem::remove_all(o.report_dir);
  }
  std::filesystem::remove(bvh);
}

TEST(EvaluationTest, NiceTicks) {
  EXPECT_EQ(NiceTicks(0, 10, 5), (std::vector<double>{0, 2, 4, 6, 8, 10}));
  const auto t = NiceTicks(-0.3, 0.72, 10);  // step 0.2
  ASSERT_FALSE(t.empty());
  EXPECT_NEAR(t.front(), -0.2, 1e-12);
  EXPECT_NEAR(t.back(), 0.6, 1e-12);
}

std::vector<std::vector<std::string>> ReadCsv(const std::string& path) {
  std::ifstream in(path);
  std::vector<std::vector<std::string>> rows;
  for (std::string line; std::getline(in, line);) {
    std::vector<std::string> cells;
    std::stringstream ss(line);
    for (std::string c; std::getline(ss, c, ',');) cells.push_back(c);
    rows.push_back(cells);
  }
  return rows;
}

// The end-to-end path of `conetrack eval` on a short built-in clip: the files,
// the keys, and that the summary is the arithmetic of the per-frame rows.
// EvalOptions::subject_fit_frames: the model is calibrated on the first frames (from the automatic
// initialisation), then every frame is tracked with it from the calibration's frame-0 pose; the summary says so.
TEST(EvaluationTest, SubjectFitCalibratesTheTrackingModelFirst) {
  const std::string dir = (std::filesystem::temp_directory_path() / "conetrack_eval_subject_test").string();
  std::filesystem::remove_all(dir);
  EvalOptions o;
  o.frames = 6;
  o.scene.shape_mismatch = 0.1;
  o.scene.shape_mismatch_symmetric = true;
  o.subject_fit_frames = 3;
  o.subject_fit.scale_steps = 3;
  o.subject_fit.fit_parts = false;  // short: the overall scale only
  o.report_dir = dir;
  o.overlay_frames = {0};
  const EvalResult r = RunEvaluation(o);
  ASSERT_TRUE(r.subject_fit.has_value());
  EXPECT_GT(r.subject_fit->evaluations, 1);
  EXPECT_LE(r.subject_fit->score_final, r.subject_fit->score_base + 1e-12);  // the fit keeps its best model
  EXPECT_DOUBLE_EQ(r.tracking_model.height_m(), r.subject_fit->model.height_m());
  ASSERT_EQ(r.run.frames.size(), 6u);
  EXPECT_FALSE(r.run.frames[0].initialised);  // frame 0 starts from the calibration's pose
  EXPECT_TRUE(std::isfinite(r.run.frames[0].before.mpjpe_mm));
  EXPECT_EQ(r.run.summary.initialisations, 0);
  EXPECT_LT(r.run.summary.mpjpe_mm, 60);
  std::ifstream js(dir + "/summary.json");
  ASSERT_TRUE(js);
  const nlohmann::json j = nlohmann::json::parse(js);
  ASSERT_TRUE(j.contains("subject_fit"));
  for (const char* k : {"frames", "scale", "score_base", "score_final", "models_scored", "ms", "groups"})
    EXPECT_TRUE(j["subject_fit"].contains(k)) << k;
  EXPECT_EQ(j["subject_fit"]["frames"].get<int>(), 3);
  ASSERT_TRUE(j.contains("render_part_scales"));
  EXPECT_EQ(j["render_part_scales"]["l_shin"], j["render_part_scales"]["r_shin"]);
  EXPECT_TRUE(j["shape_mismatch_symmetric"].get<bool>());
}

TEST(EvaluationTest, ShortBuiltinClipWritesAConsistentReport) {
  const std::string dir = (std::filesystem::temp_directory_path() / "conetrack_eval_test").string();
  std::filesystem::remove_all(dir);
  EvalOptions o;
  o.frames = 20;
  o.report_dir = dir;
  int progress_lines = 0;
  bool final_seen = false;
  o.progress = [&](const std::string& line, bool final) {
    ++progress_lines;
    final_seen |= final;
    EXPECT_NE(line.find("frame"), std::string::npos);
  };
  const EvalResult r = RunEvaluation(o);
  EXPECT_TRUE(final_seen);
  EXPECT_GE(progress_lines, 1);
  ASSERT_EQ(r.run.frames.size(), 20u);
  EXPECT_TRUE(r.run.frames[0].initialised);  // automatic initialisation, no pose given

  std::ifstream js(dir + "/summary.json");
  ASSERT_TRUE(js) << "no summary.json";
  const nlohmann::json j = nlohmann::json::parse(js);
  for (const char* key : {"frames", "mean_angle_error_deg", "mpjpe_mm", "rms_px", "median_iterations",
                          "mean_iterations", "lost_frames", "tracker_ms_per_frame"})
    EXPECT_TRUE(j.contains(key)) << key;
  EXPECT_EQ(j["frames"].get<int>(), 20);
  EXPECT_EQ(j["joint_dofs"].get<int>(), 48);
  EXPECT_EQ(j["cameras"].get<int>(), 6);
  EXPECT_EQ(j["image_width"].get<int>(), 800);
  EXPECT_EQ(j["rest_prior"]["weight"].get<double>(), o.tracker.rest_prior_weight);
  EXPECT_EQ(j["rest_prior"]["model_scales"].get<bool>(), o.tracker.rest_prior_model_scales);
  // What the timings were measured with: the build's CPU target, build type and compiler.
  ASSERT_TRUE(j.contains("build"));
  EXPECT_EQ(j["build"]["cpu_target"].get<std::string>(), GetBuildInfo().cpu_target);
  EXPECT_FALSE(j["build"]["cpu_target"].get<std::string>().empty());
  EXPECT_NE(j["build"]["compiler"].get<std::string>().find(' '), std::string::npos) << j["build"]["compiler"];
  const double angle = j["mean_angle_error_deg"], mpjpe = j["mpjpe_mm"], rms = j["rms_px"];
  const double med_it = j["median_iterations"], ms = j["tracker_ms_per_frame"];
  const int lost = j["lost_frames"];
  EXPECT_TRUE(std::isfinite(angle) && angle >= 0 && angle < 180) << angle;
  EXPECT_TRUE(std::isfinite(mpjpe) && mpjpe >= 0) << mpjpe;
  EXPECT_TRUE(std::isfinite(rms) && rms >= 0) << rms;
  EXPECT_GE(med_it, 0);
  EXPECT_LE(med_it, o.tracker.max_iterations);
  EXPECT_GT(ms, 0);
  EXPECT_GE(lost, 0);
  EXPECT_LE(lost, 20);

  // per_frame.csv: a header and 20 rows, and the summary is their mean.
  const auto rows = ReadCsv(dir + "/per_frame.csv");
  ASSERT_EQ(rows.size(), 21u);
  const auto& h = rows[0];
  const auto col = [&](const std::string& name) {
    const auto it = std::find(h.begin(), h.end(), name);
    EXPECT_NE(it, h.end()) << name;
    return static_cast<size_t>(it - h.begin());
  };
  const size_t ca = col("angle_err_deg"), cm = col("mpjpe_mm"), cr = col("rms_px");
  col("l_forearm.flex_true_deg");
  col("r_upperarm.abd_est_deg");
  double sa = 0, sm = 0, sr = 0;
  int over = 0;
  for (size_t i = 1; i < rows.size(); ++i) {
    ASSERT_EQ(rows[i].size(), h.size());
    sa += std::stod(rows[i][ca]);
    sm += std::stod(rows[i][cm]);
    sr += std::stod(rows[i][cr]);
    over += std::stod(rows[i][cm]) > 100;
  }
  EXPECT_NEAR(sa / 20, angle, 1e-3);
  // joint_angles.csv: every joint DOF's true and estimated angle; their mean absolute difference per frame is
  // that frame's angle_err_deg.
  const auto angles = ReadCsv(dir + "/joint_angles.csv");
  ASSERT_EQ(angles.size(), 21u);
  const int dofs = BodyModel::DefaultAdult().num_joint_dofs();
  ASSERT_EQ(angles[0].size(), 1u + 2u * dofs);
  EXPECT_EQ(angles[0][1], BodyModel::DefaultAdult().dofs()[0].name + "_true_deg");
  for (size_t i = 1; i < angles.size(); ++i) {
    ASSERT_EQ(angles[i].size(), angles[0].size());
    EXPECT_EQ(angles[i][0], rows[i][0]);  // same frame
    double sum = 0;
    for (int d = 0; d < dofs; ++d)
      sum += std::abs(std::remainder(std::stod(angles[i][2 + 2 * d]) - std::stod(angles[i][1 + 2 * d]), 360.0));
    EXPECT_NEAR(sum / dofs, std::stod(rows[i][ca]), 2e-3) << "frame " << rows[i][0];
  }
  EXPECT_NEAR(sm / 20, mpjpe, 1e-2);
  EXPECT_NEAR(sr / 20, rms, 1e-3);
  EXPECT_EQ(over, lost);

  // The per-frame errors are those of ComparePoses on the recorded poses.
  for (const auto& f : r.run.frames) {
    const PoseError e = ComparePoses(r.tracking_model, f.estimate, r.render_model, f.truth);
    EXPECT_DOUBLE_EQ(e.mean_angle_error_deg, f.after.mean_angle_error_deg);
  }

  // The overlay frames keep their own images and masks (not the buffers of a later frame).
  ASSERT_EQ(r.overlay_sources.size(), 4u);
  const SyntheticScene scene(r.tracking_model, r.rig, o.scene);
  for (const auto& src : r.overlay_sources) {
    SyntheticScene::Frame fresh;
    scene.Render(r.run.frames[src.frame].truth, src.frame, &fresh, true);
    ASSERT_EQ(src.masks.size(), 6u);
    for (int c = 0; c < 6; ++c) {
      EXPECT_EQ(cv::countNonZero(src.masks[c] != fresh.masks[c]), 0) << "frame " << src.frame << " camera " << c;
      EXPECT_EQ(cv::countNonZero(src.images[c] != fresh.images[c]), 0) << "frame " << src.frame << " camera " << c;
    }
  }

  for (const char* png : {"fig5_errors.png", "fig6_elbows.png", "fig7_shoulders.png", "fig13_sliding.png",
                          "overlay_0000.png", "overlay_0019.png"}) {
    const cv::Mat img = cv::imread(dir + "/" + png);
    EXPECT_FALSE(img.empty()) << png;
  }
  EXPECT_EQ(cv::imread(dir + "/overlay_0019.png").cols, 3 * 800);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace conetrack::tracker
