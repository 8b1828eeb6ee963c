#include "tracker/solver.h"

#include <algorithm>
#include <array>
#include <cassert>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <optional>

#include "tracker/extremal_contour.h"

namespace conetrack::tracker {

ContourFitOptions ContourFitOptionsFrom(const TrackerOptions& options) {
  ContourFitOptions o;
  o.use_sliding = options.use_sliding;
  o.visibility = options.visibility;
  o.visibility_margin_px = options.visibility_margin_px;
  o.samples_per_ruling = options.samples_per_ruling;
  o.robust_loss = options.robust_loss;
  o.robust_cap_px = options.robust_cap_px;
  o.reverse_weight = options.reverse_weight;
  o.reverse_max_distance_px = options.reverse_max_distance_px;
  return o;
}

ContourFitProblem::ContourFitProblem(const BodyModel& model, const calib::Rig& rig)
    : model_(model), rig_(rig), fk_(model) {
  const int P = model.num_parts(), Ncam = static_cast<int>(rig.cameras.size());
  active_parts.assign(P, true);
  occluders.assign(P, true);
  part_params_.resize(P);
  for (int p = 0; p < P; ++p)
    for (int j = 0; j < model.num_params(); ++j)
      if (model.ParamMovesPart(j, p)) part_params_[p].push_back(j);
  ruling_theta_.assign(Ncam * P * 2, 0.0);
  ruling_theta_valid_.assign(Ncam * P * 2, 0);
  M_.resize(P);
  b_.resize(P);
  jtj_.setZero(model.num_params(), model.num_params());
  jtr_.setZero(model.num_params());
  T_.setZero(6, model.num_params());
  cam_sum_sq_.assign(Ncam, 0);
  cam_count_.assign(Ncam, 0);
  options.samples_per_ruling = std::max(1, options.samples_per_ruling);
  hidden_.assign(Ncam * P * 2 * 64, 0);  // resized to the real S on use
}

// |a - b| reduced to [0, pi]: |remainder(a - b, 2 pi)|, without the library call for |a - b| < 3 pi (the rulings'
// angles lie in (-2 pi, 2 pi]). Up to pi the remainder is the difference itself (at pi too: the quotient 0.5
// rounds to the even 0); above, up to 3 pi, it is |a - b| - 2 pi, a subtraction that is exact (Sterbenz: within
// a factor 2 of 2 pi). The second bound stays clear of 3 pi, where the quotient rounds to 2.
static double AngleDistance(double a, double b) {
  const double d = std::abs(a - b);
  if (d <= M_PI) return d;
  if (d < 3 * M_PI - 1e-9) return std::abs(d - 2 * M_PI);
  return std::abs(std::remainder(d, 2 * M_PI));
}

template <typename PointFn>
void ContourFitProblem::ForEachPoint(const Pose& pose, bool with_jacobian, bool with_ends, bool all_parts,
                                     PointFn&& fn, bool ends_matched_only, bool skip_hidden) {
  const int P = model_.num_parts(), Ncam = static_cast<int>(rig_.cameras.size());
  const int S = options.samples_per_ruling;
  if (static_cast<int>(hidden_.size()) != Ncam * P * 2 * S) hidden_.assign(Ncam * P * 2 * S, 0);
  skipped_hidden_ = 0;
  ForwardKinematics(model_, pose, &fk_, with_jacobian);
  world_from_cone_.resize(P);  // per part, once (not per camera)
  for (int p = 0; p < P; ++p) world_from_cone_[p] = fk_.world_from_part[p] * model_.parts()[p].cone.part_from_cone;
  Eigen::Vector2d pixel;
  Eigen::Matrix<double, 2, 6> J = Eigen::Matrix<double, 2, 6>::Zero();
  const Eigen::Matrix<double, 1, 6> zero = Eigen::Matrix<double, 1, 6>::Zero();
  for (int c = 0; c < Ncam; ++c) {
    const calib::Camera& cam = rig_.cameras[c];
    const Eigen::Vector3d& C = cam.center_in_world();
    for (int p = 0; p < P; ++p) {
      if (!all_parts && !active_parts[p]) continue;
      const Cone& cone = model_.parts()[p].cone;
      const Eigen::Isometry3d& world_from_cone = world_from_cone_[p];
      ContourGenerator gen = SolveContourGenerator(cone, world_from_cone, C);
      if (!gen.valid) continue;
      const int ri = RulingIndex(c, p);
      if (ruling_theta_valid_[ri]) {
        const double keep = AngleDistance(gen.theta[0], ruling_theta_[ri]) + AngleDistance(gen.theta[1], ruling_theta_[ri + 1]);
        const double swap = AngleDistance(gen.theta[1], ruling_theta_[ri]) + AngleDistance(gen.theta[0], ruling_theta_[ri + 1]);
        if (swap < keep) std::swap(gen.theta[0], gen.theta[1]);
      }
      for (int r = 0; r < 2; ++r) {
        // A sample hidden at the last visibility update and without reverse matches adds nothing (skip_hidden).
        auto skipped = [&](int i) {
          return skip_hidden && i >= 0 && i < S && hidden_[(ri + r) * S + i] &&
                 !(with_ends && matcher_.has_matches(ReverseIndex(ri + r, i)));
        };
        const double theta = gen.theta[r];
        // The ruling's line and sliding Jacobian, computed at its first visited point: a ruling with nothing left
        // to visit computes neither.
        std::optional<RulingLine> line;
        Eigen::Matrix<double, 1, 6> dtheta = zero;
        for (int i = with_ends ? -1 : 0; i < (with_ends ? S + 1 : S); ++i) {
          // A ruling's end enters the cost only through its frozen reverse matches: skip the unmatched ones.
          if (ends_matched_only && (i < 0 || i >= S) && !matcher_.has_matches(ReverseIndex(ri + r, i))) continue;
          if (skipped(i)) {
            ++skipped_hidden_;
            continue;
          }
          if (!line) {
            if (with_jacobian && options.use_sliding) dtheta = SlidingThetaJacobian(cone, theta, world_from_cone, C);
            line.emplace(cone, world_from_cone, theta);
          }
          const double z = i < 0 ? cone.z1 : i >= S ? cone.z2 : RulingSampleZ(cone, i, S);
          // Without the Jacobian (visibility updates, the LM's trial costs) the pixel alone; J stays zero.
          if (!(with_jacobian ? RulingPointJacobian(*line, cam, z, options.use_sliding, dtheta, &pixel, &J)
                              : RulingPointPixel(*line, cam, z, &pixel)))
            continue;
          fn(c, p, ri + r, i, theta, pixel, J);
        }
      }
    }
  }
}

template <typename CapFn>
void ContourFitProblem::ForEachCapPoint(bool with_jacobian, bool all_parts, bool only_matched, CapFn&& fn) {
  static const auto kCosSin = [] {
    std::array<Eigen::Vector2d, kCapPoints> t;
    for (int m = 0; m < kCapPoints; ++m) t[m] = {std::cos(2 * M_PI * m / kCapPoints), std::sin(2 * M_PI * m / kCapPoints)};
    return t;
  }();
  const int P = model_.num_parts(), Ncam = static_cast<int>(rig_.cameras.size());
  Eigen::Vector2d pixel;
  Eigen::Matrix<double, 2, 6> J = Eigen::Matrix<double, 2, 6>::Zero();
  Eigen::Matrix<double, 2, 3> J_I;
  // The cap points in the world do not depend on the camera: each is computed once per call, when first needed.
  cap_world_.resize(static_cast<size_t>(P) * 2 * kCapPoints);
  cap_world_done_.assign(cap_world_.size(), 0);
  for (int c = 0; c < Ncam; ++c) {
    const calib::Camera& cam = rig_.cameras[c];
    for (int p = 0; p < P; ++p) {
      if (!all_parts && !active_parts[p]) continue;
      const Cone& cone = model_.parts()[p].cone;
      const Eigen::Isometry3d world_from_cone = fk_.world_from_part[p] * cone.part_from_cone;  // fk_ as it is
      for (int e = 0; e < 2; ++e) {
        const double z = e ? cone.z2 : cone.z1, sc = 1.0 + cone.k * z;
        for (int m = 0; m < kCapPoints; ++m) {
          const int idx = CapIndex(c, p, e, m);
          if (only_matched && !matcher_.has_matches(idx)) continue;
          // X(theta_m, z) at z = z1 or z2 (Cone::SurfacePoint) is a point of the end ellipse, fixed on the part:
          // d pixel / d screw = J_I A, A = [-[X]x, I] (no sliding).
          const size_t w = (static_cast<size_t>(p) * 2 + e) * kCapPoints + m;
          if (!cap_world_done_[w]) {
            cap_world_[w] = world_from_cone * Eigen::Vector3d(cone.a * kCosSin[m].x() * sc, cone.b * kCosSin[m].y() * sc, z);
            cap_world_done_[w] = 1;
          }
          const Eigen::Vector3d& X = cap_world_[w];
          if (with_jacobian) {
            if (!cam.ProjectWithJacobian(X, &pixel, &J_I)) continue;
            J.leftCols<3>() = -J_I * Skew(X);
            J.rightCols<3>() = J_I;
          } else if (!cam.Project(X, &pixel)) {
            continue;
          }
          fn(c, p, idx, pixel, J);
        }
      }
    }
  }
}

void ContourFitProblem::ClearVisibility() {
  std::fill(hidden_.begin(), hidden_.end(), 0);
  std::fill(ruling_theta_valid_.begin(), ruling_theta_valid_.end(), 0);
  reverse_scale_ = 0;  // no frozen reverse matches
}

void ContourFitProblem::EnsureSilhouettes(const Pose& pose) {
  const Pose& s = silhouettes_pose_;
  if (silhouettes_current_ && s.root_rotation == pose.root_rotation &&
      s.root_translation_m == pose.root_translation_m && s.joint_angles_rad.size() == pose.joint_angles_rad.size() &&
      s.joint_angles_rad == pose.joint_angles_rad)
    return;
  silhouettes_.Compute(model_, fk_, rig_);
  silhouettes_pose_ = pose;
  silhouettes_current_ = true;
}

void ContourFitProblem::ComputeSilhouettes(const Pose& pose) {
  ForwardKinematics(model_, pose, &fk_, false);
  EnsureSilhouettes(pose);
}

void ContourFitProblem::UpdateVisibility(const Pose& pose) {
  ClearVisibility();
  ForwardKinematics(model_, pose, &fk_, false);
  if (options.visibility) EnsureSilhouettes(pose);
  const int S = options.samples_per_ruling;
  const int P = model_.num_parts(), Ncam = static_cast<int>(rig_.cameras.size());
  const bool reverse = options.reverse_weight > 0 && outlines_ != nullptr;
  reverse_scale_ = 0;
  if (reverse) {
    matcher_.Reset(Ncam * P * ReverseStride());
    for (int c = 0; c < Ncam; ++c)
      for (int p = 0; p < P; ++p) {
        for (int r = 0; r < 2; ++r) matcher_.AddBlock(c, ReverseIndex(RulingIndex(c, p) + r, -1), S + 2, true);
        for (int e = 0; e < 2; ++e) matcher_.AddBlock(c, CapIndex(c, p, e, 0), kCapPoints, false);
      }
    if (!options.visibility) EnsureSilhouettes(pose);  // the caps' own-outline test needs them
  }
  int forward_points = 0;
  // The observed outline of the union is made of the parts' outlines where they are not inside another part: the
  // reverse term's visibility has no contact margin (0.5 px of tolerance instead). When the forward margin hides
  // more (-visibility_margin_px <= kReverseMarginPx, the default), both tests are one pass (HiddenAtTwoMargins),
  // and a point the forward test leaves visible is visible to the reverse term too.
  const double forward_margin = -options.visibility_margin_px;
  const bool nested = forward_margin <= kReverseMarginPx;
  ForEachPoint(pose, false, reverse, reverse, [&](int c, int p, int ri, int i, double theta, const Eigen::Vector2d& pixel,
                                                  const Eigen::Matrix<double, 2, 6>&) {
    ruling_theta_[ri] = theta;
    ruling_theta_valid_[ri] = 1;
    bool reverse_visible = !options.visibility;
    if (i >= 0 && i < S) {  // a forward sample (k = -1, S: the ruling's ends, reverse term only)
      bool hidden = false;
      if (options.visibility) {
        if (reverse && nested) {
          bool reverse_hidden;
          hidden = silhouettes_.HiddenAtTwoMargins(c, p, pixel, forward_margin, kReverseMarginPx, &occluders,
                                                   &reverse_hidden);
          reverse_visible = !reverse_hidden;
        } else {
          hidden = silhouettes_.Hidden(c, p, pixel, forward_margin, &occluders);
          reverse_visible = (!hidden && nested) ||
                            (reverse && !silhouettes_.Hidden(c, p, pixel, kReverseMarginPx, &occluders));
        }
      }
      hidden_[ri * S + i] = hidden ? 1 : 0;
      if (reverse && !hidden && active_parts[p] && images_ && (*images_)[c].Inside(pixel.x(), pixel.y()))
        ++forward_points;
    } else if (options.visibility) {
      reverse_visible = !silhouettes_.Hidden(c, p, pixel, kReverseMarginPx, &occluders);
    }
    if (reverse) matcher_.SetPoint(ReverseIndex(ri, i), pixel, reverse_visible);
  });
  if (reverse) {
    // Cap points on the outer outline of the part's own polygon (not seen through it), not hidden by others.
    ForEachCapPoint(false, true, false, [&](int c, int p, int idx, const Eigen::Vector2d& pixel,
                                            const Eigen::Matrix<double, 2, 6>&) {
      const bool outline = silhouettes_.PartPolygon(c, p).DepthBelow(pixel, 0.5);
      matcher_.SetPoint(idx, pixel,
                        outline && !(options.visibility &&
                                     silhouettes_.Hidden(c, p, pixel, kReverseMarginPx, &occluders)));
    });
    matcher_.Match(*outlines_, options.reverse_max_distance_px);
    if (matcher_.num_samples() > 0 && !matcher_.matches().empty())
      reverse_scale_ = options.reverse_weight * forward_points / matcher_.num_samples();
  }
}

double ContourFitProblem::Evaluate(const Pose& pose, bool with_jacobian, FitStats* stats) {
  assert(images_ && images_->size() == rig_.cameras.size());
  const int P = model_.num_parts();
  if (with_jacobian)
    for (int p = 0; p < P; ++p) M_[p].setZero(), b_[p].setZero();
  std::fill(cam_sum_sq_.begin(), cam_sum_sq_.end(), 0.0);
  std::fill(cam_count_.begin(), cam_count_.end(), 0);
  double cost = 0, reverse_cost = 0, reverse_sq = 0;
  int hidden = 0, outside = 0, reverse_count = 0;
  const double cap = options.robust_cap_px;
  const RobustLoss loss = options.robust_loss;
  const int S = options.samples_per_ruling;
  const bool reverse = reverse_on();
  const double rs = reverse_scale_;
  const std::vector<ReverseMatch>& matches = matcher_.matches();
  Eigen::Vector2d grad;
  // The frozen reverse matches of predicted point v, at its pixel and screw Jacobian.
  auto reverse_rows = [&](int p, int v, const Eigen::Vector2d& pixel, const Eigen::Matrix<double, 2, 6>& J) {
    for (int k = matcher_.first(v); k < matcher_.first(v + 1); ++k) {
      const ReverseMatch& m = matches[k];
      const double r = m.n.dot(m.q - pixel);
      double w;
      reverse_cost += 0.5 * rs * RobustRho(loss, cap, r, &w);
      reverse_sq += r * r;
      ++reverse_count;
      if (with_jacobian && w > 0) {
        const Eigen::Matrix<double, 1, 6> g = -(m.n.transpose() * J);
        M_[p].noalias() += (rs * w * g.transpose()) * g;
        b_[p].noalias() += (rs * w * r) * g.transpose();
      }
    }
  };
  ForEachPoint(
      pose, with_jacobian, reverse, false,
      [&](int c, int p, int ri, int i, double, const Eigen::Vector2d& pixel, const Eigen::Matrix<double, 2, 6>& J) {
    if (reverse) {
      reverse_rows(p, ReverseIndex(ri, i), pixel, J);
      if (i < 0 || i >= S) return;
    }
    const int idx = ri * S + i;
    if (hidden_[idx]) {
      ++hidden;
      return;
    }
    double d;
    const bool inside = (*images_)[c].Lookup(pixel.x(), pixel.y(), &d, &grad);
    double w;
    cost += 0.5 * RobustRho(loss, cap, d, &w);
    if (!inside) {
      ++outside;
      return;
    }
    cam_sum_sq_[c] += d * d;
    ++cam_count_[c];
    if (with_jacobian && w > 0) {
      const Eigen::Matrix<double, 1, 6> g = grad.transpose() * J;
      M_[p].noalias() += (w * g.transpose()) * g;
      b_[p].noalias() += (w * d) * g.transpose();
    }
  }, /*ends_matched_only=*/true, /*skip_hidden=*/true);
  hidden += skipped_hidden_;
  if (reverse)
    ForEachCapPoint(with_jacobian, false, true, [&](int, int p, int idx, const Eigen::Vector2d& pixel,
                                                    const Eigen::Matrix<double, 2, 6>& J) {
      reverse_rows(p, idx, pixel, J);
    });
  if (with_jacobian) {
    jtj_.setZero();
    jtr_.setZero();
    const auto& S = fk_.screws;
    for (int p = 0; p < P; ++p) {
      if (!active_parts[p]) continue;
      const std::vector<int>& idx = part_params_[p];
      const int n = static_cast<int>(idx.size());
      for (int a = 0; a < n; ++a) T_.col(a).noalias() = M_[p] * S.col(idx[a]);
      for (int a = 0; a < n; ++a) {
        const auto sa = S.col(idx[a]);
        jtr_[idx[a]] += sa.dot(b_[p]);
        for (int bb = a; bb < n; ++bb) jtj_(idx[a], idx[bb]) += sa.dot(T_.col(bb));
      }
    }
    jtj_.triangularView<Eigen::StrictlyLower>() = jtj_.transpose();
  }
  cost += reverse_cost;
  if (stats) {
    stats->cost = cost;
    stats->reverse_cost = reverse_cost;
    stats->reverse_rms_px = reverse_count ? std::sqrt(reverse_sq / reverse_count) : 0.0;
    stats->num_reverse_matches = reverse_count;
    stats->num_reverse_samples = reverse ? matcher_.num_samples() : 0;
    stats->num_reverse_rejected = reverse ? matcher_.num_rejected() : 0;
    stats->num_hidden = hidden;
    stats->num_outside = outside;
    const int Ncam = static_cast<int>(rig_.cameras.size());
    stats->rms_px_per_camera.resize(Ncam);
    double sum = 0;
    int count = 0;
    for (int c = 0; c < Ncam; ++c) {
      stats->rms_px_per_camera[c] = cam_count_[c] ? std::sqrt(cam_sum_sq_[c] / cam_count_[c]) : 0.0;
      sum += cam_sum_sq_[c];
      count += cam_count_[c];
    }
    stats->num_points = count;
    stats->rms_px = count ? std::sqrt(sum / count) : 0.0;
  }
  return cost;
}

void ContourFitProblem::Residuals(const Pose& pose, Eigen::VectorXd* r, Eigen::MatrixXd* J, std::vector<char>* valid) {
  const int n = model_.num_params();
  const int S = options.samples_per_ruling;
  const int total = static_cast<int>(rig_.cameras.size()) * model_.num_parts() * 2 * S;
  r->setZero(total);
  if (J) J->setZero(total, n);
  valid->assign(total, 0);
  Eigen::Vector2d grad;
  ForEachPoint(pose, J != nullptr, false, false, [&](int c, int p, int ri, int i, double, const Eigen::Vector2d& pixel,
                                                     const Eigen::Matrix<double, 2, 6>& Jp) {
    const int idx = ri * S + i;
    if (hidden_[idx]) return;
    double d;
    if (!(*images_)[c].Lookup(pixel.x(), pixel.y(), &d, &grad)) return;
    (*r)[idx] = d;
    (*valid)[idx] = 1;
    if (J) {
      const Eigen::Matrix<double, 1, 6> g = grad.transpose() * Jp;
      for (int j : part_params_[p]) (*J)(idx, j) = g.dot(fk_.screws.col(j));
    }
  });
}

void ContourFitProblem::ReverseResiduals(const Pose& pose, Eigen::VectorXd* r, Eigen::MatrixXd* J,
                                         std::vector<char>* valid) {
  const int n = model_.num_params();
  const std::vector<ReverseMatch>& matches = matcher_.matches();
  const int total = reverse_on() ? static_cast<int>(matches.size()) : 0;
  r->setZero(total);
  if (J) J->setZero(total, n);
  valid->assign(total, 0);
  if (!total) return;
  auto rows = [&](int p, int v, const Eigen::Vector2d& pixel, const Eigen::Matrix<double, 2, 6>& Jp) {
    for (int k = matcher_.first(v); k < matcher_.first(v + 1); ++k) {
      const ReverseMatch& m = matches[k];
      (*r)[k] = m.n.dot(m.q - pixel);
      (*valid)[k] = 1;
      if (J) {
        const Eigen::Matrix<double, 1, 6> g = -(m.n.transpose() * Jp);
        for (int j : part_params_[p]) (*J)(k, j) = g.dot(fk_.screws.col(j));
      }
    }
  };
  ForEachPoint(
      pose, J != nullptr, true, false,
      [&](int, int p, int ri, int i, double, const Eigen::Vector2d& pixel, const Eigen::Matrix<double, 2, 6>& Jp) {
        rows(p, ReverseIndex(ri, i), pixel, Jp);
      },
      /*ends_matched_only=*/true);
  ForEachCapPoint(J != nullptr, false, true, [&](int, int p, int idx, const Eigen::Vector2d& pixel,
                                                 const Eigen::Matrix<double, 2, 6>& Jp) { rows(p, idx, pixel, Jp); });
}

double SoftLimitExcess(const Dof& dof, double margin, double angle_rad) {
  const double m = margin * (dof.upper_rad - dof.lower_rad);
  if (angle_rad < dof.lower_rad + m) return angle_rad - (dof.lower_rad + m);
  if (angle_rad > dof.upper_rad - m) return angle_rad - (dof.upper_rad - m);
  return 0;
}

LmSolver::LmSolver(int n) : n_(n), A_(n, n), jtj_(n, n), g_(n), dx_(n), rhs_(n), llt_(n) {}

LmSummary LmSolver::Solve(ContourFitProblem* problem, const LmOptions& opt, const std::vector<bool>& free_params,
                          Pose* pose, FitStats* final_stats) {
  LmSummary sum;
  const BodyModel& model = problem->model();
  assert(model.num_params() == n_);
  const bool trace = std::getenv("CONETRACK_LM_TRACE") != nullptr;  // once per solve, not per iteration
  candidate_ = *pose;
  start_ = *pose;
  const double w = opt.prior_weight;
  const int nj = static_cast<int>(pose->joint_angles_rad.size());
  // Cost with the prior; with_jacobian also loads jtj_ and g_ (prior included).
  auto evaluate = [&](const Pose& q, bool with_jacobian, FitStats* st) {
    double c = problem->Evaluate(q, with_jacobian, st);
    ++sum.evaluations;
    double prior = 0;
    for (int i = 0; i < nj; ++i) {
      const double d = q.joint_angles_rad[i] - start_.joint_angles_rad[i];
      prior += d * d;
    }
    c += 0.5 * w * prior;
    const bool rest = static_cast<int>(opt.rest_prior.size()) == nj;
    if (rest)
      for (int i = 0; i < nj; ++i) c += 0.5 * rest_w_[i] * q.joint_angles_rad[i] * q.joint_angles_rad[i];
    if (with_jacobian) {
      jtj_ = problem->jtj();
      g_ = problem->jtr();
    }
    if (static_cast<int>(opt.soft_limit.size()) == nj)
      for (int i = 0; i < nj; ++i) {
        const double w_i = opt.soft_limit[i];
        const double e = w_i > 0 ? SoftLimitExcess(model.dofs()[i], opt.soft_limit_margin, q.joint_angles_rad[i]) : 0;
        if (e == 0) continue;
        c += 0.5 * w_i * e * e;
        if (with_jacobian) {
          jtj_(6 + i, 6 + i) += w_i;
          g_[6 + i] += w_i * e;
        }
      }
    if (with_jacobian) {
      for (int i = 0; i < nj; ++i) {
        jtj_(6 + i, 6 + i) += w;
        g_[6 + i] += w * (q.joint_angles_rad[i] - start_.joint_angles_rad[i]);
        if (rest) {
          jtj_(6 + i, 6 + i) += rest_w_[i];
          g_[6 + i] += rest_w_[i] * q.joint_angles_rad[i];
        }
      }
    }
    return c;
  };
  if (opt.update_visibility_at_start) problem->UpdateVisibility(*pose);
  int visibility_updates = 0;
  const bool has_rest = static_cast<int>(opt.rest_prior.size()) == nj;
  if (has_rest) rest_w_.assign(opt.rest_prior.begin(), opt.rest_prior.end());
  double cost = evaluate(*pose, true, &stats_);
  if (has_rest && opt.rest_prior_observed_px2 > 0) {
    // Observability-scaled rest prior, fixed for this solve (so that LM compares costs of one function).
    const double s = opt.rest_prior_observed_px2;
    const Eigen::MatrixXd& H = problem->jtj();
    for (int i = 0; i < nj; ++i) {
      const double w = opt.rest_prior[i] * s / (s + std::max(0.0, H(6 + i, 6 + i)));
      const double dw = w - rest_w_[i], a = pose->joint_angles_rad[i];
      cost += 0.5 * dw * a * a;
      jtj_(6 + i, 6 + i) += dw;
      g_[6 + i] += dw * a;
      rest_w_[i] = w;
    }
  }
  sum.initial_cost = cost;
  sum.initial_rms_px = stats_.rms_px;
  double lambda = opt.initial_lambda, nu = 2.0;
  auto is_free = [&](int j) { return free_params.empty() || free_params[j]; };
  for (int it = 0; it < opt.max_iterations; ++it) {
    if (it > 0 && opt.record_rms_history) sum.rms_px_history.push_back(stats_.rms_px);
    A_ = jtj_;
    for (int j = 0; j < n_; ++j) {
      if (!is_free(j)) {
        A_.row(j).setZero();
        A_.col(j).setZero();
        A_(j, j) = 1.0;
        rhs_[j] = 0;
      } else {
        A_(j, j) += lambda * std::max(jtj_(j, j), opt.diagonal_floor);
        rhs_[j] = -g_[j];
      }
    }
    llt_.compute(A_);
    ++sum.iterations;
    if (llt_.info() != Eigen::Success) {
      lambda *= nu;
      nu *= 2;
      continue;
    }
    dx_ = llt_.solve(rhs_);
    int big_index = 0;
    const double biggest = dx_.cwiseAbs().maxCoeff(&big_index);
    if (biggest > opt.max_step_rad) dx_ *= opt.max_step_rad / biggest;
    candidate_ = *pose;
    candidate_.Plus(dx_);
    candidate_.ClampToLimits(model);
    const double new_cost = evaluate(candidate_, false, &candidate_stats_);
    const double predicted = -(dx_.dot(g_) + 0.5 * dx_.dot(jtj_ * dx_));
    const double rho = predicted > 0 ? (cost - new_cost) / predicted : -1;
    if (trace)
      std::fprintf(stderr, "lm it %d cost %.3f new %.3f rho %.2f lambda %.1e |dx| %.4f max %.4f (param %d)\n", it, cost,
                   new_cost, rho, lambda, dx_.norm(), biggest, big_index);
    if (new_cost < cost && rho > 0) {
      double accepted_cost = new_cost;
      if (opt.extrapolation_max > 1 && rho > opt.extrapolation_min_rho) {
        // Parabola f(a) = f0 + s a + c a^2 through f(0) = cost, f'(0) = s, f(1) = new_cost.
        const double s = dx_.dot(g_), c = new_cost - cost - s;
        double alpha = c > 0 ? -s / (2 * c) : opt.extrapolation_max;
        alpha = std::min({alpha, opt.extrapolation_max, opt.max_step_rad / std::max(biggest, 1e-12),
                          1.0 + opt.extrapolation_max_extra_rad / std::max(biggest, 1e-12)});
        if (alpha > 1.05) {
          extrapolated_ = *pose;
          Eigen::VectorXd& dx2 = rhs_;  // rhs_ is free until the next iteration
          dx2 = alpha * dx_;
          extrapolated_.Plus(dx2);
          extrapolated_.ClampToLimits(model);
          const double ext_cost = evaluate(extrapolated_, false, &stats_);
          if (trace)
            std::fprintf(stderr, "lm    extrapolate alpha %.2f cost %.3f (unit step %.3f)\n", alpha, ext_cost, new_cost);
          if (ext_cost < new_cost) {
            std::swap(candidate_, extrapolated_);
            std::swap(candidate_stats_, stats_);
            accepted_cost = ext_cost;
            dx_ = dx2;
            ++sum.extrapolations;
          }
        }
      }
      const double rel = (cost - accepted_cost) / std::max(cost, 1e-12);
      *pose = candidate_;
      cost = accepted_cost;
      std::swap(stats_, candidate_stats_);
      lambda = std::max(opt.min_lambda, lambda * std::max(1.0 / 3.0, 1.0 - std::pow(2 * rho - 1, 3)));
      nu = 2;
      bool small_effect = rel < opt.function_tolerance;
      // Predicted RMS change of the residuals, data term only (problem->jtj() is still the linearisation's).
      double rms_change = -1;
      if (opt.stop_displacement_px > 0 || opt.visibility_update_displacement_px > 0) {
        const double q = dx_.dot(problem->jtj() * dx_);
        rms_change = std::sqrt(std::max(0.0, q) / std::max(1, stats_.num_points));
      }
      if (opt.stop_displacement_px > 0) {
        const double joint_step = dx_.tail(n_ - BodyModel::kRootParams).cwiseAbs().maxCoeff();
        small_effect = rms_change < opt.stop_displacement_px && joint_step < opt.stop_joint_step_rad;
        if (trace)
          std::fprintf(stderr, "lm    effect rms %.4f px, joint step %.5f rad\n", rms_change, joint_step);
      }
      const bool done = small_effect || dx_.norm() < opt.step_tolerance;
      if (done) {
        sum.converged = true;
        break;
      }
      const bool big_step =
          opt.visibility_update_displacement_px > 0 && rms_change > opt.visibility_update_displacement_px;
      if (opt.update_visibility_each_step &&
          (opt.max_visibility_updates < 0 || visibility_updates < opt.max_visibility_updates || big_step)) {
        problem->UpdateVisibility(*pose);
        ++visibility_updates;
      }
      cost = evaluate(*pose, true, &stats_);
    } else {
      lambda *= nu;
      nu *= 2;
      // Nothing left to gain: the model itself predicts a negligible decrease.
      if (dx_.norm() < opt.step_tolerance || predicted < opt.function_tolerance * cost) {
        sum.converged = true;
        break;
      }
    }
  }
  if (opt.record_rms_history && sum.iterations > 0) sum.rms_px_history.push_back(stats_.rms_px);
  sum.final_cost = cost;
  if (final_stats) *final_stats = stats_;
  return sum;
}

}  // namespace conetrack::tracker
