// Tests of the track report: summary arithmetic (medians, p99 joint step, lost
// frames), IoU, the static-object mask, and (with the shared data) a short
// `track` session on the Utrecht sequence that writes every report file.
#include "tracker/track_report.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>

#include "calib/rig_io.h"
#include "tracker/pose_table.h"
#include "tracker/utrecht_test_data.h"
#include "tracker/silhouette.h"
#include "tracker/subject_fit.h"

namespace conetrack::tracker {
namespace {

namespace fs = std::filesystem;

FrameRecord Rec(int f, double rms, std::vector<double> iou, double step, TrackStatus st = TrackStatus::kTracking) {
  FrameRecord r;
  r.frame = f;
  r.tracked = true;
  r.status = st;
  r.rms_px = rms;
  r.iou_per_camera = iou;
  r.joint_step_mm = step;
  r.ms_silhouette = 10;
  r.ms_track = 20 + f;
  return r;
}

// The agreement image: one colour per case, the static-object colour only where neither mask is set.
TEST(TrackReport, MismatchImageColoursEachCase) {
  cv::Mat observed = cv::Mat::zeros(4, 4, CV_8UC1), predicted = observed.clone(), statics = observed.clone();
  observed.at<uint8_t>(0, 0) = 255, predicted.at<uint8_t>(0, 0) = 255;  // both
  observed.at<uint8_t>(0, 1) = 255;                                     // observed only
  predicted.at<uint8_t>(0, 2) = 255;                                    // predicted only
  statics.at<uint8_t>(0, 3) = 255;                                      // static object, neither
  statics.at<uint8_t>(0, 2) = 255;                                      // static under a prediction: prediction wins
  const cv::Mat m = DrawMismatch(observed, predicted, statics);
  ASSERT_EQ(m.type(), CV_8UC3);
  EXPECT_EQ(m.at<cv::Vec3b>(0, 0), cv::Vec3b(255, 255, 255));
  EXPECT_EQ(m.at<cv::Vec3b>(0, 1), cv::Vec3b(0, 200, 0));
  EXPECT_EQ(m.at<cv::Vec3b>(0, 2), cv::Vec3b(0, 0, 230));
  EXPECT_EQ(m.at<cv::Vec3b>(0, 3), cv::Vec3b(120, 60, 0));
  EXPECT_EQ(m.at<cv::Vec3b>(1, 1), cv::Vec3b(0, 0, 0));
  // No static mask and no prediction: only the observed colour.
  const cv::Mat n = DrawMismatch(observed, cv::Mat(), cv::Mat());
  EXPECT_EQ(n.at<cv::Vec3b>(0, 0), cv::Vec3b(0, 200, 0));
  EXPECT_EQ(n.at<cv::Vec3b>(0, 3), cv::Vec3b(0, 0, 0));
}

TEST(TrackReport, SummaryArithmetic) {
  std::vector<FrameRecord> frames;
  // 101 frames: rms = f / 10, IoU cam0 = 0.5 + f / 1000, cam1 = 0.9; joint step = f mm (frame 0's step is ignored).
  for (int f = 0; f <= 100; ++f) frames.push_back(Rec(f, f / 10.0, {0.5 + f / 1000.0, 0.9}, f));
  frames[0].initialised = true;
  frames[40].status = TrackStatus::kLost;
  frames[41].initialised = true;  // re-initialised after the first frame: lost too
  const TrackSummary s = Summarise(frames, 2);
  EXPECT_EQ(s.frames, 101);
  EXPECT_EQ(s.lost_frames, 2);
  EXPECT_EQ(s.reinitialisations, 1);
  EXPECT_NEAR(s.median_rms_px, 5.0, 1e-12);
  EXPECT_NEAR(s.max_rms_px, 10.0, 1e-12);
  ASSERT_EQ(s.median_iou_per_camera.size(), 2u);
  EXPECT_NEAR(s.median_iou_per_camera[0], 0.55, 1e-12);
  EXPECT_NEAR(s.median_iou_per_camera[1], 0.9, 1e-12);
  // Steps 1..100 (frame 0 excluded): p99 by linear interpolation at position 0.99 * 99 = 98.01 -> 99.01.
  EXPECT_NEAR(s.p99_joint_step_mm, 99.01, 1e-9);
  EXPECT_NEAR(s.max_joint_step_mm, 100, 1e-12);
  EXPECT_NEAR(s.ms_per_frame, 10 + 20 + 50, 1e-12);  // median of 30 + f
}

TEST(TrackReport, MaskIoU) {
  cv::Mat a = cv::Mat::zeros(20, 20, CV_8UC1), b = a.clone();
  a(cv::Rect(0, 0, 10, 10)).setTo(255);  // 100 px
  b(cv::Rect(5, 0, 10, 10)).setTo(255);  // 100 px, overlap 50
  EXPECT_NEAR(MaskIoU(a, b), 50.0 / 150.0, 1e-12);
  EXPECT_NEAR(MaskIoU(a, a), 1.0, 1e-12);
}

TEST(TrackReport, StaticObjectMaskSeparatesTheChair) {
  // Observed: body (explained by the prediction) + a chair leg (never explained) + a flicker (once).
  StaticObjectOptions so;
  so.explain_margin_px = 1;
  so.min_area_px = 4;
  StaticObjectMask statics(1, so);
  cv::Mat body = cv::Mat::zeros(40, 40, CV_8UC1);
  body(cv::Rect(5, 5, 10, 20)).setTo(255);
  for (int f = 0; f < 10; ++f) {
    cv::Mat obs = body.clone();
    obs(cv::Rect(25, 10, 3, 20)).setTo(255);     // chair leg
    if (f == 3) obs(cv::Rect(30, 35, 4, 4)).setTo(255);  // flicker
    statics.Accumulate({obs}, {body});
  }
  statics.Finish();
  ASSERT_TRUE(statics.ready());
  EXPECT_EQ(statics.area_px(0), 60);
  EXPECT_EQ(statics.mask(0).at<uint8_t>(15, 26), 255);
  EXPECT_EQ(statics.mask(0).at<uint8_t>(10, 10), 0);
  // Apply: inside the chair the observation is replaced by the prediction.
  cv::Mat obs = body.clone();
  obs(cv::Rect(25, 10, 3, 20)).setTo(255);
  cv::Mat pred = cv::Mat::zeros(40, 40, CV_8UC1);
  pred(cv::Rect(24, 12, 4, 2)).setTo(255);  // a limb predicted in front of the chair
  std::vector<cv::Mat> out;
  statics.Apply({obs}, {pred}, &out);
  EXPECT_EQ(out[0].at<uint8_t>(20, 26), 0);     // chair removed
  EXPECT_EQ(out[0].at<uint8_t>(12, 26), 255);   // predicted limb kept inside the chair
  EXPECT_EQ(out[0].at<uint8_t>(10, 10), 255);   // body untouched
  statics.RemoveFrom({obs}, &out);
  EXPECT_EQ(cv::countNonZero(out[0]), cv::countNonZero(body));
}

TEST(TrackReport, SubjectPartGroupsPairSides) {
  const BodyModel m = BodyModel::DefaultAdult();
  const auto groups = SubjectPartGroups(m);
  int total = 0;
  for (const auto& g : groups) {
    total += static_cast<int>(g.parts.size());
    if (g.name == "thigh") {
      EXPECT_EQ(g.parts.size(), 2u);
    }
    if (g.name == "torso") {
      EXPECT_EQ(g.parts.size(), 3u);
    }
  }
  EXPECT_EQ(total, m.num_parts());
}

TEST(TrackReport, SubjectPartGroupsSplitTorso) {
  const BodyModel m = BodyModel::DefaultAdult();
  int torso_groups = 0, total = 0;
  for (const auto& g : SubjectPartGroups(m, true)) {
    total += static_cast<int>(g.parts.size());
    EXPECT_NE(g.name, "torso");
    if (g.name == "pelvis" || g.name == "abdomen" || g.name == "thorax") {
      ++torso_groups;
      EXPECT_EQ(g.parts.size(), 1u);
    }
  }
  EXPECT_EQ(torso_groups, 3);
  EXPECT_EQ(total, m.num_parts());
}

TEST(TrackReport, SubjectPartGroupsPerSide) {
  const BodyModel m = BodyModel::DefaultAdult();
  int total = 0, sided = 0;
  for (const auto& g : SubjectPartGroups(m, false, true)) {
    total += static_cast<int>(g.parts.size());
    EXPECT_NE(g.name, "thigh");
    if (g.name == "l_thigh" || g.name == "r_thigh") {
      ASSERT_EQ(g.parts.size(), 1u);
      EXPECT_EQ(m.parts()[g.parts[0]].name, g.name);
    }
    if (g.name.rfind("l_", 0) == 0 || g.name.rfind("r_", 0) == 0) ++sided;
  }
  EXPECT_EQ(sided, 14);  // clavicle, upper arm, forearm, hand, thigh, shin, foot on each side
  EXPECT_EQ(total, m.num_parts());
}

TEST(TrackReport, DetectsUtrechtUpAxis) {
  const char* data = std::getenv("CONETRACK_DATA");
  const std::string dir = data ? std::string(data) + "/utrecht" : "";
  if (dir.empty() || !fs::exists(dir + "/cam1/config.xml")) GTEST_SKIP() << "no Utrecht data at " << dir;
  std::vector<std::string> calibs;
  for (int c = 1; c <= 4; ++c) calibs.push_back(dir + "/cam" + std::to_string(c) + "/config.xml");
  EXPECT_EQ(DetectWorldUp(calib::LoadRig(calibs)), "-z");  // README: world "up" is -Z
}

// The Utrecht session tests: why they skip without the data, and a session's inputs (the four videos,
// calibrations and backgrounds).
std::string NoUtrechtMessage() {
  return std::string("no utrecht/ folder with cam1/video.avi under CONETRACK_DATA ('") +
         (std::getenv("CONETRACK_DATA") ? std::getenv("CONETRACK_DATA") : "") + "'): skipping the real-footage session";
}
TrackSessionOptions UtrechtInputs(const std::string& dir) {
  TrackSessionOptions o;
  testing::AddUtrechtInputs(dir, &o);
  return o;
}

// A few seconds of the code path: the first `frames` frames, 20 background frames, 2 bootstrap frames, 4 headings
// per posture template at one girth.
TrackSessionOptions ShortUtrechtSession(const std::string& dir, int frames, double girth) {
  TrackSessionOptions o = UtrechtInputs(dir);
  o.max_frames = frames;
  o.max_background_frames = 20;
  o.bootstrap_frames = 2;
  o.posture.headings = 4;
  o.posture.girths = {girth};
  return o;
}

// The `track` code path on the first 10 frames of the Utrecht sequence: the report files and keys exist.
TEST(TrackReport, UtrechtShortSession) {
  const std::string dir = testing::UtrechtDir();
  if (dir.empty()) GTEST_SKIP() << NoUtrechtMessage();
  TrackSessionOptions o = UtrechtInputs(dir);
  o.max_frames = 10;
  o.max_background_frames = 40;
  o.bootstrap_frames = 3;
  o.estimate_parts = false;  // keep the test short: overall scale only
  o.subject_fit.scale_steps = 5;
  o.report_dir = (fs::temp_directory_path() / "conetrack_utrecht_test").string();
  fs::remove_all(o.report_dir);
  o.contact_sheet_every = 5;
  o.bootstrap_losses = {RobustLoss::kHuber, RobustLoss::kCauchy};  // the selection of `conetrack track`
  const TrackSessionResult r = RunTrackSession(o);
  ASSERT_EQ(r.frames.size(), 10u);
  // Both bootstraps ran and one was chosen; its notes say which.
  EXPECT_NE(r.summary.notes.find("bootstrap with the huber loss: "), std::string::npos) << r.summary.notes;
  EXPECT_NE(r.summary.notes.find("bootstrap with the cauchy loss: "), std::string::npos) << r.summary.notes;
  EXPECT_NE(r.summary.notes.find("loss's bootstrap."), std::string::npos) << r.summary.notes;
  for (const char* f : {"summary.json", "frames.csv", "poses.csv", "contact_sheet.png", "mismatch_sheet.png",
                        "overlays.avi", "body_views.png", "silhouette_cam1_f0.png", "prediction_cam1_f0.png",
                        "subject.body"})
    EXPECT_TRUE(fs::exists(o.report_dir + "/" + f)) << f;
  std::ifstream in(o.report_dir + "/summary.json");
  const nlohmann::json j = nlohmann::json::parse(in);
  for (const char* k : {"frames", "lost_frames", "median_rms_px", "max_rms_px", "median_iou", "p99_joint_step_mm",
                        "ms_per_frame", "subject_scale", "init_method", "tracking_loss", "subject_model", "build"})
    EXPECT_TRUE(j.contains(k)) << k;
  EXPECT_EQ(j["frames"], 10);
  // The chosen bootstrap's loss also tracks the frames.
  const std::string loss = j["tracking_loss"];
  EXPECT_NE(r.summary.notes.find("chosen: the " + loss + " loss's bootstrap."), std::string::npos)
      << loss << " / " << r.summary.notes;
  for (const char* cam : {"cam1", "cam2", "cam3", "cam4", "overall"}) EXPECT_TRUE(j["median_iou"].contains(cam)) << cam;
  // Loose sanity bounds (the acceptance figures are measured by the full run, see tracker/README.md).
  EXPECT_GT(r.summary.median_iou, 0.3);
  EXPECT_LT(r.summary.median_rms_px, 8.0);
  std::ifstream csv(o.report_dir + "/frames.csv");
  int lines = 0;
  for (std::string line; std::getline(csv, line);) ++lines;
  EXPECT_EQ(lines, 11);
}

// Re-tracking a take from an earlier report (`conetrack track --model DIR/subject.body --start-pose
// DIR/poses.csv:0 --no-subject-fit --no-hull-shape`): the report's subject.body reads back as the model the first
// run tracked with, the bootstrap starts at the given pose (no initialisation), and frame 0 is fitted where the
// first run fitted it.
TEST(TrackReport, UtrechtStartsFromAnEarlierReportsPoseAndModel) {
  const std::string dir = testing::UtrechtDir();
  if (dir.empty()) GTEST_SKIP() << NoUtrechtMessage();
  TrackSessionOptions o = ShortUtrechtSession(dir, 3, 1.75);
  o.estimate_parts = false;
  o.subject_fit.scale_steps = 3;
  o.write_video = false;
  o.report_dir = (fs::temp_directory_path() / "conetrack_utrecht_start_test").string();
  fs::remove_all(o.report_dir);
  const TrackSessionResult first = RunTrackSession(o);
  ASSERT_EQ(first.frames.size(), 3u);

  TrackSessionOptions again = o;
  again.model = BodyModel::Load(o.report_dir + "/subject.body");
  EXPECT_EQ(again.model.ToText(), first.model.ToText());
  again.start_pose = ReadPoseFromTable(o.report_dir + "/poses.csv", 0, again.model);
  again.start_pose_source = "poses.csv:0";
  again.estimate_subject = false;
  again.report_dir.clear();
  const TrackSessionResult second = RunTrackSession(again);
  ASSERT_EQ(second.frames.size(), 3u);
  EXPECT_EQ(second.summary.init_method, "given start pose (poses.csv:0)");
  EXPECT_NE(second.summary.notes.find("start pose given: poses.csv:0"), std::string::npos) << second.summary.notes;
  EXPECT_EQ(second.summary.notes.find("posture template"), std::string::npos) << second.summary.notes;
  EXPECT_EQ(second.model.ToText(), first.model.ToText());
  // The static objects are estimated again from the given pose and frame 0 is fitted again, so the weakly held
  // arms and head may settle elsewhere (measured with these 2 bootstrap frames: head joint 78 mm, arms 19-44 mm);
  // the trunk and legs stay (2-12 mm).
  std::string moved;
  for (size_t j = 0; j < first.frames[0].joints_in_world.size(); ++j) {
    const double d = 1000 * (first.frames[0].joints_in_world[j] - second.frames[0].joints_in_world[j]).norm();
    const std::string& part = first.model.parts()[j].name;
    moved += part + " " + std::to_string(static_cast<int>(std::lround(d))) + " mm, ";
    if (part == "pelvis" || part == "abdomen" || part == "thorax" || part.find("thigh") != std::string::npos ||
        part.find("shin") != std::string::npos) {
      EXPECT_LT(d, 20.0) << part;
    }
  }
  EXPECT_LT(second.frames[0].rms_px, first.frames[0].rms_px + 0.3);
  std::printf("start pose: frame 0 RMS %.3f px (first run %.3f); joint centres moved: %s\n", second.frames[0].rms_px,
              first.frames[0].rms_px, moved.c_str());
}

// The cameras' silhouettes run on OpenCV's thread pool (one camera per task): the masks and the session do not
// depend on the thread count.
TEST(TrackReport, UtrechtSilhouettesAreTheSameOnOneThreadAndOnAll) {
  const std::string dir = testing::UtrechtDir();
  if (dir.empty()) GTEST_SKIP() << NoUtrechtMessage();
  TrackSessionOptions o = ShortUtrechtSession(dir, 4, 2.0);
  o.estimate_subject = false;
  const int threads = cv::getNumThreads();
  cv::setNumThreads(1);
  const TrackSessionResult one = RunTrackSession(o);
  cv::setNumThreads(threads);
  const TrackSessionResult all = RunTrackSession(o);
  ASSERT_EQ(one.frames.size(), 4u);
  ASSERT_EQ(all.frames.size(), 4u);
  for (size_t f = 0; f < one.frames.size(); ++f) {
    EXPECT_EQ(one.frames[f].mask_area_px, all.frames[f].mask_area_px) << "frame " << f;
    EXPECT_EQ(one.frames[f].iou_per_camera, all.frames[f].iou_per_camera) << "frame " << f;
    EXPECT_TRUE(one.frames[f].pose.ToVector() == all.frames[f].pose.ToVector()) << "frame " << f;
  }
}

// `conetrack track --track-robust LOSS` (TrackSessionOptions::tracking_robust_loss): the per-frame tracking uses
// that loss whatever the bootstrap's (here Huber), and the summary says so.
TEST(TrackReport, UtrechtTrackingRobustLossOverridesTheBootstrapLoss) {
  const std::string dir = testing::UtrechtDir();
  if (dir.empty()) GTEST_SKIP() << NoUtrechtMessage();
  TrackSessionOptions o = UtrechtInputs(dir);
  o.max_frames = 3;
  o.max_background_frames = 20;
  o.bootstrap_frames = 2;
  o.estimate_subject = false;  // short: the loss's plumbing only
  o.tracker.robust_loss = RobustLoss::kHuber;
  for (const std::optional<RobustLoss> track : {std::optional<RobustLoss>(), std::optional(RobustLoss::kCauchy)}) {
    o.tracking_robust_loss = track;
    const TrackSessionResult r = RunTrackSession(o);
    ASSERT_EQ(r.frames.size(), 3u);
    EXPECT_EQ(r.summary.tracking_loss, track ? "cauchy" : "huber");
  }
}

// The bootstrap variants (TrackSessionOptions::bootstrap_losses x bootstrap_frame_variants) run on parallel
// threads: every variant is in the notes with its end score, one is chosen, and the session is the same for
// one thread and for two (the variants are independent).
TEST(TrackReport, UtrechtBootstrapVariantsAreTheSameOnOneThreadAndOnTwo) {
  const std::string dir = testing::UtrechtDir();
  if (dir.empty()) GTEST_SKIP() << NoUtrechtMessage();
  TrackSessionOptions o = UtrechtInputs(dir);
  o.max_frames = 3;
  o.max_background_frames = 20;
  o.estimate_subject = false;  // short: the variants' plumbing only
  o.posture.headings = 4;
  o.posture.girths = {2.0};
  o.bootstrap_losses = {RobustLoss::kHuber, RobustLoss::kCauchy};
  o.bootstrap_frame_variants = {2, 1};
  std::vector<TrackSessionResult> results;
  for (int threads : {1, 2}) {
    o.bootstrap_threads = threads;
    results.push_back(RunTrackSession(o));
    const TrackSessionResult& r = results.back();
    ASSERT_EQ(r.frames.size(), 3u);
    for (const char* v : {"huber loss, 2 frames: ", "cauchy loss, 2 frames: ", "huber loss, 1 frames: ",
                          "cauchy loss, 1 frames: "})
      EXPECT_NE(r.summary.notes.find(std::string("bootstrap with the ") + v), std::string::npos) << v << r.summary.notes;
    EXPECT_NE(r.summary.notes.find("chosen: the bootstrap with the " + r.summary.tracking_loss + " loss, "),
              std::string::npos)
        << r.summary.notes;
  }
  EXPECT_EQ(results[0].summary.init_method, results[1].summary.init_method);
  EXPECT_EQ(results[0].summary.subject_scale, results[1].summary.subject_scale);
  EXPECT_EQ(results[0].summary.tracking_loss, results[1].summary.tracking_loss);
  for (size_t f = 0; f < results[0].frames.size(); ++f) {
    EXPECT_EQ(results[0].frames[f].rms_px, results[1].frames[f].rms_px) << "frame " << f;
    EXPECT_TRUE(results[0].frames[f].pose.ToVector() == results[1].frames[f].pose.ToVector()) << "frame " << f;
  }
}

}  // namespace
}  // namespace conetrack::tracker
