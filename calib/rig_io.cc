#include "calib/rig_io.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <nlohmann/json.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/videoio.hpp>
#include <set>
#include <sstream>

#include "calib/toml_lite.h"

namespace conetrack::calib {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

[[noreturn]] void Fail(const std::string& path, const std::string& msg) {
  throw RigFileError(path + ": " + msg);
}

std::string ReadText(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) Fail(path, "cannot open file for reading (does it exist? is it readable?)");
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::string Lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
  return s;
}

std::string FormatDouble(double v) {
  std::ostringstream ss;
  ss << std::setprecision(10) << v;
  return ss.str();
}

// Field names as a given format spells them, for error messages.
struct FieldNames {
  std::string fx, fy, cx, cy, skew, distortion, rotation, translation, size;
};
const FieldNames kJsonFields{"intrinsics.fx",         "intrinsics.fy",         "intrinsics.cx",
                             "intrinsics.cy",         "intrinsics.skew",       "intrinsics.distortion",
                             "cam_from_world.rotation", "cam_from_world.translation_m", "width/height"};
const FieldNames kOpenCvFields{"CameraMatrix(0,0)", "CameraMatrix(1,1)", "CameraMatrix(0,2)",
                               "CameraMatrix(1,2)", "CameraMatrix(0,1)", "DistortionCoeffs",
                               "Rotation",          "Translation",       "ImageWidth/ImageHeight"};
const FieldNames kTomlFields{"matrix[0][0]", "matrix[1][1]", "matrix[0][2]", "matrix[1][2]", "matrix[0][1]",
                             "distortions",  "rotation",     "translation",  "size"};

bool ValidateCamera(const Camera& cam, const FieldNames& f, const std::string& ctx, std::string* error) {
  auto fail = [&](const std::string& field, const std::string& msg) {
    *error = ctx + ": " + field + ": " + msg;
    return false;
  };
  if (cam.name().empty()) return fail("name", "camera name is empty");
  if (cam.width() <= 0 || cam.height() <= 0)
    return fail(f.size, "image size must be positive, got " + std::to_string(cam.width()) + "x" +
                            std::to_string(cam.height()));
  const Intrinsics& in = cam.intrinsics();
  if (!std::isfinite(in.fx) || in.fx <= 0) return fail(f.fx, "focal length must be positive, got " + FormatDouble(in.fx));
  if (!std::isfinite(in.fy) || in.fy <= 0) return fail(f.fy, "focal length must be positive, got " + FormatDouble(in.fy));
  if (!std::isfinite(in.cx)) return fail(f.cx, "not a finite number");
  if (!std::isfinite(in.cy)) return fail(f.cy, "not a finite number");
  if (!std::isfinite(in.skew)) return fail(f.skew, "not a finite number");
  for (int i = 0; i < 8; ++i)
    if (!std::isfinite(in.distortion[i])) return fail(f.distortion, "coefficient " + std::to_string(i) + " is not finite");
  const Eigen::Matrix3d R = cam.cam_from_world().linear();
  if (!R.allFinite()) return fail(f.rotation, "not finite");
  const double ortho = (R * R.transpose() - Eigen::Matrix3d::Identity()).norm();
  if (ortho > 1e-6)
    return fail(f.rotation, "not orthonormal (|R R^T - I| = " + FormatDouble(ortho) + ", must be < 1e-6)");
  if (R.determinant() < 0) return fail(f.rotation, "is a reflection (determinant -1), not a rotation");
  if (!cam.cam_from_world().translation().allFinite()) return fail(f.translation, "not finite");
  return true;
}

bool ValidateRigImpl(const Rig& rig, const FieldNames& f, const std::vector<std::string>& contexts,
                     std::string* error) {
  if (rig.cameras.empty()) {
    *error = "no camera in the rig";
    return false;
  }
  std::set<std::string> names;
  for (size_t i = 0; i < rig.cameras.size(); ++i) {
    const Camera& cam = rig.cameras[i];
    const std::string ctx =
        i < contexts.size() ? contexts[i] : "cameras[" + std::to_string(i) + "] (" + cam.name() + ")";
    if (!ValidateCamera(cam, f, ctx, error)) return false;
    if (!names.insert(cam.name()).second) {
      *error = ctx + ": name: camera name '" + cam.name() + "' is used twice";
      return false;
    }
  }
  return true;
}

Eigen::Isometry3d MakePose(const Eigen::Matrix3d& R, const Eigen::Vector3d& t_m) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = R;
  T.translation() = t_m;
  return T;
}

Eigen::Matrix3d RodriguesToMatrix(const Eigen::Vector3d& r) {
  cv::Mat rv = (cv::Mat_<double>(3, 1) << r.x(), r.y(), r.z()), Rm;
  cv::Rodrigues(rv, Rm);
  Eigen::Matrix3d R;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) R(i, j) = Rm.at<double>(i, j);
  return R;
}

Eigen::Vector3d MatrixToRodrigues(const Eigen::Matrix3d& R) {
  cv::Mat Rm(3, 3, CV_64F), rv;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) Rm.at<double>(i, j) = R(i, j);
  cv::Rodrigues(Rm, rv);
  return Eigen::Vector3d(rv.at<double>(0), rv.at<double>(1), rv.at<double>(2));
}

