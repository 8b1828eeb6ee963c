// bench_silhouette: speed and quality of the silhouette stage
// (tracker/silhouette.h) against OpenCV's MOG2 background subtractor.
//
//   bench_silhouette [--data DIR] [--dump DIR] [--frames N]
//
// 1. Speed: ms per 800x600 frame (grey and colour) for BackgroundModel::Segment
//    and for MOG2 (apply with learning rate 0 after learning, plus the same
//    clean-up), on Utrecht frames resized to 800x600 when the data is there,
//    else on a synthetic scene.
// 2. Quality on a synthetic rendered scene: IoU against the exact mask of the
//    body model (tracker/render.h), grey images with a textured background, a
//    soft cast shadow and a global illumination change.
// 3. Utrecht (DIR = $CONETRACK_DATA/utrecht by default): mask area and blob
//    count per camera; with --dump, side-by-side PNGs (image, ours, MOG2) to
//    look at.
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/background_segm.hpp>
#include <opencv2/videoio.hpp>

#include "calib/synthetic_rig.h"
#include "tracker/body_model.h"
#include "tracker/kinematics.h"
#include "tracker/render.h"
#include "tracker/silhouette.h"

using namespace conetrack;
using tracker::BackgroundModel;
using tracker::SilhouetteOptions;

namespace {

double NowMs() {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

cv::Ptr<cv::BackgroundSubtractorMOG2> LearnMog2(const std::vector<cv::Mat>& bg) {
  auto mog = cv::createBackgroundSubtractorMOG2(static_cast<int>(bg.size()), 16, /*detectShadows=*/true);
  cv::Mat fg;
  for (const cv::Mat& f : bg) mog->apply(f, fg, -1);
  return mog;
}

// MOG2's mask (127 = shadow) -> binary, then the same clean-up as ours.
void Mog2Segment(cv::BackgroundSubtractorMOG2* mog, const cv::Mat& img, const SilhouetteOptions& o, cv::Mat* mask) {
  cv::Mat fg;
  mog->apply(img, fg, 0.0);
  cv::Mat raw = fg == 255;
  tracker::CleanSilhouette(raw, o, mask);
}

cv::Mat Textured(cv::Size size, int channels, uint32_t seed) {
  cv::RNG rng(seed);
  cv::Mat coarse(size / 10, CV_32FC(channels));
  rng.fill(coarse, cv::RNG::UNIFORM, cv::Scalar::all(60), cv::Scalar::all(180));
  cv::Mat up;
  cv::resize(coarse, up, size, 0, 0, cv::INTER_CUBIC);
  cv::Mat fine(size, CV_32FC(channels));
  rng.fill(fine, cv::RNG::NORMAL, cv::Scalar::all(0), cv::Scalar::all(10));
  cv::GaussianBlur(fine, fine, cv::Size(3, 3), 0.8);
  cv::Mat out;
  cv::Mat(up + fine).convertTo(out, CV_8U);
  return out;
}

cv::Mat Noisy(const cv::Mat& img, double sigma, cv::RNG* rng) {
  cv::Mat f, n(img.size(), CV_32FC(img.channels()));
  img.convertTo(f, CV_32F);
  rng->fill(n, cv::RNG::NORMAL, cv::Scalar::all(0), cv::Scalar::all(sigma));
  cv::Mat out;
  cv::Mat(f + n).convertTo(out, img.type());
  return out;
}

struct Timing {
  double ours_ms = 0, mog2_ms = 0;
};

Timing TimeBoth(const std::vector<cv::Mat>& bg, const std::vector<cv::Mat>& frames) {
  Timing t;
  BackgroundModel model;
  model.Learn(bg);
  auto mog = LearnMog2(bg);
  cv::Mat mask;
  for (int pass = 0; pass < 2; ++pass) {  // first pass warms caches
    double t0 = NowMs();
    for (const cv::Mat& f : frames) model.Segment(f, &mask);
    double t1 = NowMs();
    for (const cv::Mat& f : frames) Mog2Segment(mog.get(), f, model.options(), &mask);
    double t2 = NowMs();
    t.ours_ms = (t1 - t0) / frames.size();
    t.mog2_ms = (t2 - t1) / frames.size();
  }
  return t;
}

}  // namespace

int main(int argc, char** argv) {
  std::string data;
  if (const char* d = std::getenv("CONETRACK_DATA")) data = std::string(d) + "/utrecht";
  std::string dump;
  int frames_n = 40;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--data" && i + 1 < argc) data = argv[++i];
    else if (a == "--dump" && i + 1 < argc) dump = argv[++i];
    else if (a == "--frames" && i + 1 < argc) frames_n = std::atoi(argv[++i]);
    else {
      std::printf("usage: bench_silhouette [--data UTRECHT_DIR] [--dump OUT_DIR] [--frames N]\n");
      return a == "--help" ? 0 : 2;
    }
  }
  const bool have_data = !data.empty() && std::filesystem::exists(data + "/cam1/video.avi");
  if (!dump.empty()) std::filesystem::create_directories(dump);

