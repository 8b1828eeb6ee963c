#include "calib/extrinsic_calibration.h"

#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <sstream>

#include "calib/intrinsic_calibration.h"

namespace conetrack::calib {

std::vector<GridSymmetry> BoardSymmetries(const BoardSpec& board) {
  std::vector<GridSymmetry> out;
  const int cols = board.cols, rows = board.rows, n = board.NumCorners();
  const double W = (cols - 1) * board.square_m, H = (rows - 1) * board.square_m;
  auto make = [&](auto map_ij, const Eigen::Matrix3d& R, const Eigen::Vector3d& t) {
    GridSymmetry s;
    s.perm.resize(n);
    for (int k = 0; k < n; ++k) {
      const auto [i, j] = map_ij(k % cols, k / cols);
      s.perm[k] = j * cols + i;
    }
    s.F.linear() = R;
    s.F.translation() = t;
    out.push_back(s);
  };
  make([](int i, int j) { return std::pair{i, j}; }, Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero());
  if (board.type != BoardSpec::Type::kCheckerboard) return out;
  make([&](int i, int j) { return std::pair{cols - 1 - i, rows - 1 - j}; }, Eigen::Vector3d(-1, -1, 1).asDiagonal().toDenseMatrix(),
       Eigen::Vector3d(W, H, 0));
  return out;
}

namespace {

std::string Fmt(double v, int prec = 3) {
  std::ostringstream ss;
  ss.setf(std::ios::fixed);
  ss.precision(prec);
  ss << v;
  return ss.str();
}

BoardDetection Relabel(const BoardDetection& d, const GridSymmetry& s) {
  BoardDetection out = d;
  for (auto& id : out.ids) id = s.perm[id];
  return out;
}

double RotationAngleDeg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  const double c = std::clamp(((a.transpose() * b).trace() - 1) / 2, -1.0, 1.0);
  return std::acos(c) * 180 / M_PI;
}

Eigen::Matrix3d ChordalMean(const std::vector<Eigen::Matrix3d>& Rs) {
  Eigen::Matrix3d sum = Eigen::Matrix3d::Zero();
  for (const auto& R : Rs) sum += R;
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(sum, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d R = svd.matrixU() * svd.matrixV().transpose();
  if (R.determinant() < 0) {
    Eigen::Matrix3d U = svd.matrixU();
    U.col(2) *= -1;
    R = U * svd.matrixV().transpose();
  }
  return R;
}

// Pose as 6 parameters: angle-axis, translation.
void ToParams(const Eigen::Isometry3d& T, double* p) {
  Eigen::Matrix3d R = T.linear();
  const double* Rd = R.data();
  ceres::RotationMatrixToAngleAxis(ceres::ColumnMajorAdapter3x3(Rd), p);
  for (int i = 0; i < 3; ++i) p[3 + i] = T.translation()(i);
}

Eigen::Isometry3d FromParams(const double* p) {
  Eigen::Matrix3d R;
  ceres::AngleAxisToRotationMatrix(p, ceres::ColumnMajorAdapter3x3(R.data()));
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = R;
  T.translation() = Eigen::Vector3d(p[3], p[4], p[5]);
  return T;
}

// Intrinsics as 12 parameters: fx fy cx cy k1 k2 p1 p2 k3 k4 k5 k6.
void IntrinsicsToParams(const Intrinsics& in, double* p) {
  p[0] = in.fx, p[1] = in.fy, p[2] = in.cx, p[3] = in.cy;
  for (int k = 0; k < 8; ++k) p[4 + k] = in.distortion[k];
}

Intrinsics ParamsToIntrinsics(const double* p, double skew) {
  Intrinsics in;
  in.fx = p[0], in.fy = p[1], in.cx = p[2], in.cy = p[3], in.skew = skew;
  for (int k = 0; k < 8; ++k) in.distortion[k] = p[4 + k];
  return in;
}

// Reprojection of one board corner: the model of camera.h, templated.
struct CornerCost {
  CornerCost(const Eigen::Vector2d& observed, const Eigen::Vector3d& corner, double skew)
      : observed_(observed), corner_(corner), skew_(skew) {}
  template <typename T>
  bool operator()(const T* cam_from_world, const T* world_from_board, const T* intr, T* residual) const {
    const T corner[3] = {T(corner_.x()), T(corner_.y()), T(corner_.z())};
    T pw[3], pc[3];
    ceres::AngleAxisRotatePoint(world_from_board, corner, pw);
    for (int i = 0; i < 3; ++i) pw[i] += world_from_board[3 + i];
    ceres::AngleAxisRotatePoint(cam_from_world, pw, pc);
    for (int i = 0; i < 3; ++i) pc[i] += cam_from_world[3 + i];
    if (pc[2] < T(1e-3)) pc[2] = T(1e-3);
    const T x = pc[0] / pc[2], y = pc[1] / pc[2];
    const T k1 = intr[4], k2 = intr[5], p1 = intr[6], p2 = intr[7], k3 = intr[8], k4 = intr[9], k5 = intr[10],
            k6 = intr[11];
    const T r2 = x * x + y * y;
    const T radial = (T(1) + r2 * (k1 + r2 * (k2 + r2 * k3))) / (T(1) + r2 * (k4 + r2 * (k5 + r2 * k6)));
    const T xd = x * radial + T(2) * p1 * x * y + p2 * (r2 + T(2) * x * x);
    const T yd = y * radial + p1 * (r2 + T(2) * y * y) + T(2) * p2 * x * y;
    residual[0] = intr[0] * xd + T(skew_) * yd + intr[2] - T(observed_.x());
    residual[1] = intr[1] * yd + intr[3] - T(observed_.y());
    return true;
  }
  Eigen::Vector2d observed_;
  Eigen::Vector3d corner_;
  double skew_;
};

struct View {
  int camera;
  int frame;
  BoardDetection det;            // as detected
  Eigen::Isometry3d cam_from_board;  // PnP, in the detected order
  double pnp_rms;
  int symmetry = 0;
};

double ObservationRms(const Camera& cam, const BoardSpec& board, const BoardDetection& det,
                      const Eigen::Isometry3d& world_from_board) {
  double sum = 0;
  for (size_t k = 0; k < det.ids.size(); ++k) {
    Eigen::Vector2d px;
    if (!cam.Project(world_from_board * board.CornerInBoard(det.ids[k]), &px)) return 1e9;
    sum += (px - det.pixels[k]).squaredNorm();
  }
  return std::sqrt(sum / std::max<size_t>(1, det.ids.size()));
}

}  // namespace

ExtrinsicResult CalibrateExtrinsics(const std::vector<Camera>& cameras_in, const BoardSpec& board,
                                    const std::vector<std::vector<BoardDetection>>& detections,
                                    const ExtrinsicOptions& options) {
  ExtrinsicResult r;
  const int nc = static_cast<int>(cameras_in.size());
  auto progress = [&](const std::string& m) {
    if (options.progress) options.progress(m);
  };
  if (nc < 2 || static_cast<int>(detections.size()) != nc) {
    r.error = "need at least 2 cameras, each with its list of detections";
    return r;
  }
  if (board.type == BoardSpec::Type::kCheckerboard && board.cols == board.rows) {
    r.error = "a square checkerboard (" + board.ToString() +
              ") has 8 possible corner orders; use a board with different column and row counts";
    return r;
  }
  const std::vector<GridSymmetry> syms = BoardSymmetries(board);
  std::vector<Camera> cams;
  for (const Camera& c : cameras_in)
    cams.emplace_back(c.name(), c.width(), c.height(), c.intrinsics(), Eigen::Isometry3d::Identity());

  // 1. PnP per view.
  std::vector<View> views;
  std::map<int, std::vector<int>> views_of_frame;  // frame -> indices into views
  std::vector<int> detected_views(nc, 0);
  for (int c = 0; c < nc; ++c) {
    std::set<int> frames_seen;
    for (const BoardDetection& d : detections[c]) {
      if (static_cast<int>(d.ids.size()) < options.min_corners) continue;
      if (!frames_seen.insert(d.frame_index).second) continue;  // one view per camera and frame
      View v{c, d.frame_index, d, Eigen::Isometry3d::Identity(), 0, 0};
      if (!EstimateBoardPose(cams[c], board, d, &v.cam_from_board)) continue;
      v.pnp_rms = ViewRms(cams[c], board, d, v.cam_from_board);
      ++detected_views[c];
      if (v.pnp_rms > options.max_view_rms_px) {
        r.warnings.push_back(cams[c].name() + " frame " + std::to_string(d.frame_index) + ": board pose fit " +
                             Fmt(v.pnp_rms) + " px, ignored (wrong detection or wrong intrinsics?)");
        continue;
      }
      views_of_frame[v.frame].push_back(static_cast<int>(views.size()));
      views.push_back(std::move(v));
    }
  }
  progress("board poses estimated in " + std::to_string(views.size()) + " views");
  // Only frames seen by at least two cameras constrain the extrinsics.
  std::vector<int> multi_frames;
  for (const auto& [f, vs] : views_of_frame)
    if (vs.size() >= 2) multi_frames.push_back(f);
  // Co-observation counts.
  std::vector<std::vector<int>> co(nc, std::vector<int>(nc, 0));
  for (int f : multi_frames) {
    const auto& vs = views_of_frame[f];
    for (int a : vs)
      for (int b : vs)
        if (views[a].camera != views[b].camera) ++co[views[a].camera][views[b].camera];
  }
  // 2. Place cameras greedily.
  std::vector<bool> placed(nc, false);
  std::vector<Eigen::Isometry3d> world_from_cam(nc, Eigen::Isometry3d::Identity());
  int ref = 0, best_total = -1;
  for (int c = 0; c < nc; ++c) {
    int total = 0;
    for (int o = 0; o < nc; ++o) total += co[c][o];
    if (total > best_total) best_total = total, ref = c;
  }
  if (best_total <= 0) {
    r.error = "no frame shows the board to two cameras at once; record the board where several cameras see it "
              "(detected views per camera:";
    for (int c = 0; c < nc; ++c) r.error += " " + cams[c].name() + "=" + std::to_string(detected_views[c]);
    r.error += ")";
    return r;
  }
  placed[ref] = true;  // reference camera at the world origin until the world frame is set
  std::map<std::pair<int, int>, int> view_index;  // (camera, frame) -> view
  for (size_t i = 0; i < views.size(); ++i) view_index[{views[i].camera, views[i].frame}] = static_cast<int>(i);
  while (true) {
    int next = -1, next_count = 0;
    for (int c = 0; c < nc; ++c) {
      if (placed[c]) continue;
      int cnt = 0;
      for (int o = 0; o < nc; ++o)
        if (placed[o]) cnt += co[c][o];
      if (cnt > next_count) next_count = cnt, next = c;
    }
    if (next < 0) break;
    // Candidates of world_from_cam[next].
    struct Cand {
      Eigen::Matrix3d R;
      Eigen::Vector3d C;
      double dist;
    };
    std::vector<Cand> cands;
    for (int f : multi_frames) {
      auto it_b = view_index.find({next, f});
      if (it_b == view_index.end()) continue;
      const View& vb = views[it_b->second];
      for (int a : views_of_frame[f]) {
        const View& va = views[a];
        if (!placed[va.camera]) continue;
        const Eigen::Isometry3d world_from_board = world_from_cam[va.camera] * va.cam_from_board;
        const double za = (world_from_board.inverse() * world_from_cam[va.camera].translation()).z();
        for (const GridSymmetry& s : syms) {
          // b's labels wrong by s: cam_b_from_board_true = T_b * F_s^-1.
          const Eigen::Isometry3d cam_b_from_board = vb.cam_from_board * s.F.inverse();
          const Eigen::Isometry3d w_from_b = world_from_board * cam_b_from_board.inverse();
          // An opaque board is seen by both cameras from the same side.
          const double zb = cam_b_from_board.inverse().translation().z();
          if (za * zb <= 0) continue;
          cands.push_back({w_from_b.linear(), w_from_b.translation(), vb.cam_from_board.translation().norm()});
        }
      }
    }
    // Clusters of agreeing candidates.
    std::vector<std::vector<int>> supports(cands.size());
    size_t most = 0;
    for (size_t i = 0; i < cands.size(); ++i) {
      for (size_t j = 0; j < cands.size(); ++j)
        if (RotationAngleDeg(cands[i].R, cands[j].R) < 3.0 &&
            (cands[i].C - cands[j].C).norm() < 0.05 * std::max(cands[i].dist, 0.1))
          supports[i].push_back(static_cast<int>(j));
      most = std::max(most, supports[i].size());
    }
    // Distinct clusters with (nearly) the best support: more than one means
    // the corner order could not be told apart (symmetric board that did not
    // move): choose with the reference rig if there is one, else warn.
    std::vector<int> rivals;
    for (size_t i = 0; i < cands.size(); ++i) {
      if (supports[i].size() * 10 < most * 8) continue;
      bool distinct = true;
      for (int o : rivals) distinct &= RotationAngleDeg(cands[i].R, cands[o].R) >= 3.0 ||
                                       (cands[i].C - cands[o].C).norm() >= 0.05 * std::max(cands[i].dist, 0.1);
      if (distinct) rivals.push_back(static_cast<int>(i));
    }
    int best = rivals.empty() ? 0 : rivals[0];
    if (rivals.size() > 1) {
      const Rig* refrig = options.reference;
      const int ri = refrig ? refrig->IndexOf(cams[next].name()) : -1;
      const int rr = refrig ? refrig->IndexOf(cams[ref].name()) : -1;
      if (ri >= 0 && rr >= 0) {
        // Relative pose ref_cam_from_next in the reference rig vs. the candidates.
        const Eigen::Isometry3d want = refrig->cameras[rr].cam_from_world() * refrig->cameras[ri].world_from_cam();
        double best_angle = 1e9;
        for (int c : rivals) {
          Eigen::Isometry3d w_from_b = Eigen::Isometry3d::Identity();
          w_from_b.linear() = cands[c].R;
          w_from_b.translation() = cands[c].C;
          const Eigen::Isometry3d have = world_from_cam[ref].inverse() * w_from_b;
          const double a = RotationAngleDeg(have.linear(), want.linear());
          if (a < best_angle) best_angle = a, best = c;
        }
        progress(cams[next].name() + ": board corner order ambiguous; chose the one closest to the reference rig");
      } else {
        r.warnings.push_back(cams[next].name() + ": the pose is ambiguous: " + std::to_string(rivals.size()) +
                             " equally supported solutions, because board " + board.ToString() +
                             " looks the same after a half turn and was not moved enough; move the board, "
                             "use a board with an even x odd number of squares or ChArUco, or give a reference "
                             "rig (--align-to) to choose");
      }
    }
    const std::vector<int>& best_support = supports[best];
    std::vector<Eigen::Matrix3d> Rs;
    Eigen::Vector3d C = Eigen::Vector3d::Zero();
    for (int j : best_support) Rs.push_back(cands[j].R), C += cands[j].C;
    C /= best_support.size();
    world_from_cam[next].linear() = ChordalMean(Rs);
    world_from_cam[next].translation() = C;
    placed[next] = true;
    progress("placed " + cams[next].name() + " from " + std::to_string(cands.size() / syms.size()) +
             " co-observed view pair(s), " + std::to_string(best_support.size()) + " agreeing");
  }
  for (int c = 0; c < nc; ++c) {
    if (placed[c]) continue;
    std::string why = detected_views[c] == 0 ? "the board was never detected in its video"
                                             : "never saw the board in the same frame as a calibrated camera (" +
                                                   std::to_string(detected_views[c]) + " views of its own)";
    r.disconnected.push_back(cams[c].name() + ": " + why);
  }
  // 3. Board poses and per-view symmetries.
  std::vector<int> frames;
  std::vector<Eigen::Isometry3d> w_from_board;
  std::vector<std::pair<int, int>> obs;  // (view index, board index)
  for (int f : multi_frames) {
    std::vector<int> vs;
    for (int v : views_of_frame[f])
      if (placed[views[v].camera]) vs.push_back(v);
    if (vs.size() < 2) continue;
    int best = vs[0];
    for (int v : vs)
      if (views[v].pnp_rms < views[best].pnp_rms) best = v;
    const Eigen::Isometry3d wb = world_from_cam[views[best].camera] * views[best].cam_from_board;
    const int bi = static_cast<int>(frames.size());
    frames.push_back(f);
    w_from_board.push_back(wb);
    for (int v : vs) {
      View& view = views[v];
      const Camera cam(cams[view.camera].name(), cams[view.camera].width(), cams[view.camera].height(),
                       cams[view.camera].intrinsics(), world_from_cam[view.camera].inverse());
      double best_rms = 1e30;
      for (size_t s = 0; s < syms.size(); ++s) {
        const double e = ObservationRms(cam, board, Relabel(view.det, syms[s]), wb);
        if (e < best_rms) best_rms = e, view.symmetry = static_cast<int>(s);
      }
      obs.emplace_back(v, bi);
    }
  }
  progress("bundle adjustment over " + std::to_string(nc - r.disconnected.size()) + " cameras and " +
           std::to_string(frames.size()) + " board poses (" + std::to_string(obs.size()) + " views)");
  // 4. Bundle adjustment.
  std::vector<std::array<double, 6>> cam_params(nc), board_params(frames.size());
  std::vector<std::array<double, 12>> intr_params(nc);
  for (int c = 0; c < nc; ++c) {
    ToParams(world_from_cam[c].inverse(), cam_params[c].data());
    IntrinsicsToParams(cams[c].intrinsics(), intr_params[c].data());
  }
  for (size_t b = 0; b < frames.size(); ++b) ToParams(w_from_board[b], board_params[b].data());
  auto evaluate_rms = [&]() {
    double sum = 0;
    long n = 0;
    for (const auto& [v, b] : obs) {
      const View& view = views[v];
      const Camera cam("c", cams[view.camera].width(), cams[view.camera].height(),
                       ParamsToIntrinsics(intr_params[view.camera].data(), cams[view.camera].intrinsics().skew),
                       FromParams(cam_params[view.camera].data()));
      const double e = ObservationRms(cam, board, Relabel(view.det, syms[view.symmetry]), FromParams(board_params[b].data()));
      sum += e * e * view.det.ids.size();
      n += view.det.ids.size();
    }
    return n ? std::sqrt(sum / n) : 0.0;
  };
  r.initial_rms_px = evaluate_rms();
  ceres::Problem problem;
  for (const auto& [v, b] : obs) {
    const View& view = views[v];
    const BoardDetection det = Relabel(view.det, syms[view.symmetry]);
    for (size_t k = 0; k < det.ids.size(); ++k) {
      auto* cost = new ceres::AutoDiffCostFunction<CornerCost, 2, 6, 6, 12>(
          new CornerCost(det.pixels[k], board.CornerInBoard(det.ids[k]), cams[view.camera].intrinsics().skew));
      problem.AddResidualBlock(cost, new ceres::HuberLoss(options.huber_px), cam_params[view.camera].data(),
                               board_params[b].data(), intr_params[view.camera].data());
    }
  }
  for (int c = 0; c < nc; ++c) {
    if (!problem.HasParameterBlock(cam_params[c].data())) continue;
    if (c == ref) problem.SetParameterBlockConstant(cam_params[c].data());
    if (!options.refine_intrinsics) {
      problem.SetParameterBlockConstant(intr_params[c].data());
    } else {
      std::vector<int> fixed;
      const bool rational = cams[c].intrinsics().IsRational();
      const bool k3 = cams[c].intrinsics().distortion[4] != 0.0;
      if (!k3 && !rational) fixed.push_back(8);
      if (!rational) fixed.insert(fixed.end(), {9, 10, 11});
      if (!fixed.empty()) problem.SetManifold(intr_params[c].data(), new ceres::SubsetManifold(12, fixed));
    }
  }
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::DENSE_SCHUR;
  so.max_num_iterations = options.max_iterations;
  so.function_tolerance = 1e-12;
  so.parameter_tolerance = 1e-12;
  so.gradient_tolerance = 1e-12;
  so.num_threads = 1;
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
  r.iterations = static_cast<int>(summary.iterations.size());
  progress("bundle adjustment: " + std::to_string(r.iterations) + " iterations, " + summary.message);
  if (summary.termination_type == ceres::FAILURE) {
    r.error = "bundle adjustment failed: " + summary.message;
    return r;
  }
  // 5. World frame.
  int wf = -1;
  if (options.world_frame_index >= 0) {
    for (size_t b = 0; b < frames.size(); ++b)
      if (frames[b] == options.world_frame_index) wf = static_cast<int>(b);
    if (wf < 0) {
      r.error = "frame " + std::to_string(options.world_frame_index) +
                " (--world-frame) does not show the board to two calibrated cameras";
      return r;
    }
  } else {
    size_t most = 0;
    for (size_t b = 0; b < frames.size(); ++b) {
      size_t cnt = 0;
      for (const auto& o : obs) cnt += o.second == static_cast<int>(b);
      if (cnt > most) most = cnt, wf = static_cast<int>(b);
    }
  }
  if (options.origin_corner < 0 || options.origin_corner >= board.NumCorners()) {
    r.error = "origin corner " + std::to_string(options.origin_corner) + " outside the board (0.." +
              std::to_string(board.NumCorners() - 1) + ")";
    return r;
  }
  Eigen::Isometry3d old_from_new = FromParams(board_params[wf].data());
  old_from_new.translation() = old_from_new * board.CornerInBoard(options.origin_corner);
  if (options.z_up) {
    int below = 0, n_placed = 0;
    for (int c = 0; c < nc; ++c) {
      if (!placed[c]) continue;
      ++n_placed;
      const Eigen::Vector3d center_new = old_from_new.inverse() * FromParams(cam_params[c].data()).inverse().translation();
      below += center_new.z() < 0;
    }
    if (2 * below > n_placed) old_from_new.linear() = old_from_new.linear() * Eigen::Vector3d(1, -1, -1).asDiagonal();
  }
  r.world_frame_index = frames[wf];
  r.rig.world_frame = "board at frame " + std::to_string(frames[wf]) + ": origin at corner " +
                      std::to_string(options.origin_corner) + ", X along the columns, Z " +
                      (options.z_up ? "towards the cameras (up)" : "the board normal") + ", metres";
  r.rig.board = board.ToString();
  r.rig_index.assign(nc, -1);
  r.camera_rms_px.assign(nc, -1);
  r.camera_views.assign(nc, 0);
  for (int c = 0; c < nc; ++c) {
    if (!placed[c]) continue;
    const Eigen::Isometry3d cam_from_new = FromParams(cam_params[c].data()) * old_from_new;
    r.rig_index[c] = static_cast<int>(r.rig.cameras.size());
    r.rig.cameras.emplace_back(cams[c].name(), cams[c].width(), cams[c].height(),
                               ParamsToIntrinsics(intr_params[c].data(), cams[c].intrinsics().skew), cam_from_new);
  }
  for (size_t b = 0; b < frames.size(); ++b) {
    r.board_frames.push_back(frames[b]);
    r.world_from_board.push_back(old_from_new.inverse() * FromParams(board_params[b].data()));
  }
  // Errors.
  std::vector<double> cam_sum(nc, 0);
  std::vector<long> cam_n(nc, 0);
  double total = 0;
  long total_n = 0;
  for (const auto& [v, b] : obs) {
    const View& view = views[v];
    const Camera& cam = r.rig.cameras[r.rig_index[view.camera]];
    const BoardDetection det = Relabel(view.det, syms[view.symmetry]);
    const double e = ObservationRms(cam, board, det, r.world_from_board[b]);
    r.views.push_back({view.camera, view.frame, static_cast<int>(det.ids.size()), e, view.symmetry});
    cam_sum[view.camera] += e * e * det.ids.size();
    cam_n[view.camera] += det.ids.size();
    ++r.camera_views[view.camera];
    total += e * e * det.ids.size();
    total_n += det.ids.size();
  }
  for (int c = 0; c < nc; ++c)
    if (cam_n[c]) r.camera_rms_px[c] = std::sqrt(cam_sum[c] / cam_n[c]);
  r.rms_px = total_n ? std::sqrt(total / total_n) : -1;
  r.rig.rms_px = r.rms_px;
  for (int c = 0; c < nc; ++c)
    if (placed[c] && r.camera_rms_px[c] > 1.0)
      r.warnings.push_back(cams[c].name() + ": reprojection RMS " + Fmt(r.camera_rms_px[c]) +
                           " px is high (check its intrinsics, or refine them with --refine-intrinsics)");
  for (const auto& d : r.disconnected) r.warnings.push_back("not calibrated: " + d);
  r.ok = true;
  return r;
}

bool AlignRigToReference(Rig* rig, const Rig& reference, bool with_scale, AlignmentReport* report,
                         std::string* error) {
  std::vector<Eigen::Vector3d> src, dst;
  std::vector<std::pair<int, int>> pairs;
  AlignmentReport rep;
  for (size_t i = 0; i < rig->cameras.size(); ++i) {
    const int j = reference.IndexOf(rig->cameras[i].name());
    if (j < 0) continue;
    pairs.emplace_back(static_cast<int>(i), j);
    rep.common.push_back(rig->cameras[i].name());
  }
  if (pairs.size() < 2) {
    *error = "fewer than 2 cameras with the same names in both rigs";
    return false;
  }
  for (const auto& [i, j] : pairs) {
    src.push_back(rig->cameras[i].center_in_world());
    dst.push_back(reference.cameras[j].center_in_world());
    if (pairs.size() < 3) {  // add a point one metre along each optical axis
      src.push_back(src.back() + rig->cameras[i].optical_axis_in_world());
      dst.push_back(dst.back() + reference.cameras[j].optical_axis_in_world());
    }
  }
  Eigen::Matrix3Xd S(3, src.size()), D(3, dst.size());
  for (size_t k = 0; k < src.size(); ++k) S.col(k) = src[k], D.col(k) = dst[k];
  const Eigen::Matrix4d M = Eigen::umeyama(S, D, with_scale);
  const Eigen::Matrix3d sR = M.block<3, 3>(0, 0);
  rep.scale = std::cbrt(sR.determinant());
  const Eigen::Matrix3d R = sR / rep.scale;
  const Eigen::Vector3d t = M.block<3, 1>(0, 3);
  rep.ref_from_rig.linear() = R;
  rep.ref_from_rig.translation() = t;
  double sum = 0;
  for (auto& cam : rig->cameras) {
    // New centre = s R C + t; new rotation = R_cam R^T.
    const Eigen::Vector3d c = rep.scale * R * cam.center_in_world() + t;
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = cam.cam_from_world().linear() * R.transpose();
    T.translation() = -T.linear() * c;
    cam.set_cam_from_world(T);
  }
  for (const auto& [i, j] : pairs)
    sum += (rig->cameras[i].center_in_world() - reference.cameras[j].center_in_world()).squaredNorm();
  rep.rms_center_m = std::sqrt(sum / pairs.size());
  rig->world_frame = reference.world_frame + " (aligned on camera centres)";
  if (report) *report = rep;
  return true;
}

}  // namespace conetrack::calib
