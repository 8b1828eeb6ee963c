// Silhouette renderer: the exact image of the body model's 19 solid cones.
//
// Purpose: ground truth for the synthetic rig, the tests of the extremal
// contours and the simulated cameras of the daemon. RenderSilhouette() fills
// the pixels whose CENTRES lie inside the projection of the union of the
// solid truncated elliptical cones (eq. 12) of the body model, seen through a
// calibrated camera with its lens distortion (calib/camera.h).
//
// Method. A solid truncated elliptical cone is the convex hull of its two end
// ellipses (the sections z = z1 and z = z2 of eq. 12). A pinhole projection
// maps convex sets in front of the camera to convex sets, so the cone's image
// in the UNDISTORTED normalised plane (x/z, y/z) is the convex hull of the
// images of the two ellipses. We sample both ellipses densely (the chord
// error of the inscribed polygon is kept below ~0.02 px), take the 2-D convex
// hull there, clip it to a rectangle inside which the distortion model is
// valid (monotonic), resample its boundary every ~1 px and map it through the
// distortion to pixels, then scan-convert it with the pixel-centre rule of
// OpenCV: pixel (i, j) is the point (x = i, y = j) and is set when that point
// is inside the polygon (even-odd rule, which for the simple polygon we fill
// is the inside test). A part that crosses the camera plane is clipped by the
// plane z = kNearPlaneM in 3-D (the exact hull of the clipped solid); a part
// entirely behind it draws nothing.
//
// Units: metres (world, cones), pixels (images). Frames: world (z up), the
// camera frame of calib::Camera (x right, y down, z forward).
// Thread-safety: pure functions; safe to call concurrently on distinct masks.
// Cost: ~0.1-0.5 ms per 800x600 camera for the default model (bench_render).
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <vector>

#include "calib/camera.h"
#include "tracker/body_model.h"
#include "tracker/kinematics.h"

namespace conetrack::tracker {

// Points closer than this to the camera plane are clipped away (metres).
constexpr double kNearPlaneM = 0.01;

// Renders the binary silhouette of the posed model: CV_8UC1, camera size,
// 0 background / 255 body. `fk` must come from ForwardKinematics(model, ...).
// *mask is (re)allocated if its size or type differ, then cleared.
void RenderSilhouette(const BodyModel& model, const KinematicsData& fk, const calib::Camera& camera,
                      cv::Mat* mask);

// The image outline of one solid part as a closed polygon in pixels (no
// repeated last vertex; counter-clockwise in the normalised plane before
// distortion). Returns false when the part is entirely behind the camera or
// entirely outside the region where the distortion model is valid.
bool PartOutlineInImage(const BodyModel& model, const KinematicsData& fk, int part, const calib::Camera& camera,
                        std::vector<Eigen::Vector2d>* outline_px);

// Sets to `value` every pixel of *image (CV_8UC1) whose centre is inside the
// closed polygon (even-odd rule). Vertices may lie outside the image.
void FillPolygon(const std::vector<Eigen::Vector2d>& polygon_px, unsigned char value, cv::Mat* image);

// Renders one label per pixel: 0 for background, 1 + part index for the
// nearest part covering the pixel centre (painter's order on the distance of
// each cone's centre to the camera, which is exact for non-interpenetrating
// convex parts seen from outside and a good approximation otherwise).
// CV_8UC1 of camera size. Used for grey-level images and per-part tests.
void RenderPartLabels(const BodyModel& model, const KinematicsData& fk, const calib::Camera& camera,
                      cv::Mat* labels);

}  // namespace conetrack::tracker