  // ---- 1. Quality on a rendered synthetic scene (grey, 800x600). ----
  {
    const calib::Rig rig = calib::MakeRingRig();
    const tracker::BodyModel model = tracker::BodyModel::DefaultAdult();
    tracker::Pose pose = tracker::Pose::Zero(model);
    tracker::KinematicsData fk(model);
    std::printf("synthetic rendered scene (%zu cameras, 800x600 grey, textured bg, soft shadow, gain 0.85):\n",
                rig.cameras.size());
    double sum_ours = 0, sum_mog = 0;
    double t_ours = 0, t_mog = 0;
    int n = 0;
    for (size_t c = 0; c < rig.cameras.size(); ++c) {
      const calib::Camera& cam = rig.cameras[c];
      const cv::Size size(cam.width(), cam.height());
      const cv::Mat bg = Textured(size, 1, 11 + c);
      cv::RNG rng(5 + c);
      std::vector<cv::Mat> learn;
      for (int i = 0; i < 30; ++i) learn.push_back(Noisy(bg, 2.0, &rng));
      BackgroundModel ours;
      ours.Learn(learn);
      auto mog = LearnMog2(learn);
      for (int f = 0; f < 5; ++f) {
        pose.joint_angles_rad.setZero();
        pose.root_translation_m = Eigen::Vector3d(0.1 * f - 0.2, 0.05 * f, 0.0);
        if (model.DofIndex("r_upperarm.abd") >= 0) pose.joint_angles_rad[model.DofIndex("r_upperarm.abd")] = -0.3 * f;
        tracker::ForwardKinematics(model, pose, &fk);
        cv::Mat truth, labels;
        tracker::RenderSilhouette(model, fk, cam, &truth);
        tracker::RenderPartLabels(model, fk, cam, &labels);
        // Shading per part, a shadow: the truth mask shifted and blurred, darkening by 0.55.
        cv::Mat shadow_src = cv::Mat::zeros(size, CV_32F);
        truth.convertTo(shadow_src, CV_32F, 1.0 / 255);
        cv::Mat shifted;
        cv::warpAffine(shadow_src, shifted, cv::Matx23d(1, 0, 40, 0, 1, 12), size);
        cv::GaussianBlur(shifted, shifted, cv::Size(0, 0), 6);
        cv::Mat img;
        bg.convertTo(img, CV_32F);
        img = img.mul(1.0 - 0.45 * shifted) * 0.85;
        for (int y = 0; y < size.height; ++y)
          for (int x = 0; x < size.width; ++x) {
            const int l = labels.at<uint8_t>(y, x);
            if (l) img.at<float>(y, x) = 40.f + 9.f * (l % 12) + 0.05f * ((x + 2 * y) % 40);
          }
        cv::Mat img8;
        img.convertTo(img8, CV_8U);
        img8 = Noisy(img8, 2.0, &rng);
        cv::Mat m1, m2;
        double t0 = NowMs();
        ours.Segment(img8, &m1);
        double t1 = NowMs();
        Mog2Segment(mog.get(), img8, ours.options(), &m2);
        double t2 = NowMs();
        t_ours += t1 - t0;
        t_mog += t2 - t1;
        sum_ours += tracker::MaskIoU(m1, truth);
        sum_mog += tracker::MaskIoU(m2, truth);
        ++n;
        if (!dump.empty() && c == 0 && f == 2) {
          cv::Mat row;
          cv::hconcat(std::vector<cv::Mat>{img8, m1, m2}, row);
          cv::imwrite(dump + "/synthetic_cam0.png", row);
        }
      }
    }
    std::printf("  mean IoU vs exact mask: ours %.4f   MOG2 %.4f   (%d images)\n", sum_ours / n, sum_mog / n, n);
    std::printf("  ms per frame:           ours %.2f   MOG2 %.2f\n", t_ours / n, t_mog / n);
  }

