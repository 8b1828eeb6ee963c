#include "daemon/sim_scene.h"

#include <opencv2/imgproc.hpp>

#include "tracker/kinematics.h"
#include "tracker/render.h"

namespace conetrack::daemon {

SimulatedScene::SimulatedScene(tracker::BodyModel model, calib::Rig rig, tracker::Motion motion, int empty_frames,
                               double noise_sigma, uint32_t seed)
    : model_(std::move(model)), rig_(std::move(rig)), motion_(std::move(motion)), empty_frames_(empty_frames) {
  cv::RNG rng(seed);
  for (std::size_t c = 0; c < rig_.cameras.size(); ++c) {
    const int w = rig_.cameras[c].width(), h = rig_.cameras[c].height();
    // Smooth texture: coarse random grid, upsampled, plus finer detail.
    cv::Mat coarse(h / 40 + 2, w / 40 + 2, CV_32FC1), fine(h / 8 + 2, w / 8 + 2, CV_32FC1);
    rng.fill(coarse, cv::RNG::UNIFORM, 130, 190);
    rng.fill(fine, cv::RNG::UNIFORM, -18, 18);
    cv::Mat a, b;
    cv::resize(coarse, a, cv::Size(w, h), 0, 0, cv::INTER_CUBIC);
    cv::resize(fine, b, cv::Size(w, h), 0, 0, cv::INTER_LINEAR);
    cv::Mat bg = a + b;
    bg.convertTo(bg, CV_8UC1);
    cv::max(bg, 110, bg);
    cv::min(bg, 210, bg);
    backgrounds_.push_back(bg);
    std::vector<cv::Mat> bank;
    for (int k = 0; k < 8; ++k) {
      cv::Mat n(h, w, CV_16SC1);
      rng.fill(n, cv::RNG::NORMAL, 0, noise_sigma);
      bank.push_back(n);
    }
    noise_.push_back(bank);
  }
  part_lut_ = cv::Mat(1, 256, CV_8UC1, cv::Scalar(0));
  for (int i = 1; i < 256; ++i) part_lut_.at<uint8_t>(i) = static_cast<uint8_t>(20 + (i * 7) % 26);
}

std::vector<double> SimulatedScene::GroundTruth(int64_t frame_index) const {
  if (frame_index < empty_frames_ || motion_.poses.empty()) return {};
  const auto& pose = motion_.poses[static_cast<std::size_t>((frame_index - empty_frames_) % motion_.num_frames())];
  const Eigen::VectorXd v = pose.ToVector();
  return std::vector<double>(v.data(), v.data() + v.size());
}

void SimulatedScene::Render(int camera, int64_t frame_index, cv::Mat& grey) const {
  const cv::Mat& bg = backgrounds_[static_cast<std::size_t>(camera)];
  if (grey.size() != bg.size() || grey.type() != CV_8UC1) grey.create(bg.size(), CV_8UC1);
  cv::Mat work;
  if (HasSubject(frame_index) && !motion_.poses.empty()) {
    const auto& pose = motion_.poses[static_cast<std::size_t>((frame_index - empty_frames_) % motion_.num_frames())];
    tracker::KinematicsData fk(model_);
    tracker::ForwardKinematics(model_, pose, &fk);
    cv::Mat labels, body;
    tracker::RenderPartLabels(model_, fk, rig_.cameras[static_cast<std::size_t>(camera)], &labels);
    cv::LUT(labels, part_lut_, body);
    work = bg.clone();
    body.copyTo(work, labels);
  } else {
    work = bg;
  }
  const cv::Mat& n = noise_[static_cast<std::size_t>(camera)][static_cast<std::size_t>(frame_index & 7)];
  cv::add(work, n, grey, cv::noArray(), CV_8U);
}

}  // namespace conetrack::daemon
