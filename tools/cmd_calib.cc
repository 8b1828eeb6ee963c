// conetrack calib: camera calibration from the command line.
//
//   conetrack calib intrinsics --board SPEC (IMAGE... | --video FILE) --out FILE [--report DIR] [options]
//   conetrack calib extrinsics --board SPEC --intrinsics FILE... --video FILE... --out RIG [--report DIR] [options]
//   conetrack calib convert IN... OUT
//   conetrack calib check RIG...
//
// The algorithms live in calib/ (intrinsic_calibration.h, extrinsic_calibration.h,
// rig_io.h, calib_report.h); this file parses arguments, reads images and
// videos, prints progress on stderr and writes the report folder.
#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <string>
#include <vector>

#include "calib/board.h"
#include "calib/calib_report.h"
#include "calib/extrinsic_calibration.h"
#include "calib/intrinsic_calibration.h"
#include "calib/rig_io.h"
#include "command.h"

namespace {

using namespace conetrack;
using calib::BoardDetection;
using calib::BoardSpec;
using calib::Camera;
using calib::Rig;
using nlohmann::json;

const char* kUsage =
    "usage:\n"
    "  conetrack calib intrinsics --board SPEC (IMAGE... | --video FILE) --out FILE [--report DIR] [options]\n"
    "  conetrack calib extrinsics --board SPEC --intrinsics FILE... --video FILE... --out RIG [--report DIR] [options]\n"
    "  conetrack calib convert IN... OUT\n"
    "  conetrack calib check RIG...\n"
    "\n"
    "SPEC: checkerboard:COLSxROWS:SQUARE_MM (inner corners) or charuco:COLSxROWS:SQUARE_MM:MARKER_MM[:DICT]\n"
    "Rig files: .json (conetrack), .xml/.yml (OpenCV FileStorage, Utrecht camN/config.xml layout), .toml\n"
    "(Pose2Sim/anipose Calib.toml); see calib/README.md.\n"
    "\n"
    "intrinsics options:\n"
    "  --name NAME            camera name in the output (default: the video's folder or 'cam0')\n"
    "  --every N              video: look at every Nth frame only (default 1)\n"
    "  --max-frames N         video: stop after N frames (default: all)\n"
    "  --radial N             radial terms 0, 2 or 3 (default 3); --rational: 8-coefficient model\n"
    "  --zero-tangential      p1 = p2 = 0\n"
    "  --fix-principal-point  principal point at the image centre\n"
    "  --fix-aspect           fx = fy\n"
    "  --max-blur PX          reject views whose edge width exceeds PX (default 4; 0 disables)\n"
    "  --sector               use OpenCV's sector-based checkerboard detector only\n"
    "extrinsics options:\n"
    "  --world-frame N        frame whose board defines the world (default: the one seen by most cameras)\n"
    "  --origin-corner K      corner id at the world origin (default 0)\n"
    "  --no-z-up              keep the board normal as Z (default: Z towards the cameras, i.e. up)\n"
    "  --refine-intrinsics    refine fx, fy, cx, cy and distortion in the bundle adjustment\n"
    "  --align-to RIG         express the result in the world frame of an existing rig (cameras matched\n"
    "                         by name, rigid alignment on the camera centres); also resolves board symmetry\n"
    "  --every N, --max-frames N, --sector   as for intrinsics\n"
    "common:\n"
    "  --report DIR           write DIR/summary.json and PNG pictures\n"
    "  --quiet                no progress on stderr\n";

int Fail(const std::string& msg) {
  std::fprintf(stderr, "conetrack calib: %s\n(run `conetrack calib --help` for the usage)\n", msg.c_str());
  return 2;
}

bool IsOption(const char* a) { return std::strncmp(a, "--", 2) == 0; }

bool ParseInt(const char* option, const char* text, int* out, std::string* error) {
  char* end = nullptr;
  const long v = std::strtol(text, &end, 10);
  if (!*text || *end || v < 0) {
    *error = std::string(option) + " expects a non-negative integer, got '" + text + "'";
    return false;
  }
  *out = static_cast<int>(v);
  return true;
}

void WriteJson(const std::string& path, const json& j) {
  std::ofstream out(path);
  out << j.dump(2) << "\n";
  if (!out) throw std::runtime_error("cannot write " + path);
}

json Vec(const Eigen::Vector3d& v) { return json::array({v.x(), v.y(), v.z()}); }

std::string Stem(const std::string& path) { return std::filesystem::path(path).stem().string(); }

// A camera name from a file: "cam1" for ".../cam1/checkerboard.avi".
std::string NameFromPath(const std::string& path, const std::string& fallback) {
  const std::filesystem::path p(path);
  const std::string parent = p.parent_path().filename().string();
  if (!parent.empty() && parent != "." && parent != "..") return parent;
  return fallback.empty() ? Stem(path) : fallback;
}

// Frames of a video, or a list of images, one at a time.
class FrameSource {
 public:
  FrameSource(std::vector<std::string> images, std::string video, int every, int max_frames)
      : images_(std::move(images)), video_(std::move(video)), every_(std::max(1, every)), max_frames_(max_frames) {}
  bool Open(std::string* error) {
    if (video_.empty()) return true;
    if (!cap_.open(video_)) {
      *error = "cannot open video " + video_ + " (missing file or unsupported codec)";
      return false;
    }
    total_ = static_cast<int>(cap_.get(cv::CAP_PROP_FRAME_COUNT));
    return true;
  }
  int total() const { return video_.empty() ? static_cast<int>(images_.size()) : total_; }
  // Next image (grey); false at the end. *index: frame number or image index.
  bool Next(cv::Mat* grey, int* index, std::string* source, std::string* error) {
    if (max_frames_ > 0 && next_ >= max_frames_) return false;
    if (video_.empty()) {
      if (next_ >= static_cast<int>(images_.size())) return false;
      *source = images_[next_];
      *index = next_++;
      *grey = cv::imread(*source, cv::IMREAD_GRAYSCALE);
      if (grey->empty()) {
        *error = "cannot read image " + *source;
        return false;
      }
      return true;
    }
    cv::Mat frame;
    while (true) {
      if (!cap_.read(frame) || frame.empty()) return false;
      const int i = next_++;
      if (max_frames_ > 0 && i >= max_frames_) return false;
      if (i % every_ != 0) continue;
      *index = i;
      *source = video_;
      if (frame.channels() == 3) cv::cvtColor(frame, *grey, cv::COLOR_BGR2GRAY);
      else *grey = frame;
      return true;
    }
  }
  // Re-reads one frame (for report pictures).
  cv::Mat Read(int index, const std::string& source) {
    if (video_.empty()) return cv::imread(source, cv::IMREAD_COLOR);
    cv::VideoCapture cap(video_);
    cap.set(cv::CAP_PROP_POS_FRAMES, index);
    cv::Mat f;
    cap.read(f);
    return f;
  }