// Distortion vector of 4, 5 or 8 values -> 8 (OpenCV order).
bool DistortionFromVector(const std::vector<double>& d, std::array<double, 8>* out, std::string* why) {
  if (d.size() != 4 && d.size() != 5 && d.size() != 8) {
    // OpenCV's 12/14 coefficient models are accepted only when the extra terms are zero.
    bool extra_zero = d.size() == 12 || d.size() == 14;
    for (size_t i = 8; extra_zero && i < d.size(); ++i) extra_zero = d[i] == 0.0;
    if (!extra_zero) {
      *why = "expected 4, 5 or 8 coefficients (k1 k2 p1 p2 [k3 [k4 k5 k6]]), got " + std::to_string(d.size());
      return false;
    }
  }
  out->fill(0.0);
  for (size_t i = 0; i < std::min<size_t>(8, d.size()); ++i) (*out)[i] = d[i];
  return true;
}

std::vector<double> DistortionToVector(const std::array<double, 8>& d, size_t min_size) {
  Intrinsics tmp;
  tmp.distortion = d;
  const size_t n = tmp.IsRational() ? 8 : std::max<size_t>(min_size, 5);
  return std::vector<double>(d.begin(), d.begin() + n);
}

// ---------------------------------------------------------------- JSON

double JsonNumber(const json& obj, const std::string& key, const std::string& ctx, const std::string& path,
                  const double* default_value = nullptr) {
  auto it = obj.find(key);
  if (it == obj.end()) {
    if (default_value) return *default_value;
    Fail(path, ctx + key + ": missing");
  }
  if (!it->is_number()) Fail(path, ctx + key + ": expected a number, got " + std::string(it->type_name()));
  return it->get<double>();
}

std::vector<double> JsonVector(const json& v, const std::string& field, const std::string& path) {
  if (!v.is_array()) Fail(path, field + ": expected an array of numbers, got " + std::string(v.type_name()));
  std::vector<double> out;
  for (size_t i = 0; i < v.size(); ++i) {
    if (!v[i].is_number()) Fail(path, field + "[" + std::to_string(i) + "]: expected a number");
    out.push_back(v[i].get<double>());
  }
  return out;
}

Rig LoadJson(const std::string& path, const std::string& text) {
  json j;
  try {
    j = json::parse(text);
  } catch (const json::parse_error& e) {
    const size_t byte = std::min<size_t>(e.byte, text.size());
    const int line = 1 + static_cast<int>(std::count(text.begin(), text.begin() + byte, '\n'));
    Fail(path, "line " + std::to_string(line) + ": JSON syntax error: " + e.what());
  }
  if (!j.is_object()) Fail(path, "top level: expected a JSON object");
  if (j.contains("format") && j["format"] != "conetrack-rig")
    Fail(path, "format: expected \"conetrack-rig\", got " + j["format"].dump());
  if (j.contains("units")) {
    const std::string units = j["units"].is_string() ? Lower(j["units"].get<std::string>()) : "";
    if (units != "metres" && units != "meters" && units != "m")
      Fail(path, "units: only \"metres\" is supported, got " + j["units"].dump());
  }
  Rig rig;
  if (j.contains("world_frame") && j["world_frame"].is_string()) rig.world_frame = j["world_frame"];
  if (j.contains("provenance")) {
    const json& p = j["provenance"];
    if (!p.is_object()) Fail(path, "provenance: expected an object");
    if (p.contains("date") && p["date"].is_string()) rig.calibration_date = p["date"];
    if (p.contains("board") && p["board"].is_string()) rig.board = p["board"];
    if (p.contains("notes") && p["notes"].is_string()) rig.provenance = p["notes"];
    const double unknown = -1;
    rig.rms_px = JsonNumber(p, "rms_px", "provenance.", path, &unknown);
  }
  if (!j.contains("cameras")) Fail(path, "cameras: missing (a rig file lists its cameras in \"cameras\": [...])");
  const json& cams = j["cameras"];
  if (!cams.is_array()) Fail(path, "cameras: expected an array");
  if (cams.empty()) Fail(path, "cameras: the list is empty (a rig needs at least one camera)");
  std::vector<std::string> contexts;
  for (size_t i = 0; i < cams.size(); ++i) {
    const json& c = cams[i];
    std::string ctx = "cameras[" + std::to_string(i) + "]";
    if (!c.is_object()) Fail(path, ctx + ": expected an object");
    if (!c.contains("name") || !c["name"].is_string()) Fail(path, ctx + ": name: missing or not a string");
    const std::string name = c["name"];
    ctx += " (" + name + ")";
    const std::string pre = ctx + ": ";
    const double w = JsonNumber(c, "width", pre, path), h = JsonNumber(c, "height", pre, path);
    if (w != std::floor(w) || h != std::floor(h)) Fail(path, pre + "width/height: must be whole numbers");
    if (!c.contains("intrinsics") || !c["intrinsics"].is_object()) Fail(path, pre + "intrinsics: missing or not an object");
    const json& in = c["intrinsics"];
    Intrinsics intr;
    const std::string ipre = pre + "intrinsics.";
    intr.fx = JsonNumber(in, "fx", ipre, path);
    intr.fy = JsonNumber(in, "fy", ipre, path);
    intr.cx = JsonNumber(in, "cx", ipre, path);
    intr.cy = JsonNumber(in, "cy", ipre, path);
    const double zero = 0;
    intr.skew = JsonNumber(in, "skew", ipre, path, &zero);
    if (in.contains("distortion")) {
      std::string why;
      if (!DistortionFromVector(JsonVector(in["distortion"], ipre + "distortion", path), &intr.distortion, &why))
        Fail(path, ipre + "distortion: " + why);
    }
    if (!c.contains("cam_from_world") || !c["cam_from_world"].is_object())
      Fail(path, pre + "cam_from_world: missing or not an object");
    const json& pose = c["cam_from_world"];
    if (!pose.contains("rotation")) Fail(path, pre + "cam_from_world.rotation: missing");
    const json& rj = pose["rotation"];
    if (!rj.is_array() || rj.size() != 3)
      Fail(path, pre + "cam_from_world.rotation: expected a 3x3 matrix as 3 rows of 3 numbers");
    Eigen::Matrix3d R;
    for (int r = 0; r < 3; ++r) {
      const auto row = JsonVector(rj[r], pre + "cam_from_world.rotation[" + std::to_string(r) + "]", path);
      if (row.size() != 3)
        Fail(path, pre + "cam_from_world.rotation[" + std::to_string(r) + "]: expected 3 numbers, got " +
                       std::to_string(row.size()));
      for (int k = 0; k < 3; ++k) R(r, k) = row[k];
    }
    if (!pose.contains("translation_m")) Fail(path, pre + "cam_from_world.translation_m: missing");
    const auto t = JsonVector(pose["translation_m"], pre + "cam_from_world.translation_m", path);
    if (t.size() != 3)
      Fail(path, pre + "cam_from_world.translation_m: expected 3 numbers, got " + std::to_string(t.size()));
    Camera cam(name, static_cast<int>(w), static_cast<int>(h), intr, MakePose(R, Eigen::Vector3d(t[0], t[1], t[2])));
    std::string error;
    if (!ValidateCamera(cam, kJsonFields, ctx, &error)) Fail(path, error);
    if (c.contains("center_in_world_m")) {
      const auto cw = JsonVector(c["center_in_world_m"], pre + "center_in_world_m", path);
      if (cw.size() != 3) Fail(path, pre + "center_in_world_m: expected 3 numbers");
      const double d = (cam.center_in_world() - Eigen::Vector3d(cw[0], cw[1], cw[2])).norm();
      if (d > 1e-6)
        Fail(path, pre + "center_in_world_m: inconsistent with cam_from_world (differs by " + FormatDouble(d) +
                       " m); it is informational: delete it or fix the pose");
    }
    rig.cameras.push_back(std::move(cam));
    contexts.push_back(ctx);
  }
  std::string error;
  if (!ValidateRigImpl(rig, kJsonFields, contexts, &error)) Fail(path, error);
  return rig;
}

