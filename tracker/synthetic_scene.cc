#include "tracker/synthetic_scene.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <random>
#include <stdexcept>

#include "tracker/render.h"

namespace conetrack::tracker {
namespace {

enum Purpose : std::uint64_t { kShape = 1, kCalib, kBackground, kGrey, kJitter, kHoles, kSensor };

// A smooth random field in [-1, 1] (cubic upsampling of a random grid).
cv::Mat SmoothNoise(int rows, int cols, double wavelength_px, std::mt19937_64* rng) {
  const int gr = std::max(2, static_cast<int>(std::ceil(rows / wavelength_px)) + 2);
  const int gc = std::max(2, static_cast<int>(std::ceil(cols / wavelength_px)) + 2);
  cv::Mat grid(gr, gc, CV_32F);
  std::uniform_real_distribution<float> U(-1.f, 1.f);
  for (int r = 0; r < gr; ++r)
    for (int c = 0; c < gc; ++c) grid.at<float>(r, c) = U(*rng);
  cv::Mat big;
  cv::resize(grid, big, cv::Size(static_cast<int>(gc * wavelength_px), static_cast<int>(gr * wavelength_px)), 0, 0,
             cv::INTER_CUBIC);
  // Cubic interpolation overshoots the grid's range a little: clamp, so that
  // the amplitude of every knob is a true bound.
  cv::Mat out = big(cv::Rect(0, 0, cols, rows)).clone();
  cv::min(out, 1.0, out);
  cv::max(out, -1.0, out);
  return out;
}

}  // namespace

std::uint64_t SceneHash(std::uint64_t a, std::uint64_t b, std::uint64_t c, std::uint64_t d) {
  std::uint64_t h = 0x9E3779B97F4A7C15ull;
  for (std::uint64_t v : {a, b, c, d}) {
    h ^= v + 0x9E3779B97F4A7C15ull + (h << 6) + (h >> 2);
    h += 0x9E3779B97F4A7C15ull;
    h = (h ^ (h >> 30)) * 0xBF58476D1CE4E5B9ull;
    h = (h ^ (h >> 27)) * 0x94D049BB133111EBull;
    h ^= h >> 31;
  }
  return h;
}

bool SyntheticSceneOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = m;
    return false;
  };
  if (!(shape_mismatch >= 0 && shape_mismatch < 0.5)) return fail("shape_mismatch must be in [0, 0.5)");
  if (!(noise.boundary_jitter_px >= 0 && noise.boundary_jitter_px <= 20)) return fail("boundary_jitter_px must be in [0, 20]");
  if (!(noise.jitter_wavelength_px >= 2)) return fail("jitter_wavelength_px must be >= 2");
  if (noise.holes_per_view < 0 || noise.holes_per_view > 100) return fail("holes_per_view must be in [0, 100]");
  if (noise.blobs_per_view < 0 || noise.blobs_per_view > 100) return fail("blobs_per_view must be in [0, 100]");
  if (!(noise.hole_radius_px > 0 && noise.blob_radius_px > 0)) return fail("hole and blob radii must be positive");
  if (!(calibration_error.rotation_deg >= 0 && calibration_error.rotation_deg <= 10))
    return fail("calibration_error.rotation_deg must be in [0, 10]");
  if (!(calibration_error.translation_mm >= 0 && calibration_error.translation_mm <= 500))
    return fail("calibration_error.translation_mm must be in [0, 500]");
  if (!(calibration_error.focal_percent >= 0 && calibration_error.focal_percent <= 20))
    return fail("calibration_error.focal_percent must be in [0, 20]");
  if (!(image_noise_sigma >= 0 && image_noise_sigma <= 50)) return fail("image_noise_sigma must be in [0, 50]");
  return true;
}

