#include "tracker/initializer.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <map>

namespace conetrack::tracker {
namespace {

constexpr int kStep = 2;  // subsampling of the silhouette-disagreement score

std::vector<int> Subtree(const BodyModel& model, int root) {
  std::vector<int> out;
  if (root < 0) return out;
  for (int p = 0; p < model.num_parts(); ++p) {
    for (int q = p; q >= 0; q = model.parts()[q].parent)
      if (q == root) {
        out.push_back(p);
        break;
      }
  }
  return out;
}

}  // namespace

std::vector<int> TorsoParts(const BodyModel& model) {
  std::vector<int> t;
  for (const char* n : {"pelvis", "abdomen", "thorax"})
    if (model.PartIndex(n) >= 0) t.push_back(model.PartIndex(n));
  if (t.empty()) t.push_back(model.root());
  return t;
}

std::vector<std::vector<int>> LimbChains(const BodyModel& model) {
  std::vector<std::vector<int>> chains;
  const std::vector<int> torso = TorsoParts(model);
  std::vector<bool> in_torso(model.num_parts(), false);
  for (int p : torso) in_torso[p] = true;
  // Every child of a torso part that is not itself torso starts a chain; legs first, then arms, then the head.
  std::vector<int> roots;
  for (int p = 0; p < model.num_parts(); ++p) {
    const int parent = model.parts()[p].parent;
    if (!in_torso[p] && parent >= 0 && in_torso[parent]) roots.push_back(p);
  }
  auto rank = [&](int p) {
    const std::string& n = model.parts()[p].name;
    if (n.find("thigh") != std::string::npos) return 0;
    if (n.find("clavicle") != std::string::npos) return 1;
    return 2;
  };
  std::stable_sort(roots.begin(), roots.end(), [&](int a, int b) { return rank(a) < rank(b); });
  for (int r : roots) chains.push_back(Subtree(model, r));
  return chains;
}

Initializer::Initializer(const BodyModel& model, const calib::Rig& rig, const TrackerOptions& options)
    : model_(model), rig_(rig), options_(options), problem_(model, rig), lm_(model.num_params()), fk_(model) {
  problem_.options.use_sliding = options.use_sliding;
  problem_.options.visibility = options.visibility;
  problem_.options.visibility_margin_px = options.visibility_margin_px;
  problem_.options.samples_per_ruling = options.samples_per_ruling;
  problem_.options.robust_loss = options.robust_loss;
  // Far from the solution: a wider basin than when tracking.
  problem_.options.robust_cap_px = std::max(options.robust_cap_px, 15.0);
}

bool Initializer::Prepare(const std::vector<cv::Mat>& masks, std::string* error) {
  const int N = static_cast<int>(rig_.cameras.size());
  images_.resize(N);
  observed_small_.resize(N);
  rois_.resize(N);
  for (int c = 0; c < N; ++c) {
    const cv::Rect box = cv::boundingRect(masks[c]);
    const int margin = 60;
    cv::Rect roi = box.area() > 0 ? cv::Rect(box.x - margin, box.y - margin, box.width + 2 * margin, box.height + 2 * margin)
                                  : cv::Rect(0, 0, 2, 2);
    roi &= cv::Rect(0, 0, masks[c].cols, masks[c].rows);
    rois_[c] = roi;
    images_[c].Compute(masks[c], roi, options_.signed_distance);
    cv::Mat small(roi.height / kStep, roi.width / kStep, CV_8UC1);
    for (int y = 0; y < small.rows; ++y)
      for (int x = 0; x < small.cols; ++x)
        small.at<unsigned char>(y, x) = masks[c].at<unsigned char>(roi.y + y * kStep, roi.x + x * kStep) ? 255 : 0;
    observed_small_[c] = small;
  }
  problem_.SetDistanceImages(&images_);
  if (error) error->clear();
  return true;
}

double Initializer::Disagreement(const Pose& pose, const std::vector<bool>* use) {
  ForwardKinematics(model_, pose, &fk_, false);
  silhouettes_.Compute(model_, fk_, rig_);
  double diff = 0, uni = 0;
  for (size_t c = 0; c < rig_.cameras.size(); ++c) {
    const cv::Mat& obs = observed_small_[c];
    silhouettes_.Rasterise(static_cast<int>(c), use, rois_[c].tl(), kStep, obs.size(), &predicted_small_);
    for (int y = 0; y < obs.rows; ++y) {
      const unsigned char* o = obs.ptr<unsigned char>(y);
      const unsigned char* p = predicted_small_.ptr<unsigned char>(y);
      for (int x = 0; x < obs.cols; ++x) {
        diff += (o[x] != p[x]);
        uni += (o[x] | p[x]) != 0;
      }
    }
  }
  return uni > 0 ? diff / uni : 1.0;
}

LmSummary Initializer::Fit(const std::vector<bool>& active, const std::vector<bool>& free, int max_iterations, Pose* pose) {
  problem_.active_parts = active;
  problem_.occluders = active;
  LmOptions lo;
  lo.max_iterations = max_iterations;
  lo.function_tolerance = options_.function_tolerance;
  lo.step_tolerance = options_.step_tolerance;
  lo.initial_lambda = 1e-2;
  lo.prior_weight = 0.1 * options_.prior_weight;
  lo.max_step_rad = options_.max_step_rad;
  lo.diagonal_floor = options_.lm_diagonal_floor;
  lo.min_lambda = options_.lm_min_lambda;
  return lm_.Solve(&problem_, lo, free, pose);
}

double Initializer::FitChainFromStarts(const std::vector<int>& chain, std::vector<bool>* placed, Pose* pose,
                                       int* iterations) {
  const int n = model_.num_params();
  std::vector<bool> free(n, false), active = *placed;
  for (int p : chain) {
    active[p] = true;
    for (int d : model_.parts()[p].dofs) free[BodyModel::kRootParams + d] = true;
  }
  const std::string& root_name = model_.parts()[chain[0]].name;
  const bool left = root_name.rfind("l_", 0) == 0;
  const double side = left ? -1.0 : 1.0;  // right-side abduction is negative in the default model
  // Starting configurations: (dof name suffix -> degrees), not a T-pose: down, sideways, forward, up, bent.
  std::vector<std::map<std::string, double>> starts;
  const double D = M_PI / 180;
  if (root_name.find("thigh") != std::string::npos) {
    starts = {{}, {{"thigh.flex", 45}, {"shin.flex", -60}}, {{"thigh.flex", 90}, {"shin.flex", -90}},
              {{"thigh.flex", -20}}, {{"thigh.flex", 20}, {"shin.flex", -20}}, {{"thigh.abd", -side * 30}},
              {{"thigh.flex", 0}, {"shin.flex", -90}}, {{"thigh.flex", 110}, {"shin.flex", -120}}};
  } else if (root_name.find("clavicle") != std::string::npos) {
    starts = {{}, {{"upperarm.abd", -side * 90}}, {{"upperarm.flex", 90}}, {{"upperarm.flex", 170}},
              {{"upperarm.flex", 45}, {"upperarm.abd", -side * 45}, {"forearm.flex", 60}},
              {{"upperarm.abd", -side * 45}, {"forearm.flex", 100}}, {{"upperarm.flex", 60}, {"forearm.flex", 120}},
              {{"upperarm.abd", -side * 140}}};
  } else {
    starts = {{}, {{"neck.flex", 30}}, {{"neck.flex", -30}}};
  }
  const int num_starts = std::min<int>(starts.size(), std::max(1, options_.init_starts_per_chain));
  const std::string prefix = left ? "l_" : (root_name.rfind("r_", 0) == 0 ? "r_" : "");
  Pose best = *pose;
  double best_score = 1e30;
  for (int s = 0; s < num_starts; ++s) {
    Pose q = *pose;
    for (int p : chain)
      for (int d : model_.parts()[p].dofs) q.joint_angles_rad[d] = 0;
    for (const auto& [name, deg] : starts[s]) {
      const int d = model_.DofIndex(prefix + name);
      if (d >= 0) q.joint_angles_rad[d] = deg * D;
    }
    q.ClampToLimits(model_);
    *iterations += Fit(active, free, 15, &q).iterations;
    const double score = Disagreement(q, &active);
    if (score < best_score) best_score = score, best = q;
  }
  *pose = best;
  *placed = active;
  return best_score;
}

InitResult Initializer::Run(const std::vector<cv::Mat>& masks) {
  InitResult res;
  Prepare(masks, nullptr);
  const int N = static_cast<int>(rig_.cameras.size());
  // 1. Root position from the rays through the silhouette centroids.
  Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  int views = 0;
  for (int c = 0; c < N; ++c) {
    const cv::Moments m = cv::moments(masks[c], true);
    if (m.m00 < 50) continue;
    const Eigen::Vector2d centroid(m.m10 / m.m00, m.m01 / m.m00);
    const Eigen::Vector3d d = rig_.cameras[c].RayDirectionInWorld(centroid).normalized();
    const Eigen::Matrix3d P = Eigen::Matrix3d::Identity() - d * d.transpose();
    A += P;
    b += P * rig_.cameras[c].center_in_world();
    ++views;
  }
  if (views < 2) {
    res.message = "initialisation needs a silhouette in at least 2 cameras, found " + std::to_string(views);
    return res;
  }
  const Eigen::Vector3d centroid = A.ldlt().solve(b);
  // Model centroid (cone-volume weighted) relative to the root, in the zero pose.
  Pose zero = Pose::Zero(model_);
  ForwardKinematics(model_, zero, &fk_, false);
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  double vol = 0;
  for (int p = 0; p < model_.num_parts(); ++p) {
    const Cone& c = model_.parts()[p].cone;
    const double v = c.a * c.b * (c.z2 - c.z1);
    sum += v * (fk_.world_from_part[p] * (c.part_from_cone * Eigen::Vector3d(0, 0, 0.5 * (c.z1 + c.z2))));
    vol += v;
  }
  const Eigen::Vector3d offset = sum / vol - zero.root_translation_m;

  // 2. Heading search with the torso.
  const int n = model_.num_params();
  const std::vector<int> torso = TorsoParts(model_);
  std::vector<bool> torso_active(model_.num_parts(), false), torso_free(n, false);
  for (int p : torso) {
    torso_active[p] = true;
    for (int d : model_.parts()[p].dofs) torso_free[BodyModel::kRootParams + d] = true;
  }
  for (int j = 0; j < 6; ++j) torso_free[j] = true;
  struct Candidate {
    Pose pose;
    double cost;
    double heading;
  };
  std::vector<Candidate> cands;
  const int H = std::max(1, options_.init_heading_samples);
  for (int h = 0; h < H; ++h) {
    Pose q = zero;
    const double heading = 2 * M_PI * h / H;
    q.root_rotation = RotationFromVector(Eigen::Vector3d(0, 0, heading));
    q.root_translation_m = centroid - q.root_rotation * offset;
    res.iterations += Fit(torso_active, torso_free, 12, &q).iterations;
    FitStats st;
    problem_.Evaluate(q, false, &st);
    const Eigen::Vector3d fwd = q.root_rotation * Eigen::Vector3d::UnitY();
    cands.push_back({q, st.cost, std::atan2(fwd.y(), fwd.x())});
  }
  std::sort(cands.begin(), cands.end(), [](const Candidate& a, const Candidate& b) { return a.cost < b.cost; });
  std::vector<Candidate> chosen = {cands[0]};
  for (size_t i = 1; i < cands.size(); ++i)
    if (std::abs(std::remainder(cands[i].heading - cands[0].heading, 2 * M_PI)) > M_PI / 2) {
      chosen.push_back(cands[i]);
      break;
    }

  // 3-4. Limbs chain by chain, then everything, for each candidate.
  const std::vector<std::vector<int>> chains = LimbChains(model_);
  std::vector<bool> all_active(model_.num_parts(), true), all_free(n, true);
  std::vector<std::pair<double, Pose>> finals;
  for (Candidate& cand : chosen) {
    std::vector<bool> placed = torso_active;
    Pose q = cand.pose;
    for (const auto& chain : chains) FitChainFromStarts(chain, &placed, &q, &res.iterations);
    res.iterations += Fit(all_active, all_free, 40, &q).iterations;
    finals.push_back({Disagreement(q), q});
  }
  std::sort(finals.begin(), finals.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  res.pose = finals[0].second;
  res.disagreement = finals[0].first;
  if (finals.size() > 1) {
    res.swap_pose = finals[1].second;
    res.swap_disagreement = finals[1].first;
  } else {
    res.swap_pose = res.pose;
    res.swap_disagreement = res.disagreement;
  }
  problem_.active_parts = all_active;
  problem_.occluders = all_active;
  problem_.UpdateVisibility(res.pose);
  FitStats st;
  problem_.Evaluate(res.pose, false, &st);
  res.rms_px = st.rms_px;
  res.ok = true;
  return res;
}

}  // namespace conetrack::tracker