void SaveJson(const Rig& rig, const std::string& path) {
  json j;
  j["format"] = "conetrack-rig";
  j["version"] = 1;
  j["units"] = "metres";
  j["world_frame"] = rig.world_frame;
  j["provenance"] = {{"date", rig.calibration_date}, {"board", rig.board}, {"rms_px", rig.rms_px},
                     {"notes", rig.provenance}};
  json cams = json::array();
  for (const Camera& cam : rig.cameras) {
    const Intrinsics& in = cam.intrinsics();
    const Eigen::Matrix3d R = cam.cam_from_world().linear();
    const Eigen::Vector3d t = cam.cam_from_world().translation();
    const Eigen::Vector3d c = cam.center_in_world();
    json rows = json::array();
    for (int r = 0; r < 3; ++r) rows.push_back({R(r, 0), R(r, 1), R(r, 2)});
    cams.push_back({{"name", cam.name()},
                    {"width", cam.width()},
                    {"height", cam.height()},
                    {"intrinsics",
                     {{"fx", in.fx},
                      {"fy", in.fy},
                      {"cx", in.cx},
                      {"cy", in.cy},
                      {"skew", in.skew},
                      {"distortion", std::vector<double>(in.distortion.begin(), in.distortion.end())}}},
                    {"cam_from_world", {{"rotation", rows}, {"translation_m", {t.x(), t.y(), t.z()}}}},
                    {"center_in_world_m", {c.x(), c.y(), c.z()}}});
  }
  j["cameras"] = cams;
  std::ofstream out(path);
  if (!out) Fail(path, "cannot open file for writing");
  out << j.dump(2) << "\n";
  if (!out) Fail(path, "write failed");
}

// ---------------------------------------------------------------- OpenCV FileStorage

bool ReadCvMatrix(const cv::FileNode& parent, const std::string& key, cv::Mat* out, const std::string& path,
                  const std::string& ctx) {
  const cv::FileNode n = parent[key];
  if (n.empty() || n.isNone()) return false;
  cv::Mat m;
  try {
    n >> m;
  } catch (const cv::Exception& e) {
    Fail(path, ctx + key + ": not an OpenCV matrix (" + e.err + ")");
  }
  if (m.empty()) Fail(path, ctx + key + ": empty or not an opencv-matrix");
  m.convertTo(*out, CV_64F);
  return true;
}

bool ReadCvInt(const cv::FileNode& parent, const std::vector<std::string>& keys, int* out) {
  for (const auto& k : keys) {
    const cv::FileNode n = parent[k];
    if (!n.empty() && n.isInt()) {
      *out = static_cast<int>(n);
      return true;
    }
    if (!n.empty() && n.isReal()) {
      *out = static_cast<int>(std::lround(static_cast<double>(n)));
      return true;
    }
  }
  return false;
}