  // ---- 2. Speed at 800x600 and Utrecht quality. ----
  if (!have_data) {
    std::printf("utrecht data not found (--data or CONETRACK_DATA): speed on synthetic frames only\n");
    std::vector<cv::Mat> bg, frames;
    cv::RNG rng(1);
    const cv::Mat base = Textured(cv::Size(800, 600), 3, 3);
    for (int i = 0; i < 30; ++i) bg.push_back(Noisy(base, 2, &rng));
    for (int i = 0; i < frames_n; ++i) frames.push_back(Noisy(base, 2, &rng));
    Timing tc = TimeBoth(bg, frames);
    for (auto& f : bg) cv::cvtColor(f, f, cv::COLOR_BGR2GRAY);
    for (auto& f : frames) cv::cvtColor(f, f, cv::COLOR_BGR2GRAY);
    Timing tg = TimeBoth(bg, frames);
    std::printf("speed 800x600: colour ours %.2f ms MOG2 %.2f ms | grey ours %.2f ms MOG2 %.2f ms\n", tc.ours_ms,
                tc.mog2_ms, tg.ours_ms, tg.mog2_ms);
    return 0;
  }
  double sc_ours = 0, sc_mog = 0, sg_ours = 0, sg_mog = 0;
  for (int cam = 1; cam <= 4; ++cam) {
    const std::string cdir = data + "/cam" + std::to_string(cam);
    cv::VideoCapture bgv(cdir + "/background.avi"), v(cdir + "/video.avi");
    std::vector<cv::Mat> bg, frames;
    cv::Mat f;
    while (bgv.read(f)) bg.push_back(f.clone());
    for (int i = 0; i < frames_n && v.read(f); ++i) frames.push_back(f.clone());
    if (bg.empty() || frames.empty()) {
      std::fprintf(stderr, "%s: cannot read background.avi / video.avi\n", cdir.c_str());
      return 1;
    }
    // Quality at native size.
    BackgroundModel ours;
    ours.Learn(bg);
    auto mog = LearnMog2(bg);
    double area_ours = 0, area_mog = 0;
    int blobs_ours = 0, blobs_mog = 0;
    double agree = 0;
    for (size_t i = 0; i < frames.size(); ++i) {
      cv::Mat m1, m2;
      ours.Segment(frames[i], &m1);
      Mog2Segment(mog.get(), frames[i], ours.options(), &m2);
      area_ours += cv::countNonZero(m1);
      area_mog += cv::countNonZero(m2);
      blobs_ours += tracker::CountBlobs(m1, 50);
      blobs_mog += tracker::CountBlobs(m2, 50);
      agree += tracker::MaskIoU(m1, m2);
      if (!dump.empty() && (i == 0 || i + 1 == frames.size())) {
        cv::Mat c1, c2, raw, row;
        cv::Mat classes;
        ours.Segment(frames[i], &m1, &classes);
        cv::cvtColor(m1, c1, cv::COLOR_GRAY2BGR);
        cv::cvtColor(m2, c2, cv::COLOR_GRAY2BGR);
        cv::cvtColor(classes, raw, cv::COLOR_GRAY2BGR);
        cv::hconcat(std::vector<cv::Mat>{frames[i], raw, c1, c2}, row);
        cv::imwrite(dump + "/utrecht_cam" + std::to_string(cam) + "_f" + std::to_string(i) + ".png", row);
      }
    }
    const double n = frames.size();
    std::printf("utrecht cam%d (%dx%d colour, %zu bg frames, %d frames): area ours %.1f%% MOG2 %.1f%% | "
                "blobs/frame ours %.2f MOG2 %.2f | IoU(ours, MOG2) %.3f\n",
                cam, frames[0].cols, frames[0].rows, bg.size(), static_cast<int>(n),
                100 * area_ours / n / frames[0].total(), 100 * area_mog / n / frames[0].total(), blobs_ours / n,
                blobs_mog / n, agree / n);
    // Speed at 800x600.
    for (auto& b : bg) cv::resize(b, b, cv::Size(800, 600));
    for (auto& x : frames) cv::resize(x, x, cv::Size(800, 600));
    Timing tc = TimeBoth(bg, frames);
    for (auto& b : bg) cv::cvtColor(b, b, cv::COLOR_BGR2GRAY);
    for (auto& x : frames) cv::cvtColor(x, x, cv::COLOR_BGR2GRAY);
    Timing tg = TimeBoth(bg, frames);
    sc_ours += tc.ours_ms / 4;
    sc_mog += tc.mog2_ms / 4;
    sg_ours += tg.ours_ms / 4;
    sg_mog += tg.mog2_ms / 4;
  }
  std::printf("speed, ms per 800x600 frame (utrecht resized, incl. clean-up): colour ours %.2f MOG2 %.2f | "
              "grey ours %.2f MOG2 %.2f\n",
              sc_ours, sc_mog, sg_ours, sg_mog);
  return 0;
}
