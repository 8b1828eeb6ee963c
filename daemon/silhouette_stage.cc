#include "daemon/silhouette_stage.h"

#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>

namespace conetrack::daemon {

SilhouetteStage::SilhouetteStage(int num_cameras, const SilhouetteConfig& config, int threads)
    : config_(config), threads_(threads) {
  models_.assign(static_cast<std::size_t>(num_cameras), tracker::BackgroundModel(Options()));
  mog2_.resize(static_cast<std::size_t>(num_cameras));
}

tracker::SilhouetteOptions SilhouetteStage::Options() const {
  tracker::SilhouetteOptions o;
  o.min_sigma = config_.min_sigma;
  o.bg_sigmas = config_.threshold_sigma;
  if (config_.shadow_tolerance) {
    o.shadow_min_ratio = config_.shadow_ratio_low;
    o.highlight_max_ratio = config_.highlight_ratio_max;
  } else {
    o.shadow_min_ratio = 1.0;  // nothing darker counts as shadow
    o.highlight_max_ratio = 1.0;
  }
  o.open_radius_px = config_.open_px;
  o.close_radius_px = config_.close_px;
  return o;
}

void SilhouetteStage::SetConfig(const SilhouetteConfig& config) {
  config_ = config;
  for (auto& m : models_) m.set_options(Options());
}

void SilhouetteStage::BeginLearning() {
  ready_ = false;
  frames_learnt_ = 0;
  for (auto& m : models_) {
    m.set_options(Options());
    m.Clear();
  }
  for (auto& m : mog2_) {
    m = cv::createBackgroundSubtractorMOG2(500, 16, true);
  }
}

void SilhouetteStage::AddLearningSet(const FrameSet& set) {
  for (std::size_t i = 0; i < models_.size() && i < set.cameras.size(); ++i) {
    if (!set.cameras[i].present) continue;
    if (config_.method == "mog2") {
      cv::Mat fg;
      mog2_[i]->apply(set.cameras[i].grey, fg, -1);
    } else {
      models_[i].AddFrame(set.cameras[i].grey);
    }
  }
  ++frames_learnt_;
}

void SilhouetteStage::FinishLearning() {
  for (auto& m : models_) {
    if (m.frames_learnt() > 0) m.Finish();
  }
  ready_ = true;
}

void SilhouetteStage::Segment(const FrameSet& set, std::vector<cv::Mat>* masks) {
  masks->assign(models_.size(), cv::Mat());
  const bool mog2 = config_.method == "mog2";
  const tracker::SilhouetteOptions opts = Options();
  cv::parallel_for_(cv::Range(0, static_cast<int>(models_.size())), [&](const cv::Range& r) {
    for (int i = r.start; i < r.end; ++i) {
      if (i >= static_cast<int>(set.cameras.size()) || !set.cameras[i].present) continue;
      if (mog2) {
        if (!mog2_[i]) continue;
        cv::Mat fg;
        mog2_[i]->apply(set.cameras[i].grey, fg, 0.002);
        cv::threshold(fg, fg, 200, 255, cv::THRESH_BINARY);  // 127 = shadow -> background
        tracker::CleanSilhouette(fg, opts, &(*masks)[i]);
      } else {
        if (!models_[i].ready()) continue;
        models_[i].Segment(set.cameras[i].grey, &(*masks)[i]);
      }
    }
  }, threads_);
}

}  // namespace conetrack::daemon