 private:
  std::vector<std::string> images_;
  std::string video_;
  int every_, max_frames_;
  cv::VideoCapture cap_;
  int total_ = 0, next_ = 0;
};

struct Common {
  std::string board_spec, out, report;
  BoardSpec board;
  int every = 1, max_frames = 0;
  bool quiet = false, sector = false;
};

// Parses the options shared by intrinsics and extrinsics; returns false
// (with *error) on a bad value; *consumed tells whether argv[i] was one.
bool ParseCommon(int argc, char** argv, int& i, Common* c, bool* consumed, std::string* error) {
  const std::string a = argv[i];
  *consumed = true;
  auto value = [&]() -> const char* {
    if (i + 1 >= argc) {
      *error = a + " needs a value";
      return nullptr;
    }
    return argv[++i];
  };
  if (a == "--board") {
    const char* v = value();
    if (!v) return false;
    c->board_spec = v;
    return calib::ParseBoardSpec(v, &c->board, error);
  }
  if (a == "--out") {
    const char* v = value();
    return v && (c->out = v, true);
  }
  if (a == "--report") {
    const char* v = value();
    return v && (c->report = v, true);
  }
  if (a == "--every" || a == "--max-frames") {
    const char* v = value();
    return v && ParseInt(a.c_str(), v, a == "--every" ? &c->every : &c->max_frames, error);
  }
  if (a == "--quiet") return c->quiet = true, true;
  if (a == "--sector") return c->sector = true, true;
  *consumed = false;
  return true;
}

void Progress(const Common& c, const std::string& line, bool final = false) {
  if (c.quiet) return;
  std::fprintf(stderr, "\r%-100s%s", line.c_str(), final ? "\n" : "");
  std::fflush(stderr);
}

// ---------------------------------------------------------------- intrinsics

int RunIntrinsics(int argc, char** argv) {
  Common c;
  std::vector<std::string> images;
  std::string video, name;
  calib::IntrinsicOptions opt;
  calib::ViewFilterOptions filter;
  std::string error;
  for (int i = 2; i < argc; ++i) {
    bool consumed = false;
    if (!ParseCommon(argc, argv, i, &c, &consumed, &error)) return Fail(error);
    if (consumed) continue;
    const std::string a = argv[i];
    auto need = [&]() -> const char* { return i + 1 < argc ? argv[++i] : nullptr; };
    if (a == "--video") {
      const char* v = need();
      if (!v) return Fail("--video needs a file");
      video = v;
    } else if (a == "--name") {
      const char* v = need();
      if (!v) return Fail("--name needs a value");
      name = v;
    } else if (a == "--radial") {
      const char* v = need();
      if (!v || !ParseInt("--radial", v, &opt.radial_terms, &error)) return Fail(v ? error : "--radial needs 0, 2 or 3");
      if (opt.radial_terms != 0 && opt.radial_terms != 2 && opt.radial_terms != 3)
        return Fail("--radial expects 0, 2 or 3, got " + std::string(v));
    } else if (a == "--rational") {
      opt.radial_terms = 8;
    } else if (a == "--zero-tangential") {
      opt.zero_tangential = true;
    } else if (a == "--fix-principal-point") {
      opt.fix_principal_point = true;
    } else if (a == "--fix-aspect") {
      opt.fix_aspect_ratio = true;
    } else if (a == "--max-blur") {
      const char* v = need();
      if (!v) return Fail("--max-blur needs a value in pixels");
      filter.max_edge_width_px = std::atof(v);
    } else if (a == "--help" || a == "-h") {
      std::fputs(kUsage, stdout);
      return 0;
    } else if (IsOption(argv[i])) {
      return Fail("unknown option " + a + " for `calib intrinsics`");
    } else {
      images.push_back(a);
    }
  }
  if (c.board_spec.empty()) return Fail("intrinsics: --board SPEC is required (e.g. checkerboard:9x6:25)");
  if (c.out.empty()) return Fail("intrinsics: --out FILE is required (.json, .xml, .yml or .toml)");
  if (images.empty() == video.empty()) return Fail("intrinsics: give either image files or --video FILE (not both)");
  if (name.empty()) name = video.empty() ? "cam0" : NameFromPath(video, "cam0");
  filter.detect.sector_only = c.sector;
  FrameSource src(images, video, c.every, c.max_frames);
  if (!src.Open(&error)) return Fail(error);
  calib::ViewCollector views(c.board, filter);
  cv::Mat grey;
  int index = 0, seen = 0, detected = 0;
  std::string source;
  while (src.Next(&grey, &index, &source, &error)) {
    const calib::ViewRecord& rec = views.Add(grey, source, index);
    ++seen;
    detected += rec.detected;
    Progress(c, name + ": frame " + std::to_string(index + 1) + "/" + std::to_string(src.total()) + ", board in " +
                    std::to_string(detected) + ", kept " + std::to_string(views.kept().size()));
  }
  Progress(c, name + ": " + std::to_string(seen) + " images, board in " + std::to_string(detected) + ", kept " +
                  std::to_string(views.kept().size()),
           true);
  if (!error.empty()) return Fail(error);
  Progress(c, name + ": calibrating (Zhang + LM, outlier rounds) ...", true);
  const calib::IntrinsicResult r = calib::CalibrateIntrinsics(views, name, opt);
  for (const auto& w : r.warnings) std::fprintf(stderr, "warning: %s\n", w.c_str());
  if (!r.ok) {
    std::fprintf(stderr, "conetrack calib intrinsics: %s\n", r.error.c_str());
    std::map<std::string, int> reasons;
    for (const auto& v : r.views) {
      const std::string why = v.rejected_reason.empty() ? "kept" : v.rejected_reason;
      reasons[why.substr(0, why.find_first_of("(#"))]++;
    }
    std::fprintf(stderr, "views by outcome:");
    for (const auto& [k, n] : reasons) std::fprintf(stderr, " [%s] %d", k.c_str(), n);
    std::fprintf(stderr, "\n");
    for (const auto& v : r.views)
      if (!v.rejected_reason.empty() && v.rejected_reason != "no board") {
        std::fprintf(stderr, "first rejected view: %s frame %d: %s\n", v.source.c_str(), v.frame_index,
                     v.rejected_reason.c_str());
        break;
      }
    if (!c.report.empty()) {
      std::filesystem::create_directories(c.report);
      json j = {{"ok", false}, {"error", r.error}, {"rms_px", nullptr}, {"views_used", 0}};
      j["rejected"] = json::array();
      for (const auto& v : r.views)
        j["rejected"].push_back({{"source", v.source}, {"frame", v.frame_index}, {"reason", v.rejected_reason},
                                 {"edge_width_px", v.edge_width_px}});
      WriteJson(c.report + "/summary.json", j);
    }
    return 1;
  }
  Rig rig;
  rig.cameras.push_back(r.camera);
  rig.world_frame = "camera frame (intrinsic calibration only)";
  rig.board = c.board.ToString();
  rig.rms_px = r.rms_px;
  {
    std::time_t t = std::time(nullptr);
    char buf[32];
    std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&t));
    rig.calibration_date = buf;
  }
  rig.provenance = "conetrack calib intrinsics from " + std::to_string(r.views_used) + " views";
  try {
    calib::SaveRig(rig, c.out);
  } catch (const std::exception& e) {
    return Fail(e.what());
  }
  const calib::Intrinsics& in = r.camera.intrinsics();
  std::printf("%s: %dx%d fx %.2f fy %.2f cx %.2f cy %.2f k1 %.4f k2 %.4f p1 %.5f p2 %.5f k3 %.4f\n", name.c_str(),
              r.camera.width(), r.camera.height(), in.fx, in.fy, in.cx, in.cy, in.distortion[0], in.distortion[1],
              in.distortion[2], in.distortion[3], in.distortion[4]);
  std::printf("rms %.3f px over %d views (coverage %.0f %%), written to %s\n", r.rms_px, r.views_used,
              100 * r.coverage_fraction, c.out.c_str());
  if (c.report.empty()) return 0;
  std::filesystem::create_directories(c.report);
  json j;
  j["ok"] = true;
  j["camera"] = name;
  j["board"] = c.board.ToString();
  j["rms_px"] = r.rms_px;
  j["views_used"] = r.views_used;
  j["views_offered"] = r.views.size();
  j["image_size"] = {r.camera.width(), r.camera.height()};
  j["intrinsics"] = {{"fx", in.fx}, {"fy", in.fy}, {"cx", in.cx}, {"cy", in.cy}, {"skew", in.skew},
                     {"distortion", std::vector<double>(in.distortion.begin(), in.distortion.end())}};
  j["coverage_fraction"] = r.coverage_fraction;
  j["coverage"] = {{"cols", r.coverage_cols}, {"rows", r.coverage_rows}, {"corners_per_cell", r.coverage}};
  j["views"] = json::array();
  j["rejected"] = json::array();
  int worst = -1, best_sample = -1;
  for (size_t k = 0; k < r.views.size(); ++k) {
    const auto& v = r.views[k];
    if (v.used) {
      j["views"].push_back({{"source", v.source}, {"frame", v.frame_index}, {"rms_px", v.rms_px},
                            {"corners", v.num_corners}});
      if (best_sample < 0 || v.num_corners > r.views[best_sample].num_corners) best_sample = static_cast<int>(k);
      if (worst < 0 || v.rms_px > r.views[worst].rms_px) worst = static_cast<int>(k);
    } else if (!v.rejected_reason.empty() && v.rejected_reason != "no board") {
      j["rejected"].push_back({{"source", v.source}, {"frame", v.frame_index}, {"reason", v.rejected_reason},
                               {"rms_px", v.rms_px}});
    }
  }
  int no_board = 0;
  for (const auto& v : r.views) no_board += v.rejected_reason == "no board";
  j["views_without_board"] = no_board;
  j["warnings"] = r.warnings;
  WriteJson(c.report + "/summary.json", j);
  // Reprojection pictures: the view with most corners and the worst view.
  for (int role = 0; role < 2; ++role) {
    const int k = role == 0 ? best_sample : worst;
    if (k < 0 || r.view_of_record[k] < 0 || (role == 1 && worst == best_sample)) continue;
    const int u = r.view_of_record[k];
    const cv::Mat img = src.Read(r.views[k].frame_index, r.views[k].source);
    if (img.empty()) continue;
    const cv::Mat pic = calib::DrawReprojection(img, r.camera, c.board, r.used_detections[u], r.cam_from_board[u],
                                                name + " frame " + std::to_string(r.views[k].frame_index));
    cv::imwrite(c.report + "/reprojection_" + name + (role == 1 ? "_worst" : "") + ".png", pic);
  }
  std::printf("report: %s/summary.json\n", c.report.c_str());
  return 0;
}

