// Multi-start initialisation from whole-body posture templates (standing,
// seated, ...), complementing the incremental initializer (initializer.h).
//
// Purpose: the incremental initializer places the torso first from the
// standing model's centroid and then the limbs chain by chain; on a seated
// person whose silhouettes merge with the chair (Utrecht) the torso stage can
// settle on a wrong heading or height, and no limb start recovers it. Here
// every whole-body template posture is tried at every heading:
//   1. the silhouettes' 3-D centroid c: the least-squares intersection of the
//      viewing rays through the mask centroids (as in initializer.cc);
//   2. for template T and heading psi (about the world up axis z), the root
//      is placed so that the template's cone-volume centroid lands on c;
//   3. the candidate is refined by the tracker's own LM (Tracker::SetPose +
//      Track on the same masks, `refine_passes` times);
//   4. candidates are scored by (1 - mean IoU of the rendered model against
//      the masks) + rms_weight * RMS_px; the best wins.
// The result is an ordinary pose for Tracker::SetPose(). The templates are
// not T-poses: standing with arms down, seated with hands on the thighs,
// seated with the arms hanging.
//
// Units: metres, radians, pixels. Frames: the tracker's z-up world.
// Thread-safety: pure function (creates its own Tracker).
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "calib/camera.h"
#include "tracker/body_model.h"
#include "tracker/hull_carve.h"
#include "tracker/kinematics.h"
#include "tracker/tracker.h"

namespace conetrack::tracker {

struct PostureInitOptions {
  int headings = 12;         // headings tried per template
  int refine_passes = 3;     // Tracker::Track calls on the same masks per candidate
  int keep_best = 3;         // best candidates refined further (refine_passes more)
  double rms_weight = 0.05;  // score = (1 - IoU) + rms_weight * RMS_px
  bool standing = true, seated = true;  // templates to try
  // Overall model scales tried (BodyModel::Scaled relative to the given model): a calibration whose metric
  // scale is off, or a subject much taller or shorter than the model, is otherwise not initialisable.
  std::vector<double> scales = {1.0, 1.25, 1.5, 1.75};
  // Visual-hull guess (the recommended mode for an unknown subject / calibration scale): a coarse visual hull
  // is carved from the masks (voxel centres inside every camera's mask, hull_voxels along its longest side);
  // each template is scaled so that its vertical extent equals the hull's (the subject's size), and the
  // root is placed at the hull's voxel centroid; `girths` then multiply the radii of every part (clothes,
  // build: a physically scaled cone model is often too thin for a real silhouette, and only a girth keeps the
  // score from preferring a too large, folded body). `scales` are not used then. Falls back to the ray
  // centroid and the plain scales when the hull is empty.
  bool hull_scale = false;
  std::vector<double> girths = {1.5, 1.75, 2.0};
  int hull_voxels = 48;
  // 3-D plausibility (hull_scale only): score += hull_weight * (unexplained + outside) / 2 of CompareWithHull
  // (hull_shape.h) against a hull of the masks carved with voxels of hull_step (rig units): the fraction of
  // hull voxels no cone explains and of model volume outside the hull. 0: off.
  double hull_weight = 0;
  double hull_step = 0.02;
};

// CoarseVisualHull (the hull for hull_scale) is in hull_carve.h.

struct PostureInitResult {
  bool ok = false;
  std::string message;
  Pose pose;
  double scale = 1;          // the winner's scale (the pose is a pose of model.Scaled(height * scale))
  double hull_height = 0;    // vertical extent of the visual hull (hull_scale; 0 when not computed)
  double girth = 1;          // the winner's radius multiplier (hull_scale): the model is
                             // WithGirth(model.Scaled(height * scale), girth)
  std::string posture;       // template name of the winner
  double heading_deg = 0;
  double score = 0, iou = 0, rms_px = 0;
  int candidates = 0;
  // The keep_best best candidates after their final refinement, best first (ranked[0] is the result above):
  // a caller can carry several through a longer evaluation (e.g. the session's subject fit).
  struct Ranked {
    Pose pose;
    double scale = 1, girth = 1, heading_deg = 0, score = 0, iou = 0, rms_px = 0;
    double hull = 0;  // the 3-D term (unexplained + outside) / 2 (hull_weight > 0; else 0)
    std::string posture;
  };
  std::vector<Ranked> ranked;
};

// The named template postures of a default-topology model (joint angles only; root at zero).
std::vector<std::pair<std::string, Pose>> PostureTemplates(const BodyModel& model, const PostureInitOptions& options);

// The model with the radii of every part multiplied by `girth` (lengths unchanged).
BodyModel WithGirth(const BodyModel& model, double girth);

// Mean IoU of the rendered model against the masks (all cameras).
double MeanIoU(const BodyModel& model, const Pose& pose, const calib::Rig& rig, const std::vector<cv::Mat>& masks);

PostureInitResult InitialiseFromPostures(const BodyModel& model, const calib::Rig& rig, const TrackerOptions& options,
                                         const std::vector<cv::Mat>& masks, const PostureInitOptions& init = {});

}  // namespace conetrack::tracker
