// SimulatedScene: the images of the simulated studio (the embedded default rig).
//
// Purpose: renders what each camera of a synthetic calib::Rig sees: a static,
// textured background (per camera, deterministic from the seed) and, after
// `empty_frames` empty-scene frames, the body model moving along a Motion
// (the built-in motion or a retargeted BVH), with additive sensor noise. It is
// the RenderFn of the drivers' synthetic camera source, and it knows the
// ground truth of every frame for the accuracy report.
//
// Image model: grey background texture in [110, 210]; each body part a flat
// dark grey in [20, 45] (part labels from tracker::RenderPartLabels, so
// occlusions are right); Gaussian noise of sigma noise_sigma drawn from a bank
// of 8 precomputed noise images per camera (frame index mod 8), so rendering
// costs ~1-2 ms per 800x600 camera. Identical inputs give identical images.
//
// Frames: frame_index 0 .. empty_frames-1 are empty; frame k >= empty_frames
// shows motion pose (k - empty_frames) mod num_frames (the motion loops).
// Units: metres, radians (poses); pixels, grey levels (images).
// Thread-safety: Render() and GroundTruth() are const and may be called
// concurrently (one call per camera thread).
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <vector>

#include "calib/camera.h"
#include "tracker/body_model.h"
#include "tracker/motion.h"

namespace conetrack::daemon {

class SimulatedScene {
 public:
  SimulatedScene(tracker::BodyModel model, calib::Rig rig, tracker::Motion motion, int empty_frames,
                 double noise_sigma, uint32_t seed);
  // Writes camera `camera`'s image of `frame_index` into grey (CV_8UC1, rig size; allocated if needed).
  void Render(int camera, int64_t frame_index, cv::Mat& grey) const;
  // True parameters of frame_index; empty for an empty-scene frame.
  std::vector<double> GroundTruth(int64_t frame_index) const;
  bool HasSubject(int64_t frame_index) const { return frame_index >= empty_frames_; }
  const calib::Rig& rig() const { return rig_; }
  const tracker::BodyModel& model() const { return model_; }
  const tracker::Motion& motion() const { return motion_; }
  int empty_frames() const { return empty_frames_; }

 private:
  tracker::BodyModel model_;
  calib::Rig rig_;
  tracker::Motion motion_;
  int empty_frames_;
  std::vector<cv::Mat> backgrounds_;          // CV_8UC1 per camera
  std::vector<std::vector<cv::Mat>> noise_;   // CV_16SC1, 8 per camera
  cv::Mat part_lut_;                          // 1 x 256 CV_8UC1: label -> grey
};

}  // namespace conetrack::daemon
