#include "daemon/pose_files.h"

#include <Eigen/Geometry>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <functional>

namespace conetrack::daemon {
namespace {

// World (Z up, metres) -> BVH (Y up, centimetres): (x, y, z) -> (x, z, -y).
Eigen::Matrix3d BvhFromWorld() {
  Eigen::Matrix3d C;
  C << 1, 0, 0, 0, 0, 1, 0, -1, 0;
  return C;
}
constexpr double kCm = 100.0;
constexpr double kDeg = 180.0 / M_PI;

}  // namespace

Eigen::Vector3d EulerZXY(const Eigen::Matrix3d& R) {
  const double x = std::asin(std::clamp(R(2, 1), -1.0, 1.0));
  double z, y;
  if (std::abs(R(2, 1)) < 0.9999999) {
    z = std::atan2(-R(0, 1), R(1, 1));
    y = std::atan2(-R(2, 0), R(2, 2));
  } else {  // gimbal lock: put everything in z
    z = std::atan2(R(1, 0), R(0, 0));
    y = 0;
  }
  return {z, x, y};
}

std::vector<double> BvhRow(const SkeletonInfo& skel, const PoseSample& pose) {
  const Eigen::Matrix3d C = BvhFromWorld();
  std::vector<double> row;
  const std::size_t n = skel.part_names.size();
  if (pose.parts.size() != n) return row;
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Matrix3d world_from_part = pose.parts[i].rotation.normalized().toRotationMatrix();
    Eigen::Matrix3d local;
    if (skel.parents[i] < 0) {
      const Eigen::Vector3d t = C * pose.parts[i].translation_m * kCm;
      row.insert(row.end(), {t.x(), t.y(), t.z()});
      local = world_from_part;
    } else {
      local = pose.parts[skel.parents[i]].rotation.normalized().toRotationMatrix().transpose() * world_from_part;
    }
    const Eigen::Vector3d e = EulerZXY(C * local * C.transpose()) * kDeg;
    row.insert(row.end(), {e[0], e[1], e[2]});
  }
  return row;
}

bool WriteBvh(const std::string& path, const SkeletonInfo& skel, double fps,
              const std::vector<std::vector<double>>& rows, std::string* error) {
  std::FILE* f = std::fopen(path.c_str(), "w");
  if (!f) {
    *error = "cannot write " + path + ": " + std::strerror(errno);
    return false;
  }
  const Eigen::Matrix3d C = BvhFromWorld();
  const int n = static_cast<int>(skel.part_names.size());
  std::vector<std::vector<int>> children(n);
  int root = 0;
  for (int i = 0; i < n; ++i) {
    if (skel.parents[i] < 0) root = i;
    else children[skel.parents[i]].push_back(i);
  }
  std::fprintf(f, "HIERARCHY\n");
  std::function<void(int, int)> emit = [&](int part, int depth) {
    const std::string ind(2 * depth, ' ');
    const Eigen::Vector3d off = skel.parents[part] < 0 ? Eigen::Vector3d::Zero()
                                                        : Eigen::Vector3d(C * skel.joint_in_parent_m[part] * kCm);
    std::fprintf(f, "%s%s %s\n%s{\n", ind.c_str(), skel.parents[part] < 0 ? "ROOT" : "JOINT",
                 skel.part_names[part].c_str(), ind.c_str());
    std::fprintf(f, "%s  OFFSET %.4f %.4f %.4f\n", ind.c_str(), off.x(), off.y(), off.z());
    if (skel.parents[part] < 0)
      std::fprintf(f, "%s  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n", ind.c_str());
    else
      std::fprintf(f, "%s  CHANNELS 3 Zrotation Xrotation Yrotation\n", ind.c_str());
    for (int c : children[part]) emit(c, depth + 1);
    if (children[part].empty()) {
      const Eigen::Vector3d end = C * skel.end_in_part_m[part] * kCm;
      std::fprintf(f, "%s  End Site\n%s  {\n%s    OFFSET %.4f %.4f %.4f\n%s  }\n", ind.c_str(), ind.c_str(),
                   ind.c_str(), end.x(), end.y(), end.z(), ind.c_str());
    }
    std::fprintf(f, "%s}\n", ind.c_str());
  };
  emit(root, 0);
  std::fprintf(f, "MOTION\nFrames: %zu\nFrame Time: %.8f\n", rows.size(), 1.0 / fps);
  for (const auto& r : rows) {
    for (std::size_t i = 0; i < r.size(); ++i) std::fprintf(f, i ? " %.5f" : "%.5f", r[i]);
    std::fputc('\n', f);
  }
  const bool ok = std::fflush(f) == 0;
  std::fclose(f);
  if (!ok) *error = "write error on " + path;
  return ok;
}