SyntheticScene::SyntheticScene(const BodyModel& tracking_model, const calib::Rig& rig,
                               const SyntheticSceneOptions& options)
    : tracking_model_(tracking_model), render_model_(tracking_model), true_rig_(rig), tracker_rig_(rig),
      options_(options) {
  std::string error;
  if (!options.IsValid(&error)) throw std::invalid_argument("synthetic scene options: " + error);
  if (rig.cameras.empty()) throw std::invalid_argument("synthetic scene: the rig has no camera");

  // Shape mismatch of the rendered body.
  std::mt19937_64 shape_rng(SceneHash(options.seed, kShape));
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  part_scales_.assign(tracking_model.num_parts(), {1.0, 1.0});
  if (options.shape_mismatch > 0) {
    for (int p = 0; p < tracking_model.num_parts(); ++p) {
      const double ls = 1.0 + options.shape_mismatch * U(shape_rng);
      const double rs = 1.0 + options.shape_mismatch * U(shape_rng);
      part_scales_[p] = {ls, rs};
    }
    if (options.shape_mismatch_symmetric)
      for (int p = 0; p < tracking_model.num_parts(); ++p)
        if (tracking_model.parts()[p].name.rfind("l_", 0) == 0)
          part_scales_[p] = part_scales_[tracking_model.MirrorPart(p)];
    for (int p = 0; p < tracking_model.num_parts(); ++p)
      render_model_ = render_model_.WithPartScale(p, part_scales_[p].first, part_scales_[p].second);
  }

  // Calibration error of the rig handed to the tracker.
  const auto& ce = options.calibration_error;
  if (ce.Any()) {
    std::normal_distribution<double> N(0.0, 1.0);
    for (size_t i = 0; i < tracker_rig_.cameras.size(); ++i) {
      std::mt19937_64 rng(SceneHash(options.seed, kCalib, i));
      const calib::Camera& cam = rig.cameras[i];
      Eigen::Vector3d axis(N(rng), N(rng), N(rng));
      axis.normalize();
      const double angle = ce.rotation_deg * M_PI / 180.0 * N(rng);
      Eigen::Isometry3d world_from_cam = cam.world_from_cam();
      world_from_cam.linear() = Eigen::AngleAxisd(angle, axis).toRotationMatrix() * world_from_cam.linear();
      world_from_cam.translation() += 1e-3 * ce.translation_mm * Eigen::Vector3d(N(rng), N(rng), N(rng));
      calib::Intrinsics in = cam.intrinsics();
      const double fs = 1.0 + 0.01 * ce.focal_percent * N(rng);
      in.fx *= fs;
      in.fy *= fs;
      tracker_rig_.cameras[i] = calib::Camera(cam.name(), cam.width(), cam.height(), in, world_from_cam.inverse());
    }
    tracker_rig_.provenance = rig.provenance + " (with synthetic calibration error)";
  }

  // Textured backgrounds: smooth noise at three scales plus a few rectangles.
  for (int c = 0; c < num_cameras(); ++c) {
    const calib::Camera& cam = rig.cameras[c];
    std::mt19937_64 rng(SceneHash(options.seed, kBackground, c));
    cv::Mat f(cam.height(), cam.width(), CV_32F, cv::Scalar(120.f));
    f += 45.0 * SmoothNoise(cam.height(), cam.width(), 96, &rng);
    f += 20.0 * SmoothNoise(cam.height(), cam.width(), 24, &rng);
    f += 8.0 * SmoothNoise(cam.height(), cam.width(), 5, &rng);
    std::uniform_int_distribution<int> X(0, cam.width() - 1), Y(0, cam.height() - 1), G(40, 230), S(20, 140);
    for (int k = 0; k < 8; ++k) {
      const cv::Rect r(X(rng), Y(rng), S(rng), S(rng));
      cv::rectangle(f, r, cv::Scalar(G(rng)), cv::FILLED);
    }
    cv::Mat bg;
    f.convertTo(bg, CV_8U);
    backgrounds_.push_back(bg);
  }

  // Grey levels of the parts: skin for head and hands, shirt, trousers, shoes.
  std::mt19937_64 grey_rng(SceneHash(options.seed, kGrey));
  std::uniform_int_distribution<int> V(-8, 8);
  for (const auto& p : tracking_model.parts()) {
    int g = 75;  // shirt
    const std::string& n = p.name;
    if (n == "head" || n.find("hand") != std::string::npos || n == "neck") g = 185;
    else if (n.find("thigh") != std::string::npos || n.find("shin") != std::string::npos || n == "pelvis") g = 45;
    else if (n.find("foot") != std::string::npos) g = 25;
    part_grey_.push_back(static_cast<unsigned char>(std::clamp(g + V(grey_rng), 0, 255)));
  }
}

