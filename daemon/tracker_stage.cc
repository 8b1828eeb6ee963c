#include "daemon/tracker_stage.h"

#include <cmath>

namespace conetrack::daemon {
namespace {

TrackStatus FromTracker(tracker::TrackStatus s) {
  switch (s) {
    case tracker::TrackStatus::kInitialising: return TrackStatus::kInitialising;
    case tracker::TrackStatus::kTracking: return TrackStatus::kTracking;
    case tracker::TrackStatus::kLost: return TrackStatus::kLost;
    case tracker::TrackStatus::kReinitialising: return TrackStatus::kReinitialising;
  }
  return TrackStatus::kNoData;
}

std::vector<double> ToStd(const Eigen::VectorXd& v) { return std::vector<double>(v.data(), v.data() + v.size()); }

tracker::Pose FromStd(const std::vector<double>& p) {
  return tracker::Pose::FromVector(Eigen::Map<const Eigen::VectorXd>(p.data(), static_cast<Eigen::Index>(p.size())));
}

}  // namespace

TrackerStage::TrackerStage(tracker::BodyModel model, calib::Rig rig, const TrackerConfig& config, int roi_margin_px)
    : model_(std::move(model)), rig_(std::move(rig)) {
  options_.max_iterations = config.max_iterations;
  options_.use_sliding = config.sliding_term;
  options_.lost_rms_px = config.lost_rms_px;
  options_.coverage_lost_fraction = config.coverage_lost_fraction;
  options_.reverse_weight = config.reverse_weight;
  options_.visibility_update_displacement_px = config.rematch_px;
  options_.coverage_hull_lost_m3 = config.coverage_hull_l / 1000;
  options_.twist_soft_limit_weight = config.twist_soft_limit;
  options_.init_prefer_small_twist = config.init_small_twist;
  options_.rest_prior_model_scales = config.rest_model_scales;
  options_.coverage_recovery = config.coverage_recovery;
  options_.rms_jump_recovery_factor = config.rms_jump_recovery;
  options_.second_start_rms_factor = config.second_start;
  options_.roll_flip_interval = config.roll_flip;
  init_from_truth_ = config.init == "ground_truth";
  options_.auto_reinitialise = !init_from_truth_;
  options_.roi_margin_px = roi_margin_px;
  recovery_buffer_ = config.recovery_buffer;
  if (!config.coverage_recovery || config.coverage_lost_fraction <= 0) {
    recovery_ = Recovery::kOff;
  } else if (!config.async_recovery) {
    recovery_ = Recovery::kInline;
  } else {
    recovery_ = Recovery::kAsync;
    // The worker recovers with these options (coverage_recovery on); the main tracker only measures.
    AsyncRecovery::Options ao;
    ao.max_buffered_frames = config.recovery_buffer;
    async_ = std::make_unique<AsyncRecovery>(std::make_unique<TrackerRecoveryEngine>(model_, rig_, options_), ao);
    options_.coverage_recovery = false;
    // A loss is re-initialised by the worker (async_reinitialise), else inline by the main tracker.
    async_reinitialise_ = config.async_reinitialise && !init_from_truth_;
    if (async_reinitialise_) options_.auto_reinitialise = false;
  }
}

TrackerStage::~TrackerStage() = default;

void TrackerStage::Reset() {
  trackers_.clear();
  current_subset_ = 0;
  have_pose_ = false;
  have_good_pose_ = false;
  force_set_pose_ = false;
  waiting_ = false;
  if (async_) async_->Cancel();
}

void TrackerStage::UseScriptedRecovery() {
  if (recovery_ != Recovery::kAsync) return;
  async_.reset();
  recovery_ = Recovery::kScripted;
}

void TrackerStage::ApplyPose(const tracker::Pose& pose) {
  last_pose_ = pose;
  have_pose_ = true;
  force_set_pose_ = true;
}

void TrackerStage::SkipNextFit() { skip_next_ = true; }

void TrackerStage::ApplyRecordedHandover(const std::vector<double>& params) {
  if (static_cast<int>(params.size()) == model_.num_params()) ApplyPose(FromStd(params));
}

const char* TrackerStage::recovery_mode() const {
  switch (recovery_) {
    case Recovery::kOff: return "off";
    case Recovery::kInline: return "inline";
    case Recovery::kAsync: return "async";
    case Recovery::kScripted: return "scripted";
  }
  return "?";
}

nlohmann::json TrackerStage::RecoveryStatus() const {
  nlohmann::json j = {{"mode", recovery_mode()}};
  if (!async_) return j;
  const AsyncRecovery::Stats s = async_->stats();
  auto r1 = [](double v) { return std::round(v * 10) / 10; };
  j["started"] = s.started;
  j["handed_over"] = s.handed_over;
  j["reinit_started"] = s.reinit_started;
  j["reinit_handed_over"] = s.reinit_handed_over;
  j["rejected"] = s.rejected;
  j["not_better"] = s.not_better;
  j["lost_in_catch_up"] = s.lost_in_catch_up;
  j["abandoned"] = s.abandoned;
  j["catch_up_frames"] = s.catch_up_frames;
  j["running"] = s.running;
  j["buffered"] = s.buffered;
  j["max_buffered"] = s.max_buffered;
  j["buffer_capacity"] = recovery_buffer_;
  j["last_recover_ms"] = r1(s.last_recover_ms);
  j["max_recover_ms"] = r1(s.max_recover_ms);
  return j;
}

TrackerStage::Output TrackerStage::Track(const std::vector<cv::Mat>& masks, const std::vector<double>& ground_truth) {
  Output out;
  bool seeded = false;
  if (init_from_truth_ && !have_pose_ && static_cast<int>(ground_truth.size()) == model_.num_params()) {
    last_pose_ = FromStd(ground_truth);
    have_pose_ = true;
    seeded = true;
    if (async_) async_->Cancel();
  }
  // A finished recovery, caught up to the last frame fitted: start this set from its pose.
  if (async_ && have_pose_ && !seeded) {
    if (auto h = async_->TakeHandover(seq_)) {
      // Applied through the parameter vector, exactly as a replay applies the
      // recorded event (the root rotation matrix rebuilt from its rotation
      // vector differs from the worker's in the last bits).
      out.handover_params = ToStd(h->pose.ToVector());
      ApplyRecordedHandover(out.handover_params);
      waiting_ = false;
      out.handed_over = true;
    }
  }
  uint64_t subset = 0;
  std::vector<cv::Mat> used;
  for (std::size_t i = 0; i < masks.size() && i < 64; ++i) {
    if (!masks[i].empty()) {
      subset |= uint64_t{1} << i;
      used.push_back(masks[i]);
    }
  }
  out.cameras_used = static_cast<int>(used.size());
  if (used.size() < 2) {  // one view cannot constrain depth
    out.status = TrackStatus::kNoData;
    if (have_pose_) out.params = ToStd(last_pose_.ToVector());
    return out;
  }
  // Lost, with the worker re-initialising: no fit (a fit from a stale pose
  // costs 100-200 ms and explains nothing); the set goes to the worker's
  // catch-up and is published as lost at the last good pose. Replay: where
  // the live tracker did so (recorded "recovery_wait" events).
  const bool skip = recovery_ == Recovery::kAsync ? waiting_ && async_->running() : skip_next_;
  skip_next_ = false;
  if (skip) {
    const uint64_t id = ++seq_;
    if (async_) async_->AddFrame(id, subset, used, 1.0);
    out.status = TrackStatus::kLost;
    out.params = ToStd(last_good_pose_.ToVector());
    out.waited = true;
    return out;
  }
  waiting_ = false;
  auto it = trackers_.find(subset);
  if (it == trackers_.end()) {
    calib::Rig sub;
    sub.world_frame = rig_.world_frame;
    for (std::size_t i = 0; i < masks.size(); ++i) {
      if (subset & (uint64_t{1} << i)) sub.cameras.push_back(rig_.cameras[i]);
    }
    it = trackers_.emplace(subset, std::make_unique<tracker::Tracker>(model_, sub, options_)).first;
    if (have_pose_) it->second->SetPose(last_pose_);
  } else if ((subset != current_subset_ || seeded || force_set_pose_) && have_pose_) {
    it->second->SetPose(last_pose_);
  }
  force_set_pose_ = false;
  current_subset_ = subset;
  tracker::FrameResult r = it->second->Track(used);
  const uint64_t id = ++seq_;
  const bool lost = r.status != tracker::TrackStatus::kTracking;
  if (async_) {
    // For the worker's "better" test a lost main fit scores 1 (nothing explained).
    const double score = lost ? 1.0 : r.unexplained_fraction;
    if (r.initialised) {
      async_->Cancel();  // the main tracker initialised: a running recovery's starting point is gone
    } else if (async_->running()) {
      async_->AddFrame(id, subset, used, score);
    } else if (lost && async_reinitialise_) {
      out.recovery_started = async_->Start(id, subset, used, r.pose, score, /*reinitialise=*/true);
    } else if (r.coverage_lost && !lost) {
      out.recovery_started = async_->Start(id, subset, used, r.pose, score);
    }
  }
  last_pose_ = r.pose;
  have_pose_ = true;
  if (!lost) {
    last_good_pose_ = r.pose;
    have_good_pose_ = true;
  } else if ((recovery_ == Recovery::kAsync || recovery_ == Recovery::kScripted) && !init_from_truth_ &&
             have_good_pose_ && !r.initialised) {
    // The main tracker forgot its pose (auto_reinitialise off): go on from the
    // last good one while the worker re-initialises (no stall here).
    last_pose_ = last_good_pose_;
    force_set_pose_ = true;
    waiting_ = recovery_ == Recovery::kAsync && async_->running();
  }
  // Without automatic re-initialisation the tracker forgets its pose on a
  // loss; the next frame then starts from the ground truth again.
  if (init_from_truth_ && r.status == tracker::TrackStatus::kLost) have_pose_ = false;
  out.params = ToStd(r.pose.ToVector());
  out.status = FromTracker(r.status);
  out.rms_px = r.rms_px;
  out.iterations = r.iterations;
  out.ms_distance = r.ms_distance_transform;
  out.ms_fit = r.ms_fit;
  out.coverage_lost = r.coverage_lost;
  out.second_start = r.second_start;
  out.rms_jump = r.rms_jump;
  out.roll_flip = r.roll_flip_kept ? 2 : r.roll_flip ? 1 : 0;
  out.unexplained = r.unexplained_fraction;
  return out;
}

void TrackerStage::PartsAndJoints(const std::vector<double>& params, std::vector<PartPose>* parts,
                                  std::vector<Eigen::Vector3d>* joints_m) const {
  parts->clear();
  joints_m->clear();
  if (static_cast<int>(params.size()) != model_.num_params()) return;
  tracker::KinematicsData fk(model_);
  tracker::ForwardKinematics(model_, FromStd(params), &fk);
  for (const auto& w : fk.world_from_part) {
    PartPose p;
    p.rotation = Eigen::Quaterniond(w.rotation());
    p.translation_m = w.translation();
    parts->push_back(p);
  }
  *joints_m = tracker::JointCentres(fk);
}

SkeletonInfo TrackerStage::Skeleton() const {
  SkeletonInfo s;
  for (const auto& p : model_.parts()) {
    s.part_names.push_back(p.name);
    s.parents.push_back(p.parent);
    s.joint_in_parent_m.push_back(p.parent < 0 ? Eigen::Vector3d::Zero() : p.joint_in_parent);
    s.end_in_part_m.push_back(p.cone.part_from_cone * Eigen::Vector3d(0, 0, p.cone.z2));
  }
  s.param_names = model_.ParamNames();
  return s;
}

double JointCentreErrorMm(const tracker::BodyModel& model, const std::vector<double>& a,
                          const std::vector<double>& b) {
  if (a.size() != b.size() || static_cast<int>(a.size()) != model.num_params()) return -1;
  tracker::KinematicsData fa(model), fb(model);
  tracker::ForwardKinematics(model, FromStd(a), &fa);
  tracker::ForwardKinematics(model, FromStd(b), &fb);
  const auto ja = tracker::JointCentres(fa), jb = tracker::JointCentres(fb);
  double sum = 0;
  for (std::size_t i = 0; i < ja.size(); ++i) sum += (ja[i] - jb[i]).norm();
  return ja.empty() ? -1 : 1000.0 * sum / static_cast<double>(ja.size());
}

}  // namespace conetrack::daemon