std::string ReadCvString(const cv::FileNode& parent, const std::string& key) {
  const cv::FileNode n = parent[key];
  if (!n.empty() && n.isString()) return static_cast<std::string>(n);
  return "";
}

bool SizeFromSiblingVideo(const std::string& path, int* w, int* h) {
  std::error_code ec;
  const fs::path dir = fs::path(path).parent_path().empty() ? fs::path(".") : fs::path(path).parent_path();
  std::vector<fs::path> videos;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    const std::string ext = Lower(e.path().extension().string());
    if (ext == ".avi" || ext == ".mp4" || ext == ".mkv" || ext == ".mov") videos.push_back(e.path());
  }
  std::sort(videos.begin(), videos.end());
  for (const auto& v : videos) {
    cv::VideoCapture cap(v.string());
    if (!cap.isOpened()) continue;
    *w = static_cast<int>(cap.get(cv::CAP_PROP_FRAME_WIDTH));
    *h = static_cast<int>(cap.get(cv::CAP_PROP_FRAME_HEIGHT));
    if (*w > 0 && *h > 0) return true;
  }
  return false;
}

Camera ReadCvCamera(const cv::FileNode& node, const std::string& default_name, const std::string& path,
                    const std::string& ctx_prefix) {
  const std::string& ctx = ctx_prefix;
  cv::Mat K, D, Rv, T;
  if (!ReadCvMatrix(node, "CameraMatrix", &K, path, ctx) && !ReadCvMatrix(node, "camera_matrix", &K, path, ctx))
    Fail(path, ctx + "CameraMatrix: missing (expected an opencv-matrix CameraMatrix, 3x3)");
  if (K.rows != 3 || K.cols != 3)
    Fail(path, ctx + "CameraMatrix: wrong size " + std::to_string(K.rows) + "x" + std::to_string(K.cols) +
                   ", expected 3x3");
  if (std::abs(K.at<double>(1, 0)) > 1e-9 || std::abs(K.at<double>(2, 0)) > 1e-9 ||
      std::abs(K.at<double>(2, 1)) > 1e-9 || std::abs(K.at<double>(2, 2) - 1) > 1e-9)
    Fail(path, ctx + "CameraMatrix: not of the form [fx s cx; 0 fy cy; 0 0 1]");
  Intrinsics in;
  in.fx = K.at<double>(0, 0);
  in.fy = K.at<double>(1, 1);
  in.cx = K.at<double>(0, 2);
  in.cy = K.at<double>(1, 2);
  in.skew = K.at<double>(0, 1);
  if (ReadCvMatrix(node, "DistortionCoeffs", &D, path, ctx) ||
      ReadCvMatrix(node, "distortion_coefficients", &D, path, ctx)) {
    if (D.rows != 1 && D.cols != 1)
      Fail(path, ctx + "DistortionCoeffs: wrong size " + std::to_string(D.rows) + "x" + std::to_string(D.cols) +
                     ", expected a vector");
    std::vector<double> d(D.begin<double>(), D.end<double>());
    std::string why;
    if (!DistortionFromVector(d, &in.distortion, &why)) Fail(path, ctx + "DistortionCoeffs: " + why);
  }
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  const bool has_r = ReadCvMatrix(node, "Rotation", &Rv, path, ctx);
  const bool has_t = ReadCvMatrix(node, "Translation", &T, path, ctx);
  if (has_r != has_t)
    Fail(path, ctx + (has_r ? "Translation" : "Rotation") + ": missing (Rotation and Translation go together)");
  if (has_r) {
    if (Rv.total() == 3) {
      R = RodriguesToMatrix(Eigen::Vector3d(Rv.at<double>(0), Rv.at<double>(1), Rv.at<double>(2)));
    } else if (Rv.rows == 3 && Rv.cols == 3) {
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) R(i, j) = Rv.at<double>(i, j);
    } else {
      Fail(path, ctx + "Rotation: wrong size " + std::to_string(Rv.rows) + "x" + std::to_string(Rv.cols) +
                     ", expected 3x1 (Rodrigues) or 3x3");
    }
    if (T.total() != 3)
      Fail(path, ctx + "Translation: wrong size " + std::to_string(T.rows) + "x" + std::to_string(T.cols) +
                     ", expected 3x1");
    std::string units = Lower(ReadCvString(node, "TranslationUnits"));
    if (units.empty()) units = "mm";
    double scale;
    if (units == "mm" || units == "millimetres" || units == "millimeters") scale = 1e-3;
    else if (units == "m" || units == "metres" || units == "meters") scale = 1.0;
    else Fail(path, ctx + "TranslationUnits: expected \"mm\" or \"m\", got \"" + units + "\"");
    t = Eigen::Vector3d(T.at<double>(0), T.at<double>(1), T.at<double>(2)) * scale;
  }
  int w = 0, h = 0;
  const bool has_w = ReadCvInt(node, {"ImageWidth", "image_width"}, &w);
  const bool has_h = ReadCvInt(node, {"ImageHeight", "image_height"}, &h);
  if (!has_w || !has_h) {
    cv::Mat S;
    if (ReadCvMatrix(node, "ImageSize", &S, path, ctx) && S.total() == 2) {
      w = static_cast<int>(std::lround(S.at<double>(0)));
      h = static_cast<int>(std::lround(S.at<double>(1)));
    } else if (!SizeFromSiblingVideo(path, &w, &h)) {
      Fail(path, ctx + "ImageWidth/ImageHeight: missing, and no video beside the file gives the image size; "
                       "add <ImageWidth>W</ImageWidth><ImageHeight>H</ImageHeight>");
    }
  }
  std::string name = ReadCvString(node, "Name");
  if (name.empty()) name = default_name;
  return Camera(name, w, h, in, MakePose(R, t));
}

