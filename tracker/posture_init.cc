// Multi-start initialisation from posture templates; see posture_init.h.
#include "tracker/posture_init.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <memory>

#include <opencv2/imgproc.hpp>

#include "tracker/hull_shape.h"
#include "tracker/render.h"
#include "tracker/silhouette.h"

namespace conetrack::tracker {

namespace {

constexpr double kDeg = M_PI / 180;

void SetDof(const BodyModel& model, Pose* pose, const std::string& name, double deg) {
  const int d = model.DofIndex(name);
  if (d >= 0) pose->joint_angles_rad[d] = deg * kDeg;
}

// Cone-volume centroid of the posed model minus its root position (world frame, root rotation applied).
Eigen::Vector3d CentroidOffset(const BodyModel& model, const Pose& pose) {
  KinematicsData fk(model);
  ForwardKinematics(model, pose, &fk, false);
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  double vol = 0;
  for (int p = 0; p < model.num_parts(); ++p) {
    const Cone& c = model.parts()[p].cone;
    const double v = c.a * c.b * (c.z2 - c.z1);
    sum += v * (fk.world_from_part[p] * (c.part_from_cone * Eigen::Vector3d(0, 0, 0.5 * (c.z1 + c.z2))));
    vol += v;
  }
  return sum / std::max(vol, 1e-12) - pose.root_translation_m;
}

// Vertical extent (z-up world) of the posed model's cones: axis end points +- the largest section radius.
void VerticalExtent(const BodyModel& model, const Pose& pose, double* zmin, double* zmax) {
  KinematicsData fk(model);
  ForwardKinematics(model, pose, &fk, false);
  *zmin = 1e30, *zmax = -1e30;
  for (int p = 0; p < model.num_parts(); ++p) {
    const Cone& c = model.parts()[p].cone;
    for (double z : {c.z1, c.z2}) {
      const double r = std::max(c.a, c.b) * std::max(0.0, 1 + c.k * z);
      const double wz = (fk.world_from_part[p] * (c.part_from_cone * Eigen::Vector3d(0, 0, z))).z();
      *zmin = std::min(*zmin, wz - r);
      *zmax = std::max(*zmax, wz + r);
    }
  }
}

}  // namespace

std::vector<std::pair<std::string, Pose>> PostureTemplates(const BodyModel& model, const PostureInitOptions& o) {
  std::vector<std::pair<std::string, Pose>> t;
  if (o.standing) {
    Pose q = Pose::Zero(model);
    t.push_back({"standing", q});
  }
  if (o.seated) {
    for (int variant = 0; variant < 2; ++variant) {
      Pose q = Pose::Zero(model);
      for (const char* s : {"l_", "r_"}) {
        const std::string p = s;
        SetDof(model, &q, p + "thigh.flex", 85);
        SetDof(model, &q, p + "shin.flex", -85);
        if (variant == 0) {  // hands resting on the thighs
          SetDof(model, &q, p + "upperarm.flex", 25);
          SetDof(model, &q, p + "forearm.flex", 65);
        } else {  // arms hanging beside the chair
          SetDof(model, &q, p + "upperarm.flex", 5);
          SetDof(model, &q, p + "forearm.flex", 10);
        }
      }
      q.ClampToLimits(model);
      t.push_back({variant == 0 ? "seated, hands on thighs" : "seated, arms down", q});
    }
  }
  return t;
}

BodyModel WithGirth(const BodyModel& model, double girth) {
  if (girth == 1) return model;
  BodyModel m = model;
  for (int p = 0; p < m.num_parts(); ++p) m = m.WithPartScale(p, 1.0, girth);
  return m;
}

double MeanIoU(const BodyModel& model, const Pose& pose, const calib::Rig& rig, const std::vector<cv::Mat>& masks) {
  KinematicsData fk(model);
  ForwardKinematics(model, pose, &fk);
  cv::Mat rendered;
  double sum = 0;
  for (size_t c = 0; c < rig.cameras.size(); ++c) {
    RenderSilhouette(model, fk, rig.cameras[c], &rendered);
    sum += MaskIoU(rendered, masks[c]);
  }
  return rig.cameras.empty() ? 0 : sum / rig.cameras.size();
}

PostureInitResult InitialiseFromPostures(const BodyModel& model, const calib::Rig& rig, const TrackerOptions& options,
                                         const std::vector<cv::Mat>& masks, const PostureInitOptions& init) {
  PostureInitResult res;
  if (masks.size() != rig.cameras.size()) {
    res.message = "one mask per camera expected";
    return res;
  }
  // 1. The silhouettes' 3-D centroid.
  Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  int views = 0;
  for (size_t c = 0; c < masks.size(); ++c) {
    const cv::Moments m = cv::moments(masks[c], true);
    if (m.m00 < 50) continue;
    const Eigen::Vector2d centroid(m.m10 / m.m00, m.m01 / m.m00);
    const Eigen::Vector3d d = rig.cameras[c].RayDirectionInWorld(centroid).normalized();
    const Eigen::Matrix3d P = Eigen::Matrix3d::Identity() - d * d.transpose();
    A += P;
    b += P * rig.cameras[c].center_in_world();
    ++views;
  }
  if (views < 2) {
    res.message = "posture initialisation needs a silhouette in at least 2 cameras, found " + std::to_string(views);
    return res;
  }
  const Eigen::Vector3d centroid = A.ldlt().solve(b);

  TrackerOptions o = options;
  o.auto_reinitialise = false;
  o.constant_velocity = false;
  o.lost_rms_px = 1e6;   // never "lost" while refining a candidate
  o.min_points = 0;
  struct Cand {
    Pose pose;
    double score, iou, rms;
    double hull = 0;  // (unexplained + outside) / 2 (hull_weight)
    std::string name;
    double heading;
    int scale_index;
  };
  std::vector<Cand> cands;
  // Scales and root placement: from the visual hull (hull_scale), else the plain scales and the ray centroid.
  const std::vector<std::pair<std::string, Pose>> templates = PostureTemplates(model, init);
  std::vector<double> base_scale(templates.size(), 1.0);  // per template
  Eigen::Vector3d place = centroid;
  VoxelHull hull;  // for the 3-D plausibility term (hull_weight)
  if (init.hull_scale) {
    double dist = 0;
    for (const auto& cam : rig.cameras) dist += (cam.center_in_world() - centroid).norm();
    dist /= rig.cameras.size();
    Eigen::Vector3d lo, hi, hc;
    if (CoarseVisualHull(rig, masks, centroid, 0.5 * dist, init.hull_voxels, &lo, &hi, &hc)) {
      res.hull_height = hi.z() - lo.z();
      if (init.hull_weight > 0)
        hull = CarveVisualHull(rig, masks, lo - Eigen::Vector3d::Constant(init.hull_step),
                               hi + Eigen::Vector3d::Constant(init.hull_step), init.hull_step);
      place = hc;
      for (size_t t = 0; t < templates.size(); ++t) {
        double z0, z1;
        VerticalExtent(model, templates[t].second, &z0, &z1);
        if (z1 > z0) base_scale[t] = res.hull_height / (z1 - z0);
        if (std::getenv("CONETRACK_DEBUG_INIT"))
          std::fprintf(stderr, "posture_init: hull z %.3f..%.3f, template '%s' z %.3f..%.3f -> scale %.3f\n", lo.z(),
                       hi.z(), templates[t].first.c_str(), z0, z1, base_scale[t]);
      }
    }
  }
  std::vector<double> mult = init.scales.empty() ? std::vector<double>{1.0} : init.scales;
  std::vector<double> scales, girths;    // per model
  std::vector<int> model_template;       // per model: the template it is for (-1: all)
  if (init.hull_scale && res.hull_height > 0) {
    const std::vector<double> g = init.girths.empty() ? std::vector<double>{1.0} : init.girths;
    for (size_t t = 0; t < templates.size(); ++t)
      for (double gi : g)
        scales.push_back(base_scale[t]), girths.push_back(gi), model_template.push_back(static_cast<int>(t));
  } else {
    for (double s : mult) scales.push_back(s), girths.push_back(1.0), model_template.push_back(-1);
  }
  std::vector<BodyModel> models;
  std::vector<std::unique_ptr<Tracker>> trackers;
  for (size_t i = 0; i < scales.size(); ++i) models.push_back(WithGirth(model.Scaled(model.height_m() * scales[i]), girths[i]));
  for (const BodyModel& m : models) trackers.push_back(std::make_unique<Tracker>(m, rig, o));
  auto refine = [&](Cand* c, int passes) {
    Tracker& tracker = *trackers[c->scale_index];
    tracker.SetPose(c->pose);
    FrameResult r;
    for (int i = 0; i < passes; ++i) r = tracker.Track(masks);
    c->pose = r.pose;
    c->rms = r.rms_px;
    c->iou = MeanIoU(models[c->scale_index], c->pose, rig, masks);
    c->score = (1 - c->iou) + init.rms_weight * c->rms;
    if (hull.nx > 0) {
      const HullAgreement h = CompareWithHull(models[c->scale_index], c->pose, hull);
      c->hull = 0.5 * (h.unexplained + h.outside);
      c->score += init.hull_weight * c->hull;
    }
  };
  const bool debug = std::getenv("CONETRACK_DEBUG_INIT") != nullptr;
  const int H = std::max(1, init.headings);
  for (size_t si = 0; si < models.size(); ++si) {
    const BodyModel& m = models[si];
    const auto scaled_templates = PostureTemplates(m, init);
    for (size_t t = 0; t < scaled_templates.size(); ++t) {
      if (model_template[si] >= 0 && model_template[si] != static_cast<int>(t)) continue;
      const std::string& name = scaled_templates[t].first;
      const Pose& tmpl = scaled_templates[t].second;
      for (int h = 0; h < H; ++h) {
        Cand c;
        c.name = name;
        c.heading = 360.0 * h / H;
        c.scale_index = static_cast<int>(si);
        c.pose = tmpl;
        c.pose.root_rotation = RotationFromVector(Eigen::Vector3d(0, 0, c.heading * kDeg));
        c.pose.root_translation_m = place - CentroidOffset(m, c.pose);
        const double iou0 = debug ? MeanIoU(m, c.pose, rig, masks) : 0;
        refine(&c, std::max(1, init.refine_passes));
        if (debug)
          std::fprintf(stderr, "posture_init: scale %.2f girth %.2f %-24s heading %5.1f: IoU %.3f -> %.3f, rms %.2f px, hull %.3f, "
                       "score %.3f\n", scales[si], girths[si], name.c_str(), c.heading, iou0, c.iou, c.rms, c.hull,
                       c.score);
        cands.push_back(c);
        ++res.candidates;
      }
    }
  }
  std::sort(cands.begin(), cands.end(), [](const Cand& a, const Cand& b) { return a.score < b.score; });
  const int keep = std::min<int>(cands.size(), std::max(1, init.keep_best));
  for (int i = 0; i < keep; ++i) refine(&cands[i], std::max(1, init.refine_passes));
  std::sort(cands.begin(), cands.begin() + keep, [](const Cand& a, const Cand& b) { return a.score < b.score; });
  for (int i = 0; i < keep; ++i) {
    const Cand& c = cands[i];
    res.ranked.push_back({c.pose, scales[c.scale_index], girths[c.scale_index], c.heading, c.score, c.iou, c.rms,
                          c.hull, c.name});
  }
  const Cand& best = cands.front();
  res.ok = true;
  res.pose = best.pose;
  res.posture = best.name;
  res.heading_deg = best.heading;
  res.scale = scales[best.scale_index];
  res.girth = girths[best.scale_index];
  res.score = best.score;
  res.iou = best.iou;
  res.rms_px = best.rms;
  return res;
}

}  // namespace conetrack::tracker
