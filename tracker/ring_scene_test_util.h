// Test support: the default adult model on the default 6-camera ring (calib::MakeRingRig), rendering a pose's
// exact silhouettes and predicting a pose's part hulls (visibility.h), for the coverage and unexplained-volume
// tests. Units and frames: the rig's (metres, world z up); masks CV_8UC1 0/255 of each camera's size.
// Thread-safety: a value per test.
#pragma once

#include <vector>

#include <opencv2/core.hpp>

#include "calib/synthetic_rig.h"
#include "tracker/render.h"
#include "tracker/visibility.h"

namespace conetrack::tracker {

struct RingScene {
  BodyModel model = BodyModel::DefaultAdult();
  calib::Rig rig = calib::MakeRingRig();
  KinematicsData fk{model};
  PredictedSilhouettes sil;
  // The exact silhouettes of `pose`, one per camera (fk holds the pose afterwards).
  std::vector<cv::Mat> Render(const Pose& pose) {
    ForwardKinematics(model, pose, &fk, false);
    std::vector<cv::Mat> masks(rig.cameras.size());
    for (size_t c = 0; c < rig.cameras.size(); ++c) RenderSilhouette(model, fk, rig.cameras[c], &masks[c]);
    return masks;
  }
  // The predicted part hulls of `pose` into sil (fk holds the pose afterwards).
  void Predict(const Pose& pose) {
    ForwardKinematics(model, pose, &fk, false);
    sil.Compute(model, fk, rig);
  }
};

}  // namespace conetrack::tracker