// ---------------------------------------------------------------- extrinsics

int RunExtrinsics(int argc, char** argv) {
  Common c;
  std::vector<std::string> intrinsics_files, videos;
  std::string align_to, error;
  calib::ExtrinsicOptions opt;
  std::vector<std::string>* list = nullptr;
  for (int i = 2; i < argc; ++i) {
    if (!IsOption(argv[i])) {
      if (!list) return Fail(std::string("unexpected argument '") + argv[i] + "'");
      list->push_back(argv[i]);
      continue;
    }
    list = nullptr;
    bool consumed = false;
    if (!ParseCommon(argc, argv, i, &c, &consumed, &error)) return Fail(error);
    if (consumed) continue;
    const std::string a = argv[i];
    auto need = [&]() -> const char* { return i + 1 < argc ? argv[++i] : nullptr; };
    if (a == "--intrinsics") {
      list = &intrinsics_files;
    } else if (a == "--video") {
      list = &videos;
    } else if (a == "--world-frame" || a == "--origin-corner") {
      const char* v = need();
      int n = 0;
      if (!v || !ParseInt(a.c_str(), v, &n, &error)) return Fail(v ? error : a + " needs a value");
      (a == "--world-frame" ? opt.world_frame_index : opt.origin_corner) = n;
    } else if (a == "--no-z-up") {
      opt.z_up = false;
    } else if (a == "--refine-intrinsics") {
      opt.refine_intrinsics = true;
    } else if (a == "--align-to") {
      const char* v = need();
      if (!v) return Fail("--align-to needs a rig file");
      align_to = v;
    } else if (a == "--help" || a == "-h") {
      std::fputs(kUsage, stdout);
      return 0;
    } else {
      return Fail("unknown option " + a + " for `calib extrinsics`");
    }
  }
  if (c.board_spec.empty()) return Fail("extrinsics: --board SPEC is required (e.g. checkerboard:8x6:115)");
  if (c.out.empty()) return Fail("extrinsics: --out RIG is required");
  if (videos.size() < 2) return Fail("extrinsics: give at least two --video files (one per camera)");
  // Intrinsics: one file per camera, or one rig file with one camera per video.
  Rig in_rig;
  try {
    in_rig = calib::LoadRig(intrinsics_files);
  } catch (const std::exception& e) {
    return Fail(intrinsics_files.empty() ? "extrinsics: --intrinsics FILE... is required" : e.what());
  }
  if (in_rig.cameras.size() != videos.size())
    return Fail("extrinsics: " + std::to_string(in_rig.cameras.size()) + " cameras in --intrinsics but " +
                std::to_string(videos.size()) + " videos; give one camera per video, in the same order");
  std::unique_ptr<Rig> reference;
  if (!align_to.empty()) {
    try {
      reference = std::make_unique<Rig>(calib::LoadRig(align_to));
    } catch (const std::exception& e) {
      return Fail(e.what());
    }
    opt.reference = reference.get();
  }
  const int nc = static_cast<int>(videos.size());
  calib::DetectOptions dopt;
  dopt.sector_only = c.sector;
  std::vector<std::vector<BoardDetection>> dets(nc);
  for (int k = 0; k < nc; ++k) {
    const Camera& cam = in_rig.cameras[k];
    FrameSource src({}, videos[k], c.every, c.max_frames);
    if (!src.Open(&error)) return Fail(cam.name() + ": " + error);
    cv::Mat grey;
    int index = 0, frames = 0;
    std::string source;
    while (src.Next(&grey, &index, &source, &error)) {
      if (grey.cols != cam.width() || grey.rows != cam.height())
        return Fail(videos[k] + ": frames are " + std::to_string(grey.cols) + "x" + std::to_string(grey.rows) +
                    " but the intrinsics of " + cam.name() + " are for " + std::to_string(cam.width()) + "x" +
                    std::to_string(cam.height()) + " (wrong --intrinsics order?)");
      ++frames;
      auto det = calib::DetectBoard(grey, c.board, dopt);
      if (det) {
        det->frame_index = index;
        det->source = videos[k];
        dets[k].push_back(*det);
      }
      Progress(c, cam.name() + ": frame " + std::to_string(index + 1) + "/" + std::to_string(src.total()) +
                      ", board in " + std::to_string(dets[k].size()));
    }
    Progress(c, cam.name() + ": " + std::to_string(frames) + " frames, board in " + std::to_string(dets[k].size()),
             true);
    if (dets[k].empty())
      std::fprintf(stderr, "warning: %s: the board %s was not detected in %s\n", cam.name().c_str(),
                   c.board.ToString().c_str(), videos[k].c_str());
  }
  opt.progress = [&](const std::string& m) { Progress(c, m, true); };
  calib::ExtrinsicResult r = calib::CalibrateExtrinsics(in_rig.cameras, c.board, dets, opt);
  for (const auto& w : r.warnings) std::fprintf(stderr, "warning: %s\n", w.c_str());
  if (!r.ok) {
    std::fprintf(stderr, "conetrack calib extrinsics: %s\n", r.error.c_str());
    return 1;
  }
  calib::AlignmentReport align;
  if (reference) {
    if (!calib::AlignRigToReference(&r.rig, *reference, false, &align, &error))
      return Fail("--align-to " + align_to + ": " + error);
    for (auto& T : r.world_from_board) T = align.ref_from_rig * T;
    std::printf("aligned to %s on %zu cameras: centre residual %.1f mm RMS\n", align_to.c_str(), align.common.size(),
                1000 * align.rms_center_m);
  }
  {
    std::time_t t = std::time(nullptr);
    char buf[32];
    std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&t));
    r.rig.calibration_date = buf;
  }
  r.rig.provenance = "conetrack calib extrinsics, " + std::to_string(r.views.size()) + " views, " +
                     std::to_string(r.board_frames.size()) + " board poses";
  try {
    calib::SaveRig(r.rig, c.out);
  } catch (const std::exception& e) {
    return Fail(e.what());
  }
  std::printf("rms %.3f px (before bundle adjustment %.3f px), %d iterations, written to %s\n", r.rms_px,
              r.initial_rms_px, r.iterations, c.out.c_str());
  for (int k = 0; k < nc; ++k) {
    const int ri = r.rig_index[k];
    if (ri < 0) {
      std::printf("  %-8s NOT CALIBRATED\n", in_rig.cameras[k].name().c_str());
      continue;
    }
    const Eigen::Vector3d C = r.rig.cameras[ri].center_in_world();
    std::printf("  %-8s centre (%.3f, %.3f, %.3f) m  rms %.3f px  views %d\n", r.rig.cameras[ri].name().c_str(), C.x(),
                C.y(), C.z(), r.camera_rms_px[k], r.camera_views[k]);
  }
  if (c.report.empty()) return 0;
  std::filesystem::create_directories(c.report);
  json j;
  j["board"] = c.board.ToString();
  j["rms_px"] = r.rms_px;
  j["initial_rms_px"] = r.initial_rms_px;
  j["iterations"] = r.iterations;
  j["world_frame"] = r.rig.world_frame;
  j["world_frame_index"] = r.world_frame_index;
  if (reference) j["aligned_to"] = {{"rig", align_to}, {"rms_center_m", align.rms_center_m}};
  j["cameras"] = json::array();
  for (int k = 0; k < nc; ++k) {
    json cj = {{"name", in_rig.cameras[k].name()}, {"video", videos[k]}, {"detections", dets[k].size()}};
    const int ri = r.rig_index[k];
    if (ri >= 0) {
      cj["center_m"] = Vec(r.rig.cameras[ri].center_in_world());
      cj["rms_px"] = r.camera_rms_px[k];
      cj["views"] = r.camera_views[k];
    } else {
      cj["center_m"] = nullptr;
      cj["calibrated"] = false;
    }
    j["cameras"].push_back(cj);
  }
  j["views"] = json::array();
  for (const auto& v : r.views)
    j["views"].push_back({{"camera", in_rig.cameras[v.camera].name()}, {"frame", v.frame}, {"rms_px", v.rms_px},
                          {"corners", v.num_corners}, {"symmetry", v.symmetry}});
  j["disconnected"] = r.disconnected;
  j["warnings"] = r.warnings;
  WriteJson(c.report + "/summary.json", j);
  cv::imwrite(c.report + "/layout.png", calib::DrawRigLayout(r.rig, c.board, r.world_from_board));
  // One reprojection picture per camera: its view with the most corners.
  const auto syms = calib::BoardSymmetries(c.board);
  for (int k = 0; k < nc; ++k) {
    const int ri = r.rig_index[k];
    if (ri < 0) continue;
    const calib::ExtrinsicViewError* best = nullptr;
    for (const auto& v : r.views)
      if (v.camera == k && (!best || v.num_corners > best->num_corners)) best = &v;
    if (!best) continue;
    const BoardDetection* det = nullptr;
    for (const auto& d : dets[k])
      if (d.frame_index == best->frame) det = &d;
    size_t b = 0;
    while (b < r.board_frames.size() && r.board_frames[b] != best->frame) ++b;
    if (!det || b == r.board_frames.size()) continue;
    BoardDetection relabelled = *det;
    for (auto& id : relabelled.ids) id = syms[best->symmetry].perm[id];
    FrameSource src({}, videos[k], 1, 0);
    const cv::Mat img = src.Read(best->frame, videos[k]);
    if (img.empty()) continue;
    const Camera& cam = r.rig.cameras[ri];
    const cv::Mat pic = calib::DrawReprojection(img, cam, c.board, relabelled,
                                                cam.cam_from_world() * r.world_from_board[b],
                                                cam.name() + " frame " + std::to_string(best->frame));
    cv::imwrite(c.report + "/reprojection_" + cam.name() + ".png", pic);
  }
  std::printf("report: %s/summary.json, layout.png, reprojection_*.png\n", c.report.c_str());
  return 0;
}