std::string DefaultCameraName(const std::string& path) {
  const fs::path p(path);
  const std::string stem = p.stem().string();
  if (Lower(stem) == "config" || Lower(stem) == "calib" || Lower(stem) == "calibration" ||
      Lower(stem) == "intrinsics") {
    const std::string parent = fs::absolute(p).parent_path().filename().string();
    if (!parent.empty()) return parent;
  }
  return stem;
}

Rig LoadOpenCv(const std::string& path) {
  cv::FileStorage fsr;
  try {
    if (!fsr.open(path, cv::FileStorage::READ)) Fail(path, "cannot open as OpenCV FileStorage (XML/YAML)");
  } catch (const cv::Exception& e) {
    Fail(path, "OpenCV FileStorage syntax error: " + e.err);
  }
  Rig rig;
  const cv::FileNode root = fsr.root();
  const std::string wf = ReadCvString(root, "WorldFrame");
  if (!wf.empty()) rig.world_frame = wf;
  rig.provenance = ReadCvString(root, "Provenance");
  rig.calibration_date = ReadCvString(root, "CalibrationDate");
  rig.board = ReadCvString(root, "Board");
  {
    const cv::FileNode n = root["RmsPx"];
    if (n.empty() || n.isNone()) n.empty();
    else if (n.isReal() || n.isInt()) rig.rms_px = static_cast<double>(n);
    const cv::FileNode a = root["avg_reprojection_error"];
    if (rig.rms_px < 0 && !a.empty() && (a.isReal() || a.isInt())) rig.rms_px = static_cast<double>(a);
  }
  std::vector<std::string> contexts;
  const cv::FileNode cams = root["Cameras"];
  if (!cams.empty() && !cams.isNone()) {
    if (!cams.isSeq()) Fail(path, "Cameras: expected a sequence of camera maps");
    if (cams.size() == 0) Fail(path, "Cameras: the list is empty (a rig needs at least one camera)");
    for (size_t i = 0; i < cams.size(); ++i) {
      const std::string ctx = "Cameras[" + std::to_string(i) + "]";
      if (!cams[static_cast<int>(i)].isMap()) Fail(path, ctx + ": expected a map");
      rig.cameras.push_back(
          ReadCvCamera(cams[static_cast<int>(i)], "cam" + std::to_string(i), path, ctx + ": "));
      contexts.push_back(ctx + " (" + rig.cameras.back().name() + ")");
    }
  } else {
    rig.cameras.push_back(ReadCvCamera(root, DefaultCameraName(path), path, ""));
    contexts.push_back("camera " + rig.cameras.back().name());
  }
  std::string error;
  if (!ValidateRigImpl(rig, kOpenCvFields, contexts, &error)) Fail(path, error);
  return rig;
}

void WriteCvCamera(cv::FileStorage& out, const Camera& cam, bool with_name) {
  const Intrinsics& in = cam.intrinsics();
  cv::Mat K = (cv::Mat_<double>(3, 3) << in.fx, in.skew, in.cx, 0, in.fy, in.cy, 0, 0, 1);
  const std::vector<double> d = DistortionToVector(in.distortion, 5);
  cv::Mat D(1, static_cast<int>(d.size()), CV_64F);
  for (size_t i = 0; i < d.size(); ++i) D.at<double>(static_cast<int>(i)) = d[i];
  const Eigen::Vector3d r = MatrixToRodrigues(cam.cam_from_world().linear());
  const Eigen::Vector3d t_mm = cam.cam_from_world().translation() * 1000.0;
  if (with_name) out << "Name" << cam.name();
  out << "ImageWidth" << cam.width() << "ImageHeight" << cam.height();
  out << "CameraMatrix" << K << "DistortionCoeffs" << D;
  out << "Rotation" << (cv::Mat_<double>(3, 1) << r.x(), r.y(), r.z());
  out << "Translation" << (cv::Mat_<double>(3, 1) << t_mm.x(), t_mm.y(), t_mm.z());
  out << "TranslationUnits" << "mm";
}

void SaveOpenCv(const Rig& rig, const std::string& path) {
  cv::FileStorage out;
  try {
    if (!out.open(path, cv::FileStorage::WRITE)) Fail(path, "cannot open file for writing");
  } catch (const cv::Exception& e) {
    Fail(path, "cannot write: " + e.err);
  }
  out << "WorldFrame" << rig.world_frame;
  if (!rig.provenance.empty()) out << "Provenance" << rig.provenance;
  if (!rig.calibration_date.empty()) out << "CalibrationDate" << rig.calibration_date;
  if (!rig.board.empty()) out << "Board" << rig.board;
  if (rig.rms_px >= 0) out << "RmsPx" << rig.rms_px;
  if (rig.cameras.size() == 1) {
    out << "Name" << rig.cameras[0].name();
    WriteCvCamera(out, rig.cameras[0], false);
  } else {
    out << "Cameras" << "[";
    for (const Camera& cam : rig.cameras) {
      out << "{";
      WriteCvCamera(out, cam, true);
      out << "}";
    }
    out << "]";
  }
  out.release();
}

