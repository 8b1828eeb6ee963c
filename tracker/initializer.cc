#include "tracker/initializer.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>

namespace conetrack::tracker {
namespace {

constexpr int kStep = 2;  // subsampling of the silhouette-disagreement score
// The disagreement's predicted silhouettes: the raster its thresholds were tuned on (visibility.h).
constexpr PredictedSilhouettes::RasterMode kRaster = PredictedSilhouettes::RasterMode::kCentresAndEdges;
// A mirrored swap or a chain re-fit must lower the disagreement by this much to be kept: smaller gains are within
// what the hull-based score cannot resolve (clean 115_06, frame 0: 0.1523 -> 0.1517 with a worse arm, 19 -> 29 mm;
// the wrong leg of 09_01 frame 0: 0.257 -> 0.118).
constexpr double kRefineMargin = 0.01;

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
    : model_(model),
      rig_(rig),
      options_(options),
      twist_soft_limit_(TwistSoftLimitWeights(model, options)),
      problem_(model, rig),
      lm_(model.num_params()),
      fk_(model) {
  problem_.options = ContourFitOptionsFrom(options);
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
    silhouettes_.Rasterise(static_cast<int>(c), use, rois_[c].tl(), kStep, obs.size(), &predicted_small_, kRaster);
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
  if (recovering_) {
    // Recovery: the rest of the body is placed and held; only the parts that move enter the cost (the others
    // still occlude), with at most two visibility updates per fit: the same minimum at a fraction of the cost.
    for (int p = 0; p < model_.num_parts(); ++p) {
      bool moves = false;
      for (int j = 0; j < model_.num_params() && !moves; ++j) moves = free[j] && model_.ParamMovesPart(j, p);
      problem_.active_parts[p] = active[p] && moves;
    }
    lo.max_visibility_updates = 2;
    max_iterations = std::min(max_iterations, 10);
  }
  lo.max_iterations = max_iterations;
  lo.function_tolerance = options_.function_tolerance;
  lo.step_tolerance = options_.step_tolerance;
  lo.initial_lambda = 1e-2;
  lo.prior_weight = 0.1 * options_.prior_weight;
  lo.max_step_rad = options_.max_step_rad;
  if (options_.twist_soft_limit_init == TwistSoftLimitInit::kAllFits ||
      (options_.twist_soft_limit_init == TwistSoftLimitInit::kFinalFits &&
       std::all_of(free.begin(), free.end(), [](bool f) { return f; })))
    lo.soft_limit = twist_soft_limit_;
  lo.soft_limit_margin = options_.twist_soft_limit_margin;
  lo.diagonal_floor = options_.lm_diagonal_floor;
  lo.min_lambda = options_.lm_min_lambda;
  return lm_.Solve(&problem_, lo, free, pose);
}

double Initializer::FitChainFromStarts(const std::vector<int>& chain, std::vector<bool>* placed, Pose* pose,
                                       int* iterations, bool keep_current) {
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
  if (root_name.find("thigh") != std::string::npos) {  // running / walking strides: the shin folded back
    starts.push_back({{"thigh.flex", -25}, {"shin.flex", -100}});
    starts.push_back({{"thigh.flex", 40}, {"shin.flex", -110}});
  }
  const int num_starts = recovering_ ? static_cast<int>(starts.size())
                                     : std::min<int>(starts.size(), std::max(1, options_.init_starts_per_chain));
  const std::string prefix = left ? "l_" : (root_name.rfind("r_", 0) == 0 ? "r_" : "");
  Pose best = *pose;
  double best_score = 1e30;
  if (keep_current) {
    Pose q = *pose;
    *iterations += Fit(active, free, 15, &q).iterations;
    best_score = Disagreement(q, &active);
    best = q;
  }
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

bool Initializer::SwapMirrored(const std::vector<int>& a, const std::vector<int>& b, Pose* pose) const {
  std::vector<int> da, db;
  for (int p : a) da.insert(da.end(), model_.parts()[p].dofs.begin(), model_.parts()[p].dofs.end());
  for (int p : b) db.insert(db.end(), model_.parts()[p].dofs.begin(), model_.parts()[p].dofs.end());
  if (da.size() != db.size() || da.empty()) return false;
  auto partner = [](const std::string& n) {
    if (n.rfind("l_", 0) == 0) return "r_" + n.substr(2);
    if (n.rfind("r_", 0) == 0) return "l_" + n.substr(2);
    return std::string();
  };
  for (size_t i = 0; i < da.size(); ++i)
    if (partner(model_.dofs()[da[i]].name) != model_.dofs()[db[i]].name) return false;
  Pose q = *pose;
  for (size_t i = 0; i < da.size(); ++i) {
    // Reflection through x = 0: a rotation about x is unchanged, one about y or z changes sign.
    const double sa = std::abs(model_.dofs()[da[i]].axis_in_part.x()) > 0.9 ? 1.0 : -1.0;
    const double sb = std::abs(model_.dofs()[db[i]].axis_in_part.x()) > 0.9 ? 1.0 : -1.0;
    q.joint_angles_rad[da[i]] = sa * pose->joint_angles_rad[db[i]];
    q.joint_angles_rad[db[i]] = sb * pose->joint_angles_rad[da[i]];
  }
  q.ClampToLimits(model_);
  *pose = q;
  return true;
}

double Initializer::TryMirroredPairs(const std::vector<bool>& active, Pose* pose, int* iterations) {
  double best = Disagreement(*pose, &active);
  const std::vector<std::vector<int>> chains = LimbChains(model_);
  for (size_t i = 0; i < chains.size(); ++i)
    for (size_t j = i + 1; j < chains.size(); ++j) {
      Pose q = *pose;
      if (!SwapMirrored(chains[i], chains[j], &q)) continue;
      *iterations += Fit(active, ChainPairDofs(chains[i], chains[j]), 15, &q).iterations;
      const double score = Disagreement(q, &active);
      if (score < best - kRefineMargin) best = score, *pose = q;
    }
  return best;
}

std::vector<double> Initializer::ChainSupport(const Pose& pose, const std::vector<std::vector<int>>& chains) {
  ForwardKinematics(model_, pose, &fk_, false);
  silhouettes_.Compute(model_, fk_, rig_);
  const int K = static_cast<int>(chains.size());
  std::vector<bool> rest(model_.num_parts(), true);
  std::vector<std::vector<bool>> use(K, std::vector<bool>(model_.num_parts(), false));
  for (int k = 0; k < K; ++k)
    for (int p : chains[k]) use[k][p] = true, rest[p] = false;
  std::vector<double> own(K, 0), unique_observed(K, 0);
  chain_small_.resize(K);
  for (size_t c = 0; c < rig_.cameras.size(); ++c) {
    const cv::Mat& obs = observed_small_[c];
    for (int k = 0; k < K; ++k)
      silhouettes_.Rasterise(static_cast<int>(c), &use[k], rois_[c].tl(), kStep, obs.size(), &chain_small_[k],
                             kRaster);
    silhouettes_.Rasterise(static_cast<int>(c), &rest, rois_[c].tl(), kStep, obs.size(), &predicted_small_, kRaster);
    for (int y = 0; y < obs.rows; ++y) {
      const unsigned char* o = obs.ptr<unsigned char>(y);
      const unsigned char* r = predicted_small_.ptr<unsigned char>(y);
      for (int x = 0; x < obs.cols; ++x) {
        int covering = r[x] ? 1 : 0, last = -1;
        for (int k = 0; k < K; ++k)
          if (chain_small_[k].ptr<unsigned char>(y)[x]) ++covering, last = k, ++own[k];
        if (covering == 1 && last >= 0 && o[x]) ++unique_observed[last];
      }
    }
  }
  std::vector<double> support(K);
  for (int k = 0; k < K; ++k) support[k] = own[k] > 0 ? unique_observed[k] / own[k] : 0.0;
  return support;
}

std::vector<int> Initializer::ChainsBySupport(const Pose& pose, const std::vector<std::vector<int>>& chains) {
  const std::vector<double> support = ChainSupport(pose, chains);
  std::vector<int> order(chains.size());
  for (size_t k = 0; k < order.size(); ++k) order[k] = static_cast<int>(k);
  std::sort(order.begin(), order.end(), [&](int a, int b) { return support[a] < support[b]; });
  return order;
}

std::vector<bool> Initializer::ChainPairDofs(const std::vector<int>& a, const std::vector<int>& b) const {
  std::vector<bool> free(model_.num_params(), false);
  for (const auto* ch : {&a, &b})
    for (int p : *ch)
      for (int d : model_.parts()[p].dofs) free[BodyModel::kRootParams + d] = true;
  return free;
}

double Initializer::RefitLeastSupported(const std::vector<std::vector<int>>& chains, int count, Pose* pose,
                                        int* iterations) {
  const std::vector<bool> all_active(model_.num_parts(), true), all_free(model_.num_params(), true);
  const double before = Disagreement(*pose);
  Pose q = *pose;
  recovering_ = true;
  const std::vector<int> order = ChainsBySupport(q, chains);
  for (int t = 0; t < std::min<int>(count, static_cast<int>(order.size())); ++t) {
    std::vector<bool> placed = all_active;
    FitChainFromStarts(chains[order[t]], &placed, &q, iterations, /*keep_current=*/true);
  }
  recovering_ = false;
  *iterations += Fit(all_active, all_free, 20, &q).iterations;
  const double after = Disagreement(q);
  if (std::getenv("CONETRACK_INIT_TRACE"))
    std::fprintf(stderr, "init: re-fit of the %d least supported chains: disagreement %.4f -> %.4f\n", count, before,
                 after);
  if (after < before - kRefineMargin) {
    *pose = q;
    return after;
  }
  return before;
}

FitStats Initializer::ContourStats(const Pose& pose) {
  problem_.active_parts.assign(model_.num_parts(), true);
  problem_.occluders.assign(model_.num_parts(), true);
  problem_.UpdateVisibility(pose);
  FitStats st;
  problem_.Evaluate(pose, false, &st);
  return st;
}

double Initializer::ContourRms(const Pose& pose) { return ContourStats(pose).rms_px; }

int Initializer::RefitChainThenAll(const std::vector<bool>& free, Pose* pose) {
  const std::vector<bool> all_active(model_.num_parts(), true), all_free(model_.num_params(), true);
  recovering_ = true;
  int iterations = Fit(all_active, free, 15, pose).iterations;
  recovering_ = false;
  return iterations + Fit(all_active, all_free, 20, pose).iterations;
}

double Initializer::TryTwistAlternatives(Pose* pose, int* iterations) {
  double best = Disagreement(*pose);
  const double D = M_PI / 180;
  for (const std::vector<int>& chain : LimbChains(model_)) {
    int twist = -1, hand_flex = -1;
    for (int p : chain) {  // DOF names are "<part>.<dof>" (body_model.h)
      const std::string& part = model_.parts()[p].name;
      if (part.find("forearm") != std::string::npos) twist = model_.DofIndex(part + ".twist");
      if (part.find("hand") != std::string::npos) hand_flex = model_.DofIndex(part + ".flex");
    }
    if (twist < 0) continue;
    const std::vector<bool> free = ChainPairDofs(chain, {});
    const Pose current = *pose;
    Pose best_pose = current;
    // The same two re-fits from the current configuration set the bar: an alternative must beat what the extra
    // iterations alone reach (elsewhere in the body), not only the pose it started from.
    auto refit = [&](Pose* q) { *iterations += RefitChainThenAll(free, q); };
    Pose reference = current;
    refit(&reference);
    double bar = std::min(best, Disagreement(reference));
    for (double delta_deg : {60.0, -60.0, 90.0, -90.0}) {
      Pose q = current;
      q.joint_angles_rad[twist] += delta_deg * D;
      if (hand_flex >= 0) q.joint_angles_rad[hand_flex] = -q.joint_angles_rad[hand_flex];
      q.ClampToLimits(model_);
      if (std::abs(q.joint_angles_rad[twist] - current.joint_angles_rad[twist]) < 20 * D) continue;  // at a limit
      refit(&q);
      const double score = Disagreement(q);
      if (std::getenv("CONETRACK_INIT_TRACE"))
        std::fprintf(stderr,
                     "init: %s %+.0f deg (%.1f -> %.1f deg after the fit): disagreement %.4f (to beat %.4f), "
                     "contour rms %.3f (re-fitted current %.3f)\n",
                     model_.dofs()[twist].name.c_str(), delta_deg, current.joint_angles_rad[twist] / D,
                     q.joint_angles_rad[twist] / D, score, bar, ContourRms(q), ContourRms(reference));
      if (score < bar - options_.init_twist_margin) bar = best = score, best_pose = q;
    }
    *pose = best_pose;
  }
  return best;
}

double Initializer::PreferSmallTwist(Pose* pose, int* iterations) {
  const double D = M_PI / 180;
  // The contour RMS with the tracking's twist soft limits added (the cost the tracking will minimise from
  // here): sqrt((sum D^2 + sum_d w_d e_d^2) / n). A mirrored branch held at the hard limits pays for it.
  const std::vector<double> soft = TwistSoftLimitWeights(model_, options_);
  auto penalised_rms = [&](const Pose& q) {
    const FitStats st = ContourStats(q);
    double penalty = 0;
    for (size_t d = 0; d < soft.size(); ++d) {
      const double e = SoftLimitExcess(model_.dofs()[d], options_.twist_soft_limit_margin, q.joint_angles_rad[d]);
      penalty += soft[d] * e * e;
    }
    return std::sqrt(st.rms_px * st.rms_px + penalty / std::max(1, st.num_points));
  };
  for (const std::vector<int>& chain : LimbChains(model_)) {
    int twist = -1;
    std::vector<int> hand;  // the DOFs of the part(s) the forearm carries: negated in the mirrored start
    for (int p : chain) {  // DOF names are "<part>.<dof>" (body_model.h)
      const std::string& part = model_.parts()[p].name;
      if (part.find("forearm") != std::string::npos) twist = model_.DofIndex(part + ".twist");
    }
    if (twist < 0) continue;
    const int forearm = model_.dofs()[twist].part;
    for (int p : chain)
      if (p != forearm && model_.ParamMovesPart(BodyModel::kRootParams + twist, p))
        for (int d = 0; d < model_.num_joint_dofs(); ++d)
          if (model_.dofs()[d].part == p) hand.push_back(d);
    const std::vector<bool> free = ChainPairDofs(chain, {});
    auto refit = [&](Pose* q) { *iterations += RefitChainThenAll(free, q); };
    // The candidates: the pose as it is, the same after the two re-fits (the bar the extra iterations alone
    // reach), and the re-fits from the mirrored start and from the twist at 0 with the hand straight.
    const double theta = pose->joint_angles_rad[twist];
    std::vector<Pose> cands = {*pose, *pose};
    refit(&cands[1]);
    Pose mirror = *pose;
    mirror.joint_angles_rad[twist] = theta - std::copysign(M_PI, theta);
    for (int d : hand) mirror.joint_angles_rad[d] = -mirror.joint_angles_rad[d];
    mirror.ClampToLimits(model_);
    Pose rest = *pose;
    rest.joint_angles_rad[twist] = 0;
    for (int d : hand) rest.joint_angles_rad[d] = 0;
    for (Pose* q : {&mirror, &rest}) {
      refit(q);
      cands.push_back(*q);
    }
    std::vector<double> rms(cands.size()), dis(cands.size());
    double best_rms = 1e300, best_dis = 1e300;
    for (size_t i = 0; i < cands.size(); ++i) {
      rms[i] = penalised_rms(cands[i]);
      dis[i] = Disagreement(cands[i]);
      best_rms = std::min(best_rms, rms[i]);
      best_dis = std::min(best_dis, dis[i]);
    }
    // Among the candidates that explain the silhouettes as well as the best (score within the relative
    // tolerance, disagreement within its absolute one), the branch of the smallest |twist|: the candidates within
    // 60 deg of that twist. Within the branch the silhouettes hardly tell the twist (a 15 deg change moves the
    // RMS by < 1 %), so the pose's own fit (candidate 0 or 1) is kept when it is in that branch, else the lowest
    // score.
    std::vector<int> eligible;
    for (size_t i = 0; i < cands.size(); ++i)
      if (rms[i] <= best_rms * (1 + options_.init_twist_rms_tolerance) &&
          dis[i] <= best_dis + options_.init_twist_disagreement_tolerance)
        eligible.push_back(static_cast<int>(i));
    int pick = -1;
    if (!eligible.empty()) {
      auto twist_of = [&](int i) { return cands[i].joint_angles_rad[twist]; };
      const int smallest = *std::min_element(eligible.begin(), eligible.end(), [&](int a, int b) {
        return std::abs(twist_of(a)) < std::abs(twist_of(b));
      });
      for (int i : eligible) {
        if (std::abs(twist_of(i) - twist_of(smallest)) > 60 * D) continue;
        const bool own = i <= 1, pick_own = pick >= 0 && pick <= 1;
        if (pick < 0 || (own && !pick_own) || (own == pick_own && rms[i] < rms[pick])) pick = i;
      }
    }
    // None both as good in score and in disagreement as the best ones: no evidence to change the branch; the
    // pose or its re-fit, whichever disagrees less.
    if (pick < 0) pick = dis[1] < dis[0] ? 1 : 0;
    if (std::getenv("CONETRACK_INIT_TRACE"))
      for (size_t i = 0; i < cands.size(); ++i)
        std::fprintf(stderr,
                     "init: %s candidate %zu (%s): twist %.1f deg, contour rms %.3f (with the soft limits %.3f), "
                     "disagreement %.4f%s\n",
                     model_.dofs()[twist].name.c_str(), i,
                     i == 0 ? "as is" : i == 1 ? "re-fitted" : i == 2 ? "mirrored start" : "twist-0 start",
                     cands[i].joint_angles_rad[twist] / D, ContourRms(cands[i]), rms[i], dis[i],
                     static_cast<int>(i) == pick ? " <-" : "");
    *pose = cands[pick];
  }
  return Disagreement(*pose);
}

InitResult Initializer::Recover(const std::vector<cv::Mat>& masks, const Pose& pose) {
  InitResult res;
  Prepare(masks, nullptr);
  recovering_ = true;
  const std::vector<bool> all_active(model_.num_parts(), true), all_free(model_.num_params(), true);
  res.swap_pose = pose;
  res.swap_disagreement = Disagreement(pose);
  const std::vector<std::vector<int>> chains = LimbChains(model_);
  // The chains least supported by the observation first: a limb folded into the torso, or lying on the other
  // leg, explains (almost) no observed pixel that the rest of the body does not explain already.
  const std::vector<int> order = ChainsBySupport(pose, chains);
  Pose q = pose;
  const int tries = std::min<int>(2, static_cast<int>(order.size()));
  for (int t = 0; t < tries; ++t) {
    std::vector<bool> placed = all_active;
    FitChainFromStarts(chains[order[t]], &placed, &q, &res.iterations, /*keep_current=*/true);
  }
  // The least supported chain may have taken its partner's silhouette: try the pair swapped.
  const std::string& worst = model_.parts()[chains[order[0]][0]].name;
  for (size_t k = 0; k < chains.size(); ++k) {
    const std::string& other = model_.parts()[chains[k][0]].name;
    if (static_cast<int>(k) == order[0] || worst.size() < 3 || other.size() < 3 || worst.substr(2) != other.substr(2))
      continue;
    Pose sw = q;
    if (!SwapMirrored(chains[order[0]], chains[k], &sw)) continue;
    res.iterations += Fit(all_active, ChainPairDofs(chains[order[0]], chains[k]), 15, &sw).iterations;
    if (Disagreement(sw) < Disagreement(q)) q = sw;
  }
  recovering_ = false;
  res.iterations += Fit(all_active, all_free, 20, &q).iterations;
  res.pose = q;
  res.disagreement = Disagreement(q);
  problem_.active_parts = all_active;
  problem_.occluders = all_active;
  problem_.UpdateVisibility(q);
  FitStats st;
  problem_.Evaluate(q, false, &st);
  res.rms_px = st.rms_px;
  res.ok = true;
  return res;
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
  // More headings, each more than 60 degrees from those kept: with the limbs spread (a running stride) the torso
  // alone can prefer a heading 90 degrees off (seen on CMU 09_01, frame 0).
  for (size_t i = 1; i < cands.size() && static_cast<int>(chosen.size()) < options_.init_heading_candidates; ++i) {
    bool far = true;
    for (const Candidate& c : chosen)
      far = far && std::abs(std::remainder(cands[i].heading - c.heading, 2 * M_PI)) > M_PI / 3;
    if (far) chosen.push_back(cands[i]);
  }

  // 3-4. Limbs chain by chain, then everything, for each candidate.
  const std::vector<std::vector<int>> chains = LimbChains(model_);
  std::vector<bool> all_active(model_.num_parts(), true), all_free(n, true);
  std::vector<std::pair<double, Pose>> finals;
  for (Candidate& cand : chosen) {
    std::vector<bool> placed = torso_active;
    Pose q = cand.pose;
    for (const auto& chain : chains) FitChainFromStarts(chain, &placed, &q, &res.iterations);
    // Legs (and arms) placed one after the other can take each other's silhouettes (a running stride):
    // try each pair swapped and mirrored.
    if (options_.init_refine_chains) TryMirroredPairs(all_active, &q, &res.iterations);
    res.iterations += Fit(all_active, all_free, 40, &q).iterations;
    // The least supported chains re-fitted from every start, as in Recover(): a leg fitted on the other leg's
    // silhouette, an arm inside the torso.
    if (options_.init_refine_chains) RefitLeastSupported(chains, 2, &q, &res.iterations);
    if (options_.init_twist_alternatives) TryTwistAlternatives(&q, &res.iterations);
    finals.push_back({Disagreement(q), q});
    if (std::getenv("CONETRACK_INIT_TRACE"))
      std::fprintf(stderr, "init candidate heading %.1f deg torso cost %.1f -> disagreement %.4f\n",
                   cand.heading * 180 / M_PI, cand.cost, finals.back().first);
  }
  std::sort(finals.begin(), finals.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  // The winner's forearm twists: the mirrored (half-turn) solution of a flat hand on a nearly round forearm
  // casts the same silhouettes; of equally good fits the branch of the smaller twist is taken.
  if (options_.init_prefer_small_twist) finals[0].first = PreferSmallTwist(&finals[0].second, &res.iterations);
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