// ---------------------------------------------------------------- convert, check

int RunConvert(int argc, char** argv) {
  std::vector<std::string> files;
  for (int i = 2; i < argc; ++i) files.push_back(argv[i]);
  if (files.size() < 2) return Fail("convert: usage `conetrack calib convert IN... OUT`");
  const std::string out = files.back();
  files.pop_back();
  try {
    const Rig rig = calib::LoadRig(files);
    if (std::filesystem::is_directory(out)) {
      for (const auto& p : calib::SaveRigAsOpenCvFolders(rig, out)) std::printf("wrote %s\n", p.c_str());
    } else {
      calib::SaveRig(rig, out);
      std::printf("wrote %s (%zu cameras)\n", out.c_str(), rig.cameras.size());
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "conetrack calib convert: %s\n", e.what());
    return 1;
  }
  return 0;
}

double AngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::acos(std::clamp(a.normalized().dot(b.normalized()), -1.0, 1.0)) * 180 / M_PI;
}

int RunCheck(int argc, char** argv) {
  std::vector<std::string> files;
  for (int i = 2; i < argc; ++i) files.push_back(argv[i]);
  if (files.empty()) return Fail("check: usage `conetrack calib check RIG...`");
  Rig rig;
  try {
    rig = calib::LoadRig(files);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "conetrack calib check: %s\n", e.what());
    return 1;
  }
  std::printf("%zu camera(s); world frame: %s\n", rig.cameras.size(), rig.world_frame.c_str());
  if (!rig.board.empty() || rig.rms_px >= 0 || !rig.calibration_date.empty())
    std::printf("provenance: date %s, board %s, rms %.3f px\n", rig.calibration_date.c_str(), rig.board.c_str(),
                rig.rms_px);
  std::printf("%-8s %9s %9s %9s %8s %8s %8s %8s  %-28s %-22s %s\n", "camera", "size", "fx", "fy", "cx", "cy", "hfov",
              "vfov", "centre (m)", "optical axis", "k1");
  for (const Camera& cam : rig.cameras) {
    const auto& in = cam.intrinsics();
    // Field of view through the undistorted rays at the image edges.
    auto angle_between = [&](Eigen::Vector2d a, Eigen::Vector2d b) {
      const Eigen::Vector2d na = cam.PixelToNormalized(a), nb = cam.PixelToNormalized(b);
      return AngleDeg(Eigen::Vector3d(na.x(), na.y(), 1), Eigen::Vector3d(nb.x(), nb.y(), 1));
    };
    const double hfov = angle_between({-0.5, in.cy}, {cam.width() - 0.5, in.cy});
    const double vfov = angle_between({in.cx, -0.5}, {in.cx, cam.height() - 0.5});
    const Eigen::Vector3d C = cam.center_in_world(), z = cam.optical_axis_in_world();
    char size[32], centre[64], axis[64];
    std::snprintf(size, sizeof size, "%dx%d", cam.width(), cam.height());
    std::snprintf(centre, sizeof centre, "(%.3f, %.3f, %.3f)", C.x(), C.y(), C.z());
    std::snprintf(axis, sizeof axis, "(%.2f, %.2f, %.2f)", z.x(), z.y(), z.z());
    std::printf("%-8s %9s %9.2f %9.2f %8.2f %8.2f %7.1f° %7.1f°  %-28s %-22s %.4f\n", cam.name().c_str(), size, in.fx,
                in.fy, in.cx, in.cy, hfov, vfov, centre, axis, in.distortion[0]);
  }
  if (rig.cameras.size() >= 2) {
    std::printf("baselines (m) / angles between optical axes (deg):\n");
    for (size_t a = 0; a < rig.cameras.size(); ++a)
      for (size_t b = a + 1; b < rig.cameras.size(); ++b)
        std::printf("  %s-%s: %.3f m, %.1f°\n", rig.cameras[a].name().c_str(), rig.cameras[b].name().c_str(),
                    (rig.cameras[a].center_in_world() - rig.cameras[b].center_in_world()).norm(),
                    AngleDeg(rig.cameras[a].optical_axis_in_world(), rig.cameras[b].optical_axis_in_world()));
  }
  std::string error;
  if (!calib::ValidateRig(rig, &error)) {
    std::printf("INVALID: %s\n", error.c_str());
    return 1;
  }
  const auto warnings = calib::RigWarnings(rig);
  for (const auto& w : warnings) std::printf("warning: %s\n", w.c_str());
  std::printf("%s\n", warnings.empty() ? "ok: no warnings" : "ok with warnings");
  return 0;
}

int RunCalib(int argc, char** argv) {
  if (argc < 2 || !std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h") || !std::strcmp(argv[1], "help")) {
    std::fputs(kUsage, argc < 2 ? stderr : stdout);
    return argc < 2 ? 2 : 0;
  }
  const std::string sub = argv[1];
  try {
    if (sub == "intrinsics") return RunIntrinsics(argc, argv);
    if (sub == "extrinsics") return RunExtrinsics(argc, argv);
    if (sub == "convert") return RunConvert(argc, argv);
    if (sub == "check") return RunCheck(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "conetrack calib %s: %s\n", sub.c_str(), e.what());
    return 1;
  }
  return Fail("unknown sub-command '" + sub + "' (intrinsics, extrinsics, convert, check)");
}

}  // namespace

CONETRACK_COMMAND("calib", "calibrate cameras (intrinsics, extrinsics), convert and check rig files", RunCalib);