// ---------------------------------------------------------------- TOML

std::vector<double> TomlNumbers(const toml::Value& v, const std::string& field, const std::string& path) {
  if (v.type != toml::Value::Type::kArray)
    Fail(path, "line " + std::to_string(v.line) + ": " + field + ": expected an array of numbers");
  std::vector<double> out;
  for (size_t i = 0; i < v.array.size(); ++i) {
    if (v.array[i].type != toml::Value::Type::kNumber)
      Fail(path, "line " + std::to_string(v.array[i].line) + ": " + field + "[" + std::to_string(i) +
                     "]: expected a number");
    out.push_back(v.array[i].number);
  }
  return out;
}

Rig LoadToml(const std::string& path, const std::string& text) {
  toml::Document doc;
  std::string error;
  if (!toml::Parse(text, &doc, &error)) Fail(path, error);
  Rig rig;
  std::vector<std::string> contexts;
  for (const toml::Table& t : doc.tables) {
    if (t.name == "metadata") {
      if (const toml::Value* e = t.Find("error"); e && e->type == toml::Value::Type::kNumber) rig.rms_px = e->number;
      if (const toml::Value* v = t.Find("world_frame"); v && v->type == toml::Value::Type::kString) rig.world_frame = v->str;
      if (const toml::Value* v = t.Find("provenance"); v && v->type == toml::Value::Type::kString) rig.provenance = v->str;
      if (const toml::Value* v = t.Find("date"); v && v->type == toml::Value::Type::kString) rig.calibration_date = v->str;
      if (const toml::Value* v = t.Find("board"); v && v->type == toml::Value::Type::kString) rig.board = v->str;
      continue;
    }
    const toml::Value* matrix = t.Find("matrix");
    if (!matrix) {
      if (!t.name.empty() && (t.Find("size") || t.Find("rotation") || t.Find("distortions")))
        Fail(path, "line " + std::to_string(t.line) + ": [" + t.name + "]: matrix: missing");
      continue;
    }
    const std::string ctx = "[" + t.name + "]";
    auto need = [&](const char* key) -> const toml::Value& {
      const toml::Value* v = t.Find(key);
      if (!v) Fail(path, "line " + std::to_string(t.line) + ": " + ctx + ": " + key + ": missing");
      return *v;
    };
    auto at = [&](const toml::Value& v) { return "line " + std::to_string(v.line) + ": " + ctx + ": "; };
    std::string name = t.name;
    if (const toml::Value* n = t.Find("name")) {
      if (n->type != toml::Value::Type::kString) Fail(path, at(*n) + "name: expected a string");
      name = n->str;
    }
    if (const toml::Value* f = t.Find("fisheye"); f && f->type == toml::Value::Type::kBool && f->boolean)
      Fail(path, at(*f) + "fisheye: the fisheye model is not supported (pinhole + OpenCV distortion only)");
    const toml::Value& sv = need("size");
    const auto size = TomlNumbers(sv, "size", path);
    if (size.size() != 2) Fail(path, at(sv) + "size: expected [width, height], got " + std::to_string(size.size()) + " values");
    const toml::Value& mv = *matrix;
    if (mv.type != toml::Value::Type::kArray || mv.array.size() != 3)
      Fail(path, at(mv) + "matrix: wrong size, expected 3 rows of 3 numbers");
    Eigen::Matrix3d K;
    for (int r = 0; r < 3; ++r) {
      const auto row = TomlNumbers(mv.array[r], "matrix[" + std::to_string(r) + "]", path);
      if (row.size() != 3) Fail(path, at(mv) + "matrix: wrong size, row " + std::to_string(r) + " has " + std::to_string(row.size()) + " values, expected 3");
      for (int k = 0; k < 3; ++k) K(r, k) = row[k];
    }
    if (std::abs(K(1, 0)) > 1e-9 || std::abs(K(2, 0)) > 1e-9 || std::abs(K(2, 1)) > 1e-9 || std::abs(K(2, 2) - 1) > 1e-9)
      Fail(path, at(mv) + "matrix: not of the form [[fx, s, cx], [0, fy, cy], [0, 0, 1]]");
    Intrinsics in;
    in.fx = K(0, 0);
    in.fy = K(1, 1);
    in.cx = K(0, 2);
    in.cy = K(1, 2);
    in.skew = K(0, 1);
    if (const toml::Value* dv = t.Find("distortions")) {
      std::string why;
      if (!DistortionFromVector(TomlNumbers(*dv, "distortions", path), &in.distortion, &why))
        Fail(path, at(*dv) + "distortions: " + why);
    }
    const toml::Value& rv = need("rotation");
    Eigen::Matrix3d R;
    if (rv.type == toml::Value::Type::kArray && rv.array.size() == 3 && rv.array[0].type == toml::Value::Type::kArray) {
      for (int r = 0; r < 3; ++r) {
        const auto row = TomlNumbers(rv.array[r], "rotation", path);
        if (row.size() != 3) Fail(path, at(rv) + "rotation: wrong size, expected 3 (Rodrigues) or 3x3");
        for (int k = 0; k < 3; ++k) R(r, k) = row[k];
      }
    } else {
      const auto r = TomlNumbers(rv, "rotation", path);
      if (r.size() != 3) Fail(path, at(rv) + "rotation: wrong size " + std::to_string(r.size()) + ", expected 3 (Rodrigues) or 3x3");
      R = RodriguesToMatrix(Eigen::Vector3d(r[0], r[1], r[2]));
    }
    const toml::Value& tv = need("translation");
    const auto tr = TomlNumbers(tv, "translation", path);
    if (tr.size() != 3) Fail(path, at(tv) + "translation: wrong size " + std::to_string(tr.size()) + ", expected 3");
    if (size[0] != std::floor(size[0]) || size[1] != std::floor(size[1]))
      Fail(path, at(sv) + "size: must be whole numbers");
    rig.cameras.emplace_back(name, static_cast<int>(size[0]), static_cast<int>(size[1]), in,
                             MakePose(R, Eigen::Vector3d(tr[0], tr[1], tr[2])));
    contexts.push_back("line " + std::to_string(t.line) + ": " + ctx + " (" + name + ")");
  }
  if (rig.cameras.empty()) Fail(path, "no camera: expected [cam_N] tables with name, size, matrix, distortions, rotation, translation");
  if (!ValidateRigImpl(rig, kTomlFields, contexts, &error)) Fail(path, error);
  return rig;
}