void SyntheticScene::AddSilhouetteNoise(int cam, int frame_index, cv::Mat* mask) const {
  const auto& nz = options_.noise;
  if (!nz.Any()) return;
  cv::Rect box = cv::boundingRect(*mask);
  if (box.area() == 0) return;
  const int margin = static_cast<int>(std::ceil(nz.boundary_jitter_px + 3 * nz.blob_radius_px)) + 20;
  box.x -= margin;
  box.y -= margin;
  box.width += 2 * margin;
  box.height += 2 * margin;
  box &= cv::Rect(0, 0, mask->cols, mask->rows);
  cv::Mat roi = (*mask)(box);

  if (nz.boundary_jitter_px > 0) {
    std::mt19937_64 rng(SceneHash(options_.seed, kJitter, cam, frame_index));
    cv::Mat inside, outside, inv;
    cv::distanceTransform(roi, inside, cv::DIST_L2, cv::DIST_MASK_PRECISE);
    cv::bitwise_not(roi, inv);
    cv::distanceTransform(inv, outside, cv::DIST_L2, cv::DIST_MASK_PRECISE);
    // Signed distance of each pixel centre to the outline (inside > 0), with
    // the half-pixel offset of a discrete boundary, then a smooth displacement.
    cv::Mat field = SmoothNoise(roi.rows, roi.cols, nz.jitter_wavelength_px, &rng);
    for (int r = 0; r < roi.rows; ++r) {
      unsigned char* m = roi.ptr<unsigned char>(r);
      const float* di = inside.ptr<float>(r);
      const float* dout = outside.ptr<float>(r);
      const float* n = field.ptr<float>(r);
      for (int c = 0; c < roi.cols; ++c) {
        const float sd = m[c] ? di[c] - 0.5f : -(dout[c] - 0.5f);
        m[c] = (sd + static_cast<float>(nz.boundary_jitter_px) * n[c] > 0.f) ? 255 : 0;
      }
    }
  }
  std::mt19937_64 rng(SceneHash(options_.seed, kHoles, cam, frame_index));
  std::uniform_real_distribution<double> U(0.0, 1.0);
  if (nz.holes_per_view > 0) {
    std::vector<cv::Point> body;
    cv::findNonZero(roi, body);
    for (int k = 0; k < nz.holes_per_view && !body.empty(); ++k) {
      const cv::Point c = body[std::min<size_t>(body.size() - 1, static_cast<size_t>(U(rng) * body.size()))];
      const double r = nz.hole_radius_px * (0.5 + U(rng));
      cv::ellipse(roi, c, cv::Size(std::max(1, static_cast<int>(r)), std::max(1, static_cast<int>(r * (0.5 + 0.5 * U(rng))))),
                  360 * U(rng), 0, 360, cv::Scalar(0), cv::FILLED);
    }
  }
  for (int k = 0; k < nz.blobs_per_view; ++k) {
    const cv::Point c(static_cast<int>(U(rng) * roi.cols), static_cast<int>(U(rng) * roi.rows));
    const double r = nz.blob_radius_px * (0.5 + U(rng));
    cv::ellipse(roi, c, cv::Size(std::max(1, static_cast<int>(r)), std::max(1, static_cast<int>(r * (0.5 + 0.5 * U(rng))))),
                360 * U(rng), 0, 360, cv::Scalar(255), cv::FILLED);
  }
}

void SyntheticScene::ComposeImage(int cam, int frame_index, const cv::Mat& labels, const cv::Mat& mask,
                                  cv::Mat* image) const {
  const cv::Mat& bg = backgrounds_[cam];
  bg.copyTo(*image);
  for (int r = 0; r < labels.rows; ++r) {
    const unsigned char* l = labels.ptr<unsigned char>(r);
    unsigned char* o = image->ptr<unsigned char>(r);
    for (int c = 0; c < labels.cols; ++c)
      if (l[c]) o[c] = part_grey_[l[c] - 1];
  }
  // A little optical blur and sensor noise.
  cv::GaussianBlur(*image, *image, cv::Size(3, 3), 0.6);
  if (options_.image_noise_sigma > 0) {
    cv::Mat noise(image->size(), CV_16S);
    cv::RNG rng(SceneHash(options_.seed, kSensor, cam, frame_index));
    rng.fill(noise, cv::RNG::NORMAL, 0, options_.image_noise_sigma);
    cv::Mat sum;
    image->convertTo(sum, CV_16S);
    sum += noise;
    sum.convertTo(*image, CV_8U);
  }
}

cv::Mat SyntheticScene::EmptyFrame(int cam, int frame_index) const {
  cv::Mat labels(backgrounds_.at(cam).size(), CV_8UC1, cv::Scalar(0)), image;
  ComposeImage(cam, frame_index, labels, labels, &image);
  return image;
}

void SyntheticScene::Render(const Pose& pose, int frame_index, Frame* frame, bool with_images) const {
  KinematicsData fk(render_model_);
  ForwardKinematics(render_model_, pose, &fk);
  const int n = num_cameras();
  frame->masks.resize(n);
  frame->clean_masks.resize(n);
  frame->images.resize(with_images ? n : 0);
  cv::Mat labels;
  for (int c = 0; c < n; ++c) {
    const calib::Camera& cam = true_rig_.cameras[c];
    if (with_images) {
      RenderPartLabels(render_model_, fk, cam, &labels);
      frame->clean_masks[c] = labels > 0;
    } else {
      RenderSilhouette(render_model_, fk, cam, &frame->clean_masks[c]);
    }
    frame->clean_masks[c].copyTo(frame->masks[c]);
    AddSilhouetteNoise(c, frame_index, &frame->masks[c]);
    if (with_images) ComposeImage(c, frame_index, labels, frame->clean_masks[c], &frame->images[c]);
  }
}

}  // namespace conetrack::tracker
