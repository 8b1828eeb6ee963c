// Subject shape from the visual hull: the half-axes of body parts' cross-sections measured directly.
//
// Purpose: the subject fit by coordinate descent (subject_fit.h) scores every candidate model by re-tracking
// the bootstrap frames, a noisy objective whose result depends chaotically on the start. Here the elliptical
// cross-section (half-axes a, b of eq. 12) of selected parts is read off the visual hull of the masks
// (hull_carve.h) at a known pose, deterministically:
//   1. every occupied voxel centre X (world) is assigned to ONE part: the part minimising
//        d_p(X) = (r - r_p) / r_p            when X is inside the part's cylinder (r < r_p, z in [z1, z2]),
//        d_p(X) = |(max(0, r - r_p), dz)|    otherwise (metres: distance to that cylinder),
//      with (x, y, z) = X in the part's cone frame, r = |(x, y)|, r_p = (a + b) / 2 * (1 + k z_c) at the
//      clamped axial position z_c and dz the axial distance outside [z1, z2];
//   2. of the part's voxels, those in the axial interior z in [z1 + t L, z2 - t L] (t = end_trim; the ends
//      merge with the neighbouring parts) and within reach * max(a, b) of the axis are kept; their section
//      coordinates are normalised by the cone's taper: u = x / (1 + k z), v = y / (1 + k z);
//   3. a = Q_q(|u - median(u)|) / t_q and b likewise, with Q_q the q-quantile and t_q the q-quantile of |u|
//      for u uniformly distributed over the unit disc's x extent (a filled ellipse's marginal:
//      P(|u| < t) = (2 / pi) (asin t + t sqrt(1 - t^2))), so a filled ellipse of half-axes (a, b) measures
//      (a, b) up to the voxel size.
//   3'. (method kSilhouetteTangents, the default, with the rig) the hull of a few views circumscribes the
//      section by a polygon whose spread (step 3) overestimates a flat section's short axis (8 views of a 2:1
//      ellipse: +20 %), but its tangents from each camera are the silhouette's outline that camera sees.
//      Per camera c with centre C (projected along the part's axis into the section plane, exact for a
//      cylinder, whose outline planes contain C and are parallel to the axis): the angular extremes alpha of
//      the section's voxels around the direction e from C to the section centre m (median of u, v), trimmed
//      by extent_trim; each is a tangent line with normal n = R(alpha) e_perp and support
//      h(n) = |m - C| |sin alpha| + voxel / 2 of the ellipse: h(n)^2 = a^2 n_x^2 + b^2 n_y^2, fitted in
//      (a^2, b^2) by linear least squares over all tangents. Falls back to step 3 when fewer than 2 views
//      give tangents or the fit is not positive.
//   4. ApplyPartSections scales each part's a and b (BodyModel::WithPartScale, lengths unchanged) to the
//      estimate, the left/right pair averaged (weighted by voxel counts), the scale within 1 +- max_change.
// The visual hull circumscribes the body, so a few cameras (Utrecht: 4) overestimate a section slightly; the
// hull's reprojection matches the masks, which is what the tracker fits.
//
// Units: the rig's metres, radians. Frames: the tracker's z-up world; the cone frame of body_model.h.
// Thread-safety: pure functions.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "calib/camera.h"
#include "tracker/body_model.h"
#include "tracker/hull_carve.h"
#include "tracker/kinematics.h"

namespace conetrack::tracker {

struct HullShapeOptions {
  // Utrecht (tracker/README.md): head, neck and thorax; with pelvis, abdomen and thighs too the trunk and thighs
  // absorb the forearms on the lap and the chair seat (abdomen b x1.5, thigh b x1.2) and the run is worse.
  std::vector<std::string> parts = {"head", "neck", "thorax"};
  double voxel_m = 0.01;       // carving voxel edge (rig units)
  double end_trim = 0.15;      // fraction of the axis length left out at each end
  double reach = 2.0;          // voxels farther than reach * max(a, b) from the axis are ignored
  double quantile = 0.9;       // q of step 3
  int min_voxels = 30;         // fewer kept voxels: the part is not estimated
  double max_change = 0.5;     // a, b scales within [1 - max_change, 1 + max_change]
  bool symmetric = true;       // l_/r_ pairs get the same (count-weighted mean) estimate
  enum Method { kSpread, kSilhouetteTangents };
  Method method = kSilhouetteTangents;
  double extent_trim = 0.02;   // e of step 3'
  bool IsValid(std::string* error) const;
};

struct PartSection {
  int part = -1;
  std::string name;
  int voxels = 0;          // voxels used
  bool ok = false;         // estimated (voxels >= min_voxels)
  double a = 0, b = 0;     // estimated half-axes at the cone's z = 0 (m)
  double a_spread = 0, b_spread = 0;  // step 3's estimate (= a, b with method kSpread)
  double a_model = 0, b_model = 0;  // the model's
};

// t_q: the q-quantile of |u| for the normalised coordinate u of a uniformly filled ellipse (0 < q < 1).
double EllipseMarginalQuantile(double q);

// Steps 1-3' for the parts of options.parts (unknown names are skipped) at `pose`, from hull voxel centres.
// `rig` (the cameras that carved the hull) is needed for step 3'; null: step 3.
std::vector<PartSection> EstimatePartSections(const BodyModel& model, const Pose& pose,
                                              const std::vector<Eigen::Vector3d>& voxels, const calib::Rig* rig,
                                              const HullShapeOptions& options);

// Count-weighted mean of per-frame estimates of the same parts (same order, as EstimatePartSections returns).
std::vector<PartSection> MergePartSections(const std::vector<std::vector<PartSection>>& per_frame);

// 3-D agreement of the posed model with a visual hull (a plausibility term for start selection: a pose can be
// silhouette-consistent in a few views and still put volume where no hull is):
//   unexplained = fraction of the hull's occupied voxels whose centre is inside no cone,
//   outside     = fraction of the model's volume (cone interiors sampled on a grid of the hull's step, each
//                 sample weighted by its cell volume; overlaps counted per cone) outside the occupied voxels.
struct HullAgreement {
  double unexplained = 0, outside = 0;
};
HullAgreement CompareWithHull(const BodyModel& model, const Pose& pose, const VoxelHull& hull);

// Step 4. *log (may be null) gets one line per changed part.
BodyModel ApplyPartSections(const BodyModel& model, const std::vector<PartSection>& sections,
                            const HullShapeOptions& options, std::string* log = nullptr);

}  // namespace conetrack::tracker