bool IsBareKey(const std::string& s) {
  if (s.empty()) return false;
  for (char c : s)
    if (!((c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_' || c == '-')) return false;
  return s != "metadata";
}

void SaveToml(const Rig& rig, const std::string& path) {
  using toml::FormatNumber;
  std::ostringstream o;
  o << "# conetrack rig in the Pose2Sim / anipose Calib.toml layout.\n"
       "# rotation: Rodrigues vector, world to camera; translation: world to camera, metres.\n"
       "# World frame: "
    << rig.world_frame << "\n\n";
  std::set<std::string> used;
  for (size_t i = 0; i < rig.cameras.size(); ++i) {
    const Camera& cam = rig.cameras[i];
    std::string table = IsBareKey(cam.name()) && !used.count(cam.name()) ? cam.name() : "cam_" + std::to_string(i + 1);
    used.insert(table);
    const Intrinsics& in = cam.intrinsics();
    const Eigen::Vector3d r = MatrixToRodrigues(cam.cam_from_world().linear());
    const Eigen::Vector3d t = cam.cam_from_world().translation();
    o << "[" << table << "]\n";
    o << "name = " << toml::QuoteString(cam.name()) << "\n";
    o << "size = [ " << FormatNumber(cam.width()) << ", " << FormatNumber(cam.height()) << ",]\n";
    o << "matrix = [ [ " << FormatNumber(in.fx) << ", " << FormatNumber(in.skew) << ", " << FormatNumber(in.cx)
      << ",], [ 0.0, " << FormatNumber(in.fy) << ", " << FormatNumber(in.cy) << ",], [ 0.0, 0.0, 1.0,],]\n";
    o << "distortions = [";
    for (double d : DistortionToVector(in.distortion, 5)) o << " " << FormatNumber(d) << ",";
    o << "]\n";
    o << "rotation = [ " << FormatNumber(r.x()) << ", " << FormatNumber(r.y()) << ", " << FormatNumber(r.z()) << ",]\n";
    o << "translation = [ " << FormatNumber(t.x()) << ", " << FormatNumber(t.y()) << ", " << FormatNumber(t.z()) << ",]\n";
    o << "fisheye = false\n\n";
  }
  o << "[metadata]\nadjusted = false\nerror = " << FormatNumber(rig.rms_px < 0 ? 0.0 : rig.rms_px) << "\n";
  o << "world_frame = " << toml::QuoteString(rig.world_frame) << "\n";
  o << "provenance = " << toml::QuoteString(rig.provenance) << "\n";
  o << "date = " << toml::QuoteString(rig.calibration_date) << "\n";
  o << "board = " << toml::QuoteString(rig.board) << "\n";
  std::ofstream out(path);
  if (!out) Fail(path, "cannot open file for writing");
  out << o.str();
  if (!out) Fail(path, "write failed");
}

}  // namespace

RigFormat DetectRigFormat(const std::string& path) {
  const std::string ext = Lower(fs::path(path).extension().string());
  if (ext == ".json") return RigFormat::kJson;
  if (ext == ".xml" || ext == ".yml" || ext == ".yaml") return RigFormat::kOpenCv;
  if (ext == ".toml") return RigFormat::kToml;
  std::ifstream in(path);
  std::string head(256, '\0');
  in.read(head.data(), head.size());
  head.resize(in.gcount());
  const size_t p = head.find_first_not_of(" \t\r\n");
  if (p == std::string::npos) return RigFormat::kAuto;
  if (head[p] == '{') return RigFormat::kJson;
  if (head.compare(p, 5, "<?xml") == 0 || head.compare(p, 15, "<opencv_storage") == 0 ||
      head.compare(p, 5, "%YAML") == 0)
    return RigFormat::kOpenCv;
  if (head[p] == '[' || head[p] == '#') return RigFormat::kToml;
  return RigFormat::kAuto;
}

Rig LoadRig(const std::string& path, RigFormat format) {
  if (format == RigFormat::kAuto) format = DetectRigFormat(path);
  if (!fs::exists(path)) Fail(path, "no such file");
  switch (format) {
    case RigFormat::kJson: return LoadJson(path, ReadText(path));
    case RigFormat::kOpenCv: return LoadOpenCv(path);
    case RigFormat::kToml: return LoadToml(path, ReadText(path));
    case RigFormat::kAuto: break;
  }
  Fail(path, "unknown rig file format (use .json, .xml, .yml, .yaml or .toml)");
}

Rig LoadRig(const std::vector<std::string>& paths) {
  if (paths.empty()) throw RigFileError("LoadRig: no file given");
  Rig rig = LoadRig(paths[0]);
  for (size_t i = 1; i < paths.size(); ++i) {
    Rig more = LoadRig(paths[i]);
    for (Camera& cam : more.cameras) {
      if (rig.IndexOf(cam.name()) >= 0)
        Fail(paths[i], "camera name '" + cam.name() + "' already used by an earlier file; rename it (Name field)");
      rig.cameras.push_back(std::move(cam));
    }
  }
  return rig;
}

bool TryLoadRig(const std::string& path, Rig* rig, std::string* error) {
  try {
    *rig = LoadRig(path);
    return true;
  } catch (const RigFileError& e) {
    *error = e.what();
    return false;
  }
}

void SaveRig(const Rig& rig, const std::string& path, RigFormat format) {
  std::string error;
  if (!ValidateRig(rig, &error)) Fail(path, "refusing to write an invalid rig: " + error);
  if (format == RigFormat::kAuto) {
    const std::string ext = Lower(fs::path(path).extension().string());
    if (ext == ".json") format = RigFormat::kJson;
    else if (ext == ".xml" || ext == ".yml" || ext == ".yaml") format = RigFormat::kOpenCv;
    else if (ext == ".toml") format = RigFormat::kToml;
    else Fail(path, "cannot tell the format from the extension (use .json, .xml, .yml, .yaml or .toml)");
  }
  switch (format) {
    case RigFormat::kJson: SaveJson(rig, path); return;
    case RigFormat::kOpenCv: SaveOpenCv(rig, path); return;
    case RigFormat::kToml: SaveToml(rig, path); return;
    case RigFormat::kAuto: break;
  }
}

std::vector<std::string> SaveRigAsOpenCvFolders(const Rig& rig, const std::string& directory) {
  std::vector<std::string> written;
  for (const Camera& cam : rig.cameras) {
    const fs::path dir = fs::path(directory) / cam.name();
    std::error_code ec;
    fs::create_directories(dir, ec);
    if (ec) Fail(dir.string(), "cannot create folder: " + ec.message());
    Rig one = rig;
    one.cameras = {cam};
    const std::string p = (dir / "config.xml").string();
    SaveOpenCv(one, p);
    written.push_back(p);
  }
  return written;
}

bool ValidateRig(const Rig& rig, std::string* error) {
  return ValidateRigImpl(rig, kJsonFields, {}, error);
}

std::vector<std::string> RigWarnings(const Rig& rig) {
  std::vector<std::string> w;
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (const Camera& c : rig.cameras) centroid += c.center_in_world();
  if (!rig.cameras.empty()) centroid /= rig.cameras.size();
  for (size_t i = 0; i < rig.cameras.size(); ++i) {
    const Camera& c = rig.cameras[i];
    const Intrinsics& in = c.intrinsics();
    const std::string n = c.name() + ": ";
    if (std::abs(in.cx - 0.5 * (c.width() - 1)) > 0.2 * c.width() ||
        std::abs(in.cy - 0.5 * (c.height() - 1)) > 0.2 * c.height())
      w.push_back(n + "principal point (" + FormatDouble(in.cx) + ", " + FormatDouble(in.cy) +
                  ") is far from the image centre (image " + std::to_string(c.width()) + "x" +
                  std::to_string(c.height()) + "): wrong image size or a poor calibration?");
    if (std::abs(in.fx / in.fy - 1) > 0.05)
      w.push_back(n + "fx/fy = " + FormatDouble(in.fx / in.fy) + ", far from 1 (non-square pixels are rare)");
    const double hfov = 2 * std::atan(0.5 * c.width() / in.fx) * 180 / M_PI;
    if (hfov > 150 || hfov < 3)
      w.push_back(n + "horizontal field of view " + FormatDouble(hfov) + " deg is implausible for a pinhole camera");
    if (std::abs(in.distortion[0]) > 1.0)
      w.push_back(n + "k1 = " + FormatDouble(in.distortion[0]) + " is very strong; check the distortion model");
    if (std::abs(in.skew) > 0.01 * in.fx) w.push_back(n + "skew " + FormatDouble(in.skew) + " px is unusually large");
    if (c.center_in_world().norm() > 100)
      w.push_back(n + "centre is " + FormatDouble(c.center_in_world().norm()) +
                  " m from the origin: translations in millimetres read as metres?");
    for (size_t j = i + 1; j < rig.cameras.size(); ++j) {
      const double d = (c.center_in_world() - rig.cameras[j].center_in_world()).norm();
      if (d < 0.1)
        w.push_back(n + "only " + FormatDouble(d * 1000) + " mm from " + rig.cameras[j].name() +
                    " (duplicated camera, or translations in metres read as millimetres?)");
    }
    if (rig.cameras.size() > 2 && (centroid - c.center_in_world()).norm() > 1e-6 &&
        c.optical_axis_in_world().dot((centroid - c.center_in_world()).normalized()) < 0)
      w.push_back(n + "looks away from the centre of the rig (rotation inverted, i.e. camera_from_world vs world_from_camera?)");
  }
  return w;
}

}  // namespace conetrack::calib
