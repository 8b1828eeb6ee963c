// Tests of ReadPoseFromTable / SplitPoseSpec: both table layouts conetrack writes (a track report's poses.csv and
// a daemon session's poses.tsv), columns matched by name, and errors that name the file and line.
#include "tracker/pose_table.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <random>

namespace conetrack::tracker {
namespace {

namespace fs = std::filesystem;

Pose RandomPose(const BodyModel& m, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-0.5, 0.5);
  Eigen::VectorXd v(m.num_params());
  for (int i = 0; i < v.size(); ++i) v[i] = u(rng);
  v[5] += 1.0;
  return Pose::FromVector(v);
}

std::string Write(const std::string& name, const std::string& text) {
  const std::string path = (fs::temp_directory_path() / name).string();
  std::ofstream(path) << text;
  return path;
}

std::string Row(const Eigen::VectorXd& v, const std::vector<int>& order, char sep) {
  std::ostringstream o;
  o.precision(17);
  for (size_t k = 0; k < order.size(); ++k) o << sep << v[order[k]];
  return o.str();
}

// poses.csv of `conetrack track`: frame, the parameters, joint centres. Here the parameter columns are in reverse
// order and an extra column sits in between: columns are matched by name.
TEST(PoseTable, ReadsTheRowOfAFrameFromACommaTable) {
  const BodyModel m = BodyModel::DefaultAdult();
  const std::vector<std::string> names = m.ParamNames();
  std::vector<int> order;
  for (int i = static_cast<int>(names.size()) - 1; i >= 0; --i) order.push_back(i);
  std::ostringstream t;
  t << "frame,extra";
  for (int i : order) t << "," << names[i];
  t << ",pelvis.x\n";
  std::vector<Pose> poses;
  for (int f = 0; f < 3; ++f) {
    poses.push_back(RandomPose(m, 10 + f));
    t << f << ",7" << Row(poses.back().ToVector(), order, ',') << ",0.5\n";
  }
  const std::string path = Write("conetrack_pose_table_test.csv", t.str());
  for (int f : {1, 2, 0}) {
    const Pose p = ReadPoseFromTable(path, f, m);
    EXPECT_LT((p.ToVector() - poses[f].ToVector()).norm(), 1e-12) << "frame " << f;
  }
  // No frame given: the first row.
  EXPECT_LT((ReadPoseFromTable(path, -1, m).ToVector() - poses[0].ToVector()).norm(), 1e-12);
}

// poses.tsv of a daemon session (daemon/pose_files.h): '#' comment, tab-separated header with more columns.
TEST(PoseTable, ReadsADaemonSessionTable) {
  const BodyModel m = BodyModel::DefaultAdult();
  const std::vector<std::string> names = m.ParamNames();
  std::vector<int> order;
  for (size_t i = 0; i < names.size(); ++i) order.push_back(static_cast<int>(i));
  std::ostringstream t;
  t << "# conetrack poses 1\nframe\ttrigger\ttrigger_time_s\tstatus\trms_px\titerations\tcameras_used";
  for (const auto& n : names) t << "\t" << n;
  t << "\n";
  const Pose a = RandomPose(m, 3), b = RandomPose(m, 4);
  t << "40\t41\t1.5\ttracking\t0.3\t4\t6" << Row(a.ToVector(), order, '\t') << "\n";
  t << "41\t42\t1.6\ttracking\t0.3\t4\t6" << Row(b.ToVector(), order, '\t') << "\n";
  const std::string path = Write("conetrack_pose_table_test.tsv", t.str());
  EXPECT_LT((ReadPoseFromTable(path, 41, m).ToVector() - b.ToVector()).norm(), 1e-12);
  EXPECT_LT((ReadPoseFromTable(path, -1, m).ToVector() - a.ToVector()).norm(), 1e-12);
}

std::string ErrorOf(const std::string& path, int frame) {
  try {
    ReadPoseFromTable(path, frame, BodyModel::DefaultAdult());
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "";
}

TEST(PoseTable, ErrorsNameTheFileAndLine) {
  const BodyModel m = BodyModel::DefaultAdult();
  const std::vector<std::string> names = m.ParamNames();
  std::string header = "frame";
  for (const auto& n : names) header += "," + n;
  std::string zeros;
  for (size_t i = 0; i < names.size(); ++i) zeros += ",0";

  EXPECT_NE(ErrorOf("/nonexistent/poses.csv", 0).find("/nonexistent/poses.csv: cannot open"), std::string::npos);
  const std::string no_knee =
      Write("conetrack_pose_table_no_col.csv", "# c\n" + header.substr(0, header.rfind(',')) + "\n0" +
                                                   zeros.substr(0, zeros.rfind(',')) + "\n");
  const std::string e1 = ErrorOf(no_knee, 0);
  EXPECT_NE(e1.find(no_knee + ":2: no column for the model's parameter(s) " + names.back()), std::string::npos) << e1;
  const std::string bad = Write("conetrack_pose_table_bad.csv", header + "\n0" + zeros + "\n1,abc" + zeros.substr(2) + "\n");
  const std::string e2 = ErrorOf(bad, 1);
  EXPECT_NE(e2.find(bad + ":3: root.rx is not a finite number"), std::string::npos) << e2;
  EXPECT_EQ(ErrorOf(bad, 0), "");  // the bad row is not read when an earlier row is asked for
  const std::string e3 = ErrorOf(bad, 7);  // only the asked-for row's values are read
  EXPECT_NE(e3.find(bad + ": no row for frame 7 (2 rows)"), std::string::npos) << e3;
  const std::string good = Write("conetrack_pose_table_good.csv", header + "\n0" + zeros + "\n");
  const std::string e4 = ErrorOf(good, 5);
  EXPECT_NE(e4.find(good + ": no row for frame 5 (1 rows)"), std::string::npos) << e4;
  const std::string empty = Write("conetrack_pose_table_empty.csv", header + "\n");
  EXPECT_NE(ErrorOf(empty, -1).find(": no pose rows after the header"), std::string::npos);
  const std::string no_frame = Write("conetrack_pose_table_no_frame.csv", header.substr(5) + "\n");
  EXPECT_NE(ErrorOf(no_frame, 0).find(":1: no \"frame\" column"), std::string::npos) << ErrorOf(no_frame, 0);
}

TEST(PoseTable, SplitsTheStartPoseArgument) {
  int frame = 0;
  EXPECT_EQ(SplitPoseSpec("run/poses.csv", &frame), "run/poses.csv");
  EXPECT_EQ(frame, -1);
  EXPECT_EQ(SplitPoseSpec("run/poses.csv:120", &frame), "run/poses.csv");
  EXPECT_EQ(frame, 120);
  EXPECT_EQ(SplitPoseSpec("odd:name/poses.csv", &frame), "odd:name/poses.csv");  // not a frame number
  EXPECT_EQ(frame, -1);
  EXPECT_EQ(SplitPoseSpec("poses.csv:", &frame), "poses.csv:");
  EXPECT_EQ(frame, -1);
  EXPECT_EQ(SplitPoseSpec("poses.csv:-3", &frame), "poses.csv:-3");
  EXPECT_EQ(frame, -1);
}

}  // namespace
}  // namespace conetrack::tracker