PoseFileWriter::~PoseFileWriter() { Close(); }

bool PoseFileWriter::Open(const std::string& dir, const SkeletonInfo& skeleton, double fps, bool tsv, bool bvh,
                          std::string* error) {
  skel_ = skeleton;
  dir_ = dir;
  fps_ = fps;
  bvh_ = bvh && !skeleton.part_names.empty();
  frames_ = 0;
  bvh_rows_.clear();
  if (tsv) {
    const std::string path = dir + "/poses.tsv";
    tsv_ = std::fopen(path.c_str(), "w");
    if (!tsv_) {
      *error = "cannot write " + path + ": " + std::strerror(errno);
      return false;
    }
    std::fprintf(tsv_, "# conetrack poses 1: one line per tracked frame set; metres, radians, seconds\n");
    std::fprintf(tsv_, "frame\ttrigger\ttrigger_time_s\tstatus\trms_px\titerations\tcameras_used");
    for (const auto& p : skel_.param_names) std::fprintf(tsv_, "\t%s", p.c_str());
    for (const auto& j : skel_.part_names) std::fprintf(tsv_, "\t%s.x\t%s.y\t%s.z", j.c_str(), j.c_str(), j.c_str());
    std::fputc('\n', tsv_);
    std::fflush(tsv_);
  }
  return true;
}

void PoseFileWriter::Add(const PoseSample& p) {
  ++frames_;
  if (tsv_) {
    std::fprintf(tsv_, "%llu\t%lld\t%.6f\t%s\t%.4f\t%d\t%d", static_cast<unsigned long long>(p.frame),
                 static_cast<long long>(p.trigger), p.trigger_time_ns * 1e-9, TrackStatusName(p.status), p.rms_px,
                 p.iterations, p.cameras_used);
    for (std::size_t i = 0; i < skel_.param_names.size(); ++i)
      std::fprintf(tsv_, "\t%.9g", i < p.params.size() ? p.params[i] : NAN);
    for (std::size_t i = 0; i < skel_.part_names.size(); ++i) {
      const Eigen::Vector3d j = i < p.joints_m.size() ? p.joints_m[i] : Eigen::Vector3d::Constant(NAN);
      std::fprintf(tsv_, "\t%.6f\t%.6f\t%.6f", j.x(), j.y(), j.z());
    }
    std::fputc('\n', tsv_);
    std::fflush(tsv_);
  }
  if (bvh_) {
    std::vector<double> row = BvhRow(skel_, p);
    if (!row.empty()) bvh_rows_.push_back(std::move(row));
  }
}

std::vector<std::string> PoseFileWriter::Close() {
  std::vector<std::string> written;
  if (tsv_) {
    std::fclose(tsv_);
    tsv_ = nullptr;
    written.push_back(dir_ + "/poses.tsv");
  }
  if (bvh_) {
    std::string err;
    if (WriteBvh(dir_ + "/poses.bvh", skel_, fps_, bvh_rows_, &err)) written.push_back(dir_ + "/poses.bvh");
    bvh_ = false;
    bvh_rows_.clear();
  }
  return written;
}

}  // namespace conetrack::daemon
