// SyntheticScene: the synthetic camera rig of conetrack, with ground truth.
//
// Purpose: renders, for N calibrated cameras and a pose of the body, each
// camera's silhouette mask and an 8-bit grey image of the body over a
// textured background, with the realism knobs that make an evaluation honest:
//  - body-shape mismatch: the RENDERED body differs from the tracking model
//    (per part, seeded: lengths and radii scaled by factors drawn uniformly in
//    [1 - m, 1 + m]; optionally the same factors for both sides of a pair);
//  - silhouette noise: smooth boundary jitter (a random displacement field of
//    the outline, amplitude in pixels), holes inside the body and spurious
//    blobs near it;
//  - calibration error: the rig handed to the tracker (tracker_rig()) is the
//    true rig with each camera's pose and focal length perturbed (seeded).
// Rendering with exactly the tracking model, no noise and no calibration error
// is the easy case (all knobs at zero, the default).
//
// Ground truth: a pose of the RENDER model. Joint angles mean the same thing in
// both models (same parameterisation); with shape mismatch, joint centres of
// the two models differ by the mismatch itself.
//
// Determinism: everything random is a function of options.seed, the camera
// index and the frame index, so frame k renders identically on every run and
// in any order.
//
// Units: metres, radians, pixels. Frames: the rig's world (z up).
// Thread-safety: const methods may be called concurrently.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "calib/camera.h"
#include "tracker/body_model.h"
#include "tracker/kinematics.h"

namespace conetrack::tracker {

struct SilhouetteNoiseOptions {
  double boundary_jitter_px = 0;  // amplitude (max displacement) of the smooth outline jitter
  double jitter_wavelength_px = 12;  // spatial scale of the jitter field
  int holes_per_view = 0;         // holes punched inside the body, per camera and frame
  double hole_radius_px = 3;      // mean radius (radii drawn in [0.5, 1.5] x this)
  int blobs_per_view = 0;         // spurious foreground blobs near the body
  double blob_radius_px = 5;
  bool Any() const { return boundary_jitter_px > 0 || holes_per_view > 0 || blobs_per_view > 0; }
};

struct CalibrationErrorOptions {
  double rotation_deg = 0;       // std dev of each camera's rotation error (random axis)
  double translation_mm = 0;     // std dev per axis of each camera centre's error
  double focal_percent = 0;      // std dev of the relative focal length error (fx and fy together)
  bool Any() const { return rotation_deg > 0 || translation_mm > 0 || focal_percent > 0; }
};

struct SyntheticSceneOptions {
  double shape_mismatch = 0;   // relative: per part length and radius factors in [1 - m, 1 + m]
  // The same factors for both sides of each left / right pair ("l_X" takes the draw of "r_X"): another
  // subject's proportions rather than an asymmetric body (one leg up to 2 m longer than the other).
  bool shape_mismatch_symmetric = false;
  SilhouetteNoiseOptions noise;
  CalibrationErrorOptions calibration_error;
  double image_noise_sigma = 2.0;  // grey-level sensor noise of the images
  std::uint64_t seed = 1;

  bool IsValid(std::string* error) const;
};

class SyntheticScene {
 public:
  // `tracking_model`: the model the tracker will use; `rig`: the TRUE rig.
  // Throws std::invalid_argument when the options are invalid.
  SyntheticScene(const BodyModel& tracking_model, const calib::Rig& rig, const SyntheticSceneOptions& options);

  const BodyModel& tracking_model() const { return tracking_model_; }
  const BodyModel& render_model() const { return render_model_; }  // with the shape mismatch
  const calib::Rig& true_rig() const { return true_rig_; }
  const calib::Rig& tracker_rig() const { return tracker_rig_; }  // with the calibration error
  const SyntheticSceneOptions& options() const { return options_; }
  int num_cameras() const { return static_cast<int>(true_rig_.cameras.size()); }
  // Per-part (length, radius) factors of the render model relative to the tracking model.
  const std::vector<std::pair<double, double>>& part_scales() const { return part_scales_; }

  struct Frame {
    std::vector<cv::Mat> masks;        // CV_8UC1 0/255, with silhouette noise: what the tracker sees
    std::vector<cv::Mat> clean_masks;  // exact silhouettes of the render model
    std::vector<cv::Mat> images;       // CV_8UC1 grey images (empty when not asked for)
  };
  // Renders one frame set of the pose (a pose of the render model).
  void Render(const Pose& pose, int frame_index, Frame* frame, bool with_images = true) const;
  // The empty scene seen by camera `cam` (no body, no sensor noise): for background models.
  const cv::Mat& Background(int cam) const { return backgrounds_.at(cam); }
  // An empty-scene frame with sensor noise (deterministic from frame_index).
  cv::Mat EmptyFrame(int cam, int frame_index) const;

 private:
  void AddSilhouetteNoise(int cam, int frame_index, cv::Mat* mask) const;
  void ComposeImage(int cam, int frame_index, const cv::Mat& labels, const cv::Mat& mask, cv::Mat* image) const;

  BodyModel tracking_model_;
  BodyModel render_model_;
  calib::Rig true_rig_;
  calib::Rig tracker_rig_;
  SyntheticSceneOptions options_;
  std::vector<std::pair<double, double>> part_scales_;
  std::vector<cv::Mat> backgrounds_;
  std::vector<unsigned char> part_grey_;
};

// A pseudo-random 64-bit hash of a few integers (splitmix64); the seed of
// every random draw of the synthetic scene.
std::uint64_t SceneHash(std::uint64_t a, std::uint64_t b = 0, std::uint64_t c = 0, std::uint64_t d = 0);

}  // namespace conetrack::tracker
