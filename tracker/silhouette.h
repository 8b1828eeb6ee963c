// Silhouette extraction: background subtraction -> clean CV_8UC1 0/255 mask.
//
// Purpose: the silhouette stage of the pipeline (ENGINEERING.md): a per-pixel
// statistical background model learnt from frames of the empty scene, a
// per-frame classification that tolerates cast shadows and global
// illumination changes, morphological clean-up, and the person's blob(s)
// (largest connected components, holes filled). One BackgroundModel per
// camera; the masks feed tracker::Tracker::Track() directly.
//
// Method (see tracker/SILHOUETTE.md for the comparison with OpenCV's MOG2):
//  * Learning: per-pixel, per-channel running mean E and standard deviation
//    sigma over the empty-scene frames (Welford, streaming: no frame kept),
//    sigma floored at options.min_sigma grey levels (compression noise).
//  * Global gain: each frame's brightness is first divided by the median of
//    I/E over a sparse pixel grid (a camera's auto-exposure or a light that
//    dims changes the whole image by one factor).
//  * Colour input (CV_8UC3, BGR), after Horprasert, Harwood & Davis (ICCV
//    FRAME-RATE workshop 1999): brightness distortion
//        alpha = sum_c (I_c E_c / sigma_c^2) / sum_c (E_c^2 / sigma_c^2)
//    and chromaticity distortion
//        CD = sqrt(sum_c ((I_c - alpha E_c) / sigma_c)^2 / 3).
//    A pixel is background when its normalised difference is small; else it
//    is a SHADOW (or highlight) when CD <= chroma_sigmas and alpha lies in
//    [shadow_min_ratio, highlight_max_ratio]; else FOREGROUND.
//  * Grey input (CV_8UC1): no chromaticity, so a shadow is told apart from a
//    dark object by the brightness ratio I/E lying in [shadow_min_ratio,
//    highlight_max_ratio] AND the local texture being preserved: the
//    normalised cross-correlation of I and E over a (2 ncc_radius + 1)^2
//    window is >= ncc_min (a shadow darkens the background texture, an
//    object replaces it). Where the background is flat (local std below
//    ncc_min_std) the ratio test decides alone.
//  * Clean-up: opening (radius open_radius_px), closing (close_radius_px),
//    connected components: the largest one, plus up to max_blobs - 1 others
//    whose area is >= min_blob_fraction of the largest; holes smaller than
//    max_hole_area_px are filled (0 = fill every hole); blobs smaller than
//    min_blob_area_px are dropped (the mask is empty when nothing is left).
//  * ROI: pixels outside options.roi (when non-empty) are background; an
//    optional per-pixel ignore mask (SetIgnoreMask) forces regions to
//    background, e.g. a static object such as a chair.
//
// Units: pixels and 8-bit grey levels. Images are in the camera's raw
// (distorted) image space; the masks are too (the tracker predicts contours
// through the distortion model).
// Thread-safety: a BackgroundModel is not synchronised. Segment() is const
// and may run concurrently on one model once learning is finished; Learn /
// AddFrame / Finish must not overlap anything else. Use one model per camera.
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace conetrack::tracker {

struct SilhouetteOptions {
  // Background statistics.
  double min_sigma = 3.0;          // floor of the per-pixel std (grey levels)
  double bg_sigmas = 3.0;          // |I - E| / sigma below this (RMS over channels): background
  double chroma_sigmas = 4.0;      // colour: CD above this -> foreground (in sigma units)
  double chroma_abs = 0.06;        // colour: also CD / |E| above this fraction -> foreground
  double shadow_min_ratio = 0.45;  // darkest shadow: I/E >= this can be a shadow
  double highlight_max_ratio = 1.3;  // brightest highlight/reflection: I/E <= this
  double min_brightness = 12.0;    // pixels where both E and I are darker than this: background
  bool compensate_global_gain = true;
  // Grey input: texture test for shadows.
  int ncc_radius = 2;
  double ncc_min = 0.6;
  double ncc_min_std = 4.0;        // grey levels; flatter background: ratio test only
  // Morphology and blobs.
  int open_radius_px = 1;
  int close_radius_px = 3;
  int max_blobs = 2;
  double min_blob_fraction = 0.15;
  int min_blob_area_px = 100;
  int max_hole_area_px = 0;        // 0: fill every hole; else fill holes up to this area
  bool fill_holes = true;
  cv::Rect roi;                    // empty: whole image

  bool IsValid(std::string* error) const;
};

// Per-pixel classes of BackgroundModel::Classify (before clean-up).
enum SilhouetteClass : uint8_t {
  kSilhouetteBackground = 0,
  kSilhouetteShadow = 100,     // darker (or brighter) than the background, same colour/texture
  kSilhouetteForeground = 255,
};

class BackgroundModel {
 public:
  explicit BackgroundModel(SilhouetteOptions options = {});

  // Learning: AddFrame() for each empty-scene frame, then Finish(). Learn()
  // does all three (and clears any previous model). Frames must share one
  // size and type (CV_8UC1 or CV_8UC3); throws std::invalid_argument with a
  // clear message otherwise. At least 1 frame; >= 10 recommended (the std of
  // fewer frames is noisy; min_sigma protects against it).
  void Clear();
  void AddFrame(const cv::Mat& image);
  void Finish();
  void Learn(const std::vector<cv::Mat>& empty_scene_frames);
  bool ready() const { return ready_; }
  int frames_learnt() const { return count_; }
  cv::Size size() const { return size_; }
  int channels() const { return channels_; }

  // The per-pixel class image (CV_8UC1, values of SilhouetteClass) of `image`
  // (same size and type as the learnt frames), before clean-up.
  void Classify(const cv::Mat& image, cv::Mat* classes) const;
  // The clean silhouette mask (CV_8UC1, 0 / 255) of `image`. When `classes`
  // is given it receives Classify()'s output too.
  void Segment(const cv::Mat& image, cv::Mat* mask, cv::Mat* classes = nullptr) const;

  // Pixels where `ignore` is non-zero are always background (CV_8UC1, the
  // model's size; an empty Mat removes it).
  void SetIgnoreMask(const cv::Mat& ignore);
  const cv::Mat& ignore_mask() const { return ignore_; }

  // The learnt mean (CV_32FC1/3) and std (same type).
  const cv::Mat& mean() const { return mean_; }
  const cv::Mat& stddev() const { return std_; }
  // The global gain Segment() would apply to `image` (1 when disabled).
  double EstimateGain(const cv::Mat& image) const;

  const SilhouetteOptions& options() const { return options_; }
  void set_options(const SilhouetteOptions& options);

 private:
  SilhouetteOptions options_;
  cv::Size size_;
  int channels_ = 0;
  int count_ = 0;
  bool ready_ = false;
  cv::Mat sum_, sum_sq_;      // CV_64FC(n) accumulators
  cv::Mat mean_, std_;        // CV_32FC(n)
  cv::Mat inv_std_, ee_;      // colour: 1 / std (CV_32FC3) and sum_c E_c^2 / std_c^2 (CV_32FC1), for Classify
  cv::Mat mean_grey_;         // CV_32FC1: brightness of the mean (gain, NCC)
  cv::Mat mean_local_mean_, mean_local_std_;  // grey: local statistics of E (NCC)
  cv::Mat ignore_;
};

// Clean-up of a raw binary mask (non-zero = foreground) as Segment() does it:
// opening, closing, ROI, the largest blob(s), hole filling. `mask` may alias `raw`.
void CleanSilhouette(const cv::Mat& raw, const SilhouetteOptions& options, cv::Mat* mask);

// Keeps the largest connected component(s) of a 0/255 mask (8-connectivity):
// the largest one, plus up to max_blobs - 1 others of area >= min_fraction of
// it, all of area >= min_area_px. Returns the number of blobs kept.
int KeepLargestBlobs(cv::Mat* mask, int max_blobs, double min_fraction, int min_area_px);
// Fills holes (background regions not connected to the image border) of area
// <= max_area_px (0: all) in a 0/255 mask.
void FillHoles(cv::Mat* mask, int max_area_px = 0);

// Intersection over union of two masks (non-zero = in); 1 when both are empty.
double MaskIoU(const cv::Mat& a, const cv::Mat& b);
// Number of 8-connected blobs of at least min_area_px.
int CountBlobs(const cv::Mat& mask, int min_area_px);

}  // namespace conetrack::tracker
