// SilhouetteStage: per-camera background models of the pipeline.
//
// Purpose: turns each camera's grey image of a frame set into a clean 0/255
// silhouette mask for the tracker. Method "statistical" uses the tracker's
// per-pixel background model (tracker/silhouette.h: per-pixel mean/sigma
// learnt from empty-scene frames, global gain compensation, shadow tolerance
// by brightness ratio + texture, morphological clean-up, largest blobs, hole
// filling); the comparison with OpenCV's MOG2 on quality and speed is in
// tracker/SILHOUETTE.md. Method "mog2" (cv::BackgroundSubtractorMOG2 with
// shadow detection, then the same clean-up) is kept for comparison; it adapts
// on every frame, so replay reproduces live poses only with "statistical".
// The outline and the distance transform are computed by the tracker, inside
// the region of interest around the predicted body (TrackerOptions::roi_margin_px).
//
// Learning: Learn() from empty-scene frame sets (at start-up, on `relearn`).
// Cameras are processed in parallel (cv::parallel_for_, `threads` stripes).
// Thread-safety: Segment() and Learn() from one thread (the stage's).
#pragma once

#include <memory>
#include <opencv2/core.hpp>
#include <opencv2/video/background_segm.hpp>
#include <vector>

#include "daemon/config.h"
#include "daemon/frame_set.h"
#include "tracker/silhouette.h"

namespace conetrack::daemon {

class SilhouetteStage {
 public:
  SilhouetteStage(int num_cameras, const SilhouetteConfig& config, int threads);
  // Starts a new background: the previous one is forgotten.
  void BeginLearning();
  void AddLearningSet(const FrameSet& set);
  void FinishLearning();
  bool ready() const { return ready_; }
  int frames_learnt() const { return frames_learnt_; }
  // masks[i]: 0/255 CV_8UC1 of camera i, empty when camera i is absent or has no model.
  void Segment(const FrameSet& set, std::vector<cv::Mat>* masks);
  // Applies new thresholds (config reload); keeps the learnt statistics.
  void SetConfig(const SilhouetteConfig& config);
  const SilhouetteConfig& config() const { return config_; }

 private:
  tracker::SilhouetteOptions Options() const;
  SilhouetteConfig config_;
  int threads_;
  bool ready_ = false;
  int frames_learnt_ = 0;
  std::vector<tracker::BackgroundModel> models_;
  std::vector<cv::Ptr<cv::BackgroundSubtractorMOG2>> mog2_;
};

}  // namespace conetrack::daemon
