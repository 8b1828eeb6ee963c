// Subject shape from the visual hull; see hull_shape.h.
#include "tracker/hull_shape.h"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>

#include <Eigen/Cholesky>
#include <Eigen/Geometry>

namespace conetrack::tracker {

bool HullShapeOptions::IsValid(std::string* error) const {
  std::string e;
  if (!(voxel_m > 0)) e = "voxel_m must be > 0";
  else if (!(end_trim >= 0 && end_trim < 0.5)) e = "end_trim must be in [0, 0.5)";
  else if (!(reach > 0)) e = "reach must be > 0";
  else if (!(quantile > 0 && quantile < 1)) e = "quantile must be in (0, 1)";
  else if (min_voxels < 1) e = "min_voxels must be >= 1";
  else if (!(max_change > 0 && max_change < 1)) e = "max_change must be in (0, 1)";
  else if (!(extent_trim >= 0 && extent_trim < 0.5)) e = "extent_trim must be in [0, 0.5)";
  if (error) *error = e.empty() ? "" : "HullShapeOptions: " + e;
  return e.empty();
}

double EllipseMarginalQuantile(double q) {
  double lo = 0, hi = 1;
  for (int i = 0; i < 60; ++i) {
    const double t = 0.5 * (lo + hi);
    const double p = (2 / M_PI) * (std::asin(t) + t * std::sqrt(1 - t * t));
    (p < q ? lo : hi) = t;
  }
  return 0.5 * (lo + hi);
}

namespace {

double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  const size_t k = std::min(v.size() - 1, static_cast<size_t>(q * (v.size() - 1) + 0.5));
  std::nth_element(v.begin(), v.begin() + k, v.end());
  return v[k];
}

// The assignment distance d_p(X) of hull_shape.h for X in cone coordinates.
double AssignDistance(const Cone& c, const Eigen::Vector3d& x) {
  const double zc = std::clamp(x.z(), c.z1, c.z2);
  const double rp = 0.5 * (c.a + c.b) * std::max(1e-3, 1 + c.k * zc);
  const double r = std::hypot(x.x(), x.y());
  const double dz = std::max(0.0, std::max(c.z1 - x.z(), x.z() - c.z2));
  if (dz == 0 && r < rp) return (r - rp) / rp;
  return std::hypot(std::max(0.0, r - rp), dz);
}

}  // namespace

std::vector<PartSection> EstimatePartSections(const BodyModel& model, const Pose& pose,
                                              const std::vector<Eigen::Vector3d>& voxels, const calib::Rig* rig,
                                              const HullShapeOptions& o) {
  std::string error;
  if (!o.IsValid(&error)) throw std::invalid_argument(error);
  KinematicsData fk(model);
  ForwardKinematics(model, pose, &fk, false);
  const int np = model.num_parts();
  std::vector<Eigen::Isometry3d> cone_from_world(np);
  for (int p = 0; p < np; ++p)
    cone_from_world[p] = (fk.world_from_part[p] * model.parts()[p].cone.part_from_cone).inverse();
  std::vector<int> wanted;
  for (const std::string& n : o.parts) {
    const int p = model.PartIndex(n);
    if (p >= 0 && std::find(wanted.begin(), wanted.end(), p) == wanted.end()) wanted.push_back(p);
  }
  std::vector<std::vector<double>> us(np), vs(np);
  std::vector<bool> is_wanted(np, false);
  for (int p : wanted) is_wanted[p] = true;
  for (const Eigen::Vector3d& X : voxels) {
    int best = -1;
    double best_d = 1e30;
    Eigen::Vector3d best_x;
    for (int p = 0; p < np; ++p) {
      const Eigen::Vector3d x = cone_from_world[p] * X;
      const double d = AssignDistance(model.parts()[p].cone, x);
      if (d < best_d) best_d = d, best = p, best_x = x;
    }
    if (best < 0 || !is_wanted[best]) continue;
    const Cone& c = model.parts()[best].cone;
    const double len = c.z2 - c.z1;
    if (best_x.z() < c.z1 + o.end_trim * len || best_x.z() > c.z2 - o.end_trim * len) continue;
    const double s = std::max(1e-3, 1 + c.k * best_x.z());
    if (std::hypot(best_x.x(), best_x.y()) > o.reach * std::max(c.a, c.b) * s) continue;
    us[best].push_back(best_x.x() / s);
    vs[best].push_back(best_x.y() / s);
  }
  const double tq = EllipseMarginalQuantile(o.quantile);
  std::vector<PartSection> out;
  for (int p : wanted) {
    PartSection s;
    s.part = p;
    s.name = model.parts()[p].name;
    const Cone& cone = model.parts()[p].cone;
    s.a_model = cone.a;
    s.b_model = cone.b;
    s.voxels = static_cast<int>(us[p].size());
    s.ok = s.voxels >= o.min_voxels;
    if (!s.ok) {
      out.push_back(s);
      continue;
    }
    // Spread estimate (step 3): quantile of the deviation from the median, ellipse-marginal corrected.
    for (auto* w : {&us[p], &vs[p]}) {
      const double med = Quantile(*w, 0.5);
      std::vector<double> dev(w->size());
      for (size_t i = 0; i < w->size(); ++i) dev[i] = std::abs((*w)[i] - med);
      (w == &us[p] ? s.a : s.b) = Quantile(dev, o.quantile) / tq;
    }
    s.a_spread = s.a;
    s.b_spread = s.b;
    if (rig && o.method == HullShapeOptions::kSilhouetteTangents) {
      // Silhouette tangents (step 3'): per camera, the angular extremes of the section seen from the camera
      // centre projected along the axis, C (exact for a cylinder: its outline planes contain C and are parallel
      // to the axis); a tangent at angle alpha from the direction e to the section centre m has the normal
      // n = R(alpha) e_perp and the support h(n) = D |sin alpha|, D = |m - C|; h(n)^2 = a^2 n_x^2 + b^2 n_y^2.
      const double zmid = 0.5 * (cone.z1 + cone.z2);
      const double smid = std::max(1e-3, 1 + cone.k * zmid);
      const Eigen::Vector2d m(Quantile(us[p], 0.5), Quantile(vs[p], 0.5));
      Eigen::Matrix2d A = Eigen::Matrix2d::Zero();
      Eigen::Vector2d rhs = Eigen::Vector2d::Zero();
      int views = 0;
      std::vector<double> beta(us[p].size());
      for (const auto& cam : rig->cameras) {
        const Eigen::Vector3d cc = cone_from_world[p] * cam.center_in_world();
        const Eigen::Vector2d C(cc.x() / smid, cc.y() / smid);
        const double D = (m - C).norm();
        if (D < 1e-6 || std::hypot(cc.x(), cc.y()) < 0.3 * std::abs(cc.z() - zmid)) continue;  // along the axis
        const Eigen::Vector2d e = (m - C) / D, e_perp(-e.y(), e.x());
        for (size_t i = 0; i < beta.size(); ++i) {
          const Eigen::Vector2d q = Eigen::Vector2d(us[p][i], vs[p][i]) - C;
          beta[i] = std::atan2(e.x() * q.y() - e.y() * q.x(), e.dot(q));
        }
        for (double alpha : {Quantile(beta, 1 - o.extent_trim), Quantile(beta, o.extent_trim)}) {
          const Eigen::Vector2d n(std::cos(alpha) * e_perp.x() - std::sin(alpha) * e_perp.y(),
                                  std::sin(alpha) * e_perp.x() + std::cos(alpha) * e_perp.y());
          const double h = D * std::abs(std::sin(alpha)) + 0.5 * o.voxel_m / smid;
          const Eigen::Vector2d row(n.x() * n.x(), n.y() * n.y());
          A += row * row.transpose();
          rhs += row * h * h;
        }
        ++views;
      }
      const Eigen::Vector2d ab2 = A.ldlt().solve(rhs);
      if (views >= 2 && std::abs(A.determinant()) > 1e-6 && ab2.x() > 0 && ab2.y() > 0) {
        s.a = std::sqrt(ab2.x());
        s.b = std::sqrt(ab2.y());
      }
    }
    out.push_back(s);
  }
  return out;
}

std::vector<PartSection> MergePartSections(const std::vector<std::vector<PartSection>>& per_frame) {
  if (per_frame.empty()) return {};
  std::vector<PartSection> out = per_frame.front();
  for (size_t i = 0; i < out.size(); ++i) {
    double wa = 0, wb = 0, wsa = 0, wsb = 0;
    int n = 0;
    for (const auto& f : per_frame) {
      if (i >= f.size() || f[i].part != out[i].part || !f[i].ok) continue;
      wa += f[i].voxels * f[i].a;
      wb += f[i].voxels * f[i].b;
      wsa += f[i].voxels * f[i].a_spread;
      wsb += f[i].voxels * f[i].b_spread;
      n += f[i].voxels;
    }
    out[i].ok = n > 0;
    out[i].voxels = n;
    out[i].a = n ? wa / n : 0;
    out[i].b = n ? wb / n : 0;
    out[i].a_spread = n ? wsa / n : 0;
    out[i].b_spread = n ? wsb / n : 0;
  }
  return out;
}

HullAgreement CompareWithHull(const BodyModel& model, const Pose& pose, const VoxelHull& hull) {
  HullAgreement out;
  if (hull.nx == 0 || hull.step <= 0) return out;
  KinematicsData fk(model);
  ForwardKinematics(model, pose, &fk, false);
  const int np = model.num_parts();
  std::vector<Eigen::Isometry3d> cone_from_world(np), world_from_cone(np);
  for (int p = 0; p < np; ++p) {
    world_from_cone[p] = fk.world_from_part[p] * model.parts()[p].cone.part_from_cone;
    cone_from_world[p] = world_from_cone[p].inverse();
  }
  auto inside = [&](int p, const Eigen::Vector3d& x) {
    const Cone& c = model.parts()[p].cone;
    if (x.z() < c.z1 || x.z() > c.z2) return false;
    const double s = 1 + c.k * x.z();
    if (s <= 0) return false;
    const double u = x.x() / (c.a * s), v = x.y() / (c.b * s);
    return u * u + v * v <= 1;
  };
  // Hull voxels explained by some cone.
  size_t occupied = 0, unexplained = 0;
  for (int k = 0; k < hull.nz; ++k)
    for (int j = 0; j < hull.ny; ++j)
      for (int i = 0; i < hull.nx; ++i) {
        if (!hull.get(i, j, k)) continue;
        ++occupied;
        const Eigen::Vector3d X = hull.Centre(i, j, k);
        bool in = false;
        for (int p = 0; p < np && !in; ++p) in = inside(p, cone_from_world[p] * X);
        if (!in) ++unexplained;
      }
  out.unexplained = occupied ? static_cast<double>(unexplained) / occupied : 0;
  // Model volume outside the hull: each cone's interior on a grid of the hull's step (cone frame).
  const double h = hull.step;
  double total = 0, outside = 0;
  for (int p = 0; p < np; ++p) {
    const Cone& c = model.parts()[p].cone;
    const double smax = std::max({1.0, 1 + c.k * c.z1, 1 + c.k * c.z2});
    const int nx = std::max(1, static_cast<int>(std::ceil(2 * c.a * smax / h)));
    const int ny = std::max(1, static_cast<int>(std::ceil(2 * c.b * smax / h)));
    const int nz = std::max(1, static_cast<int>(std::ceil((c.z2 - c.z1) / h)));
    const double dx = 2 * c.a * smax / nx, dy = 2 * c.b * smax / ny, dz = (c.z2 - c.z1) / nz;
    for (int kz = 0; kz < nz; ++kz)
      for (int ky = 0; ky < ny; ++ky)
        for (int kx = 0; kx < nx; ++kx) {
          const Eigen::Vector3d x(-c.a * smax + (kx + 0.5) * dx, -c.b * smax + (ky + 0.5) * dy, c.z1 + (kz + 0.5) * dz);
          if (!inside(p, x)) continue;
          const double vol = dx * dy * dz;
          total += vol;
          const Eigen::Vector3d g = ((world_from_cone[p] * x) - hull.lo) / h;
          if (!hull.get(static_cast<int>(std::floor(g.x())), static_cast<int>(std::floor(g.y())),
                        static_cast<int>(std::floor(g.z()))))
            outside += vol;
        }
  }
  out.outside = total > 0 ? outside / total : 0;
  return out;
}

BodyModel ApplyPartSections(const BodyModel& model, const std::vector<PartSection>& sections,
                            const HullShapeOptions& o, std::string* log) {
  std::ostringstream l;
  l.precision(3);
  BodyModel m = model;
  for (const PartSection& s : sections) {
    if (!s.ok) {
      l << s.name << ": " << s.voxels << " voxels, not estimated\n";
      continue;
    }
    double a = s.a, b = s.b;
    int n = s.voxels;
    if (o.symmetric) {
      const int mirror = model.MirrorPart(s.part);
      for (const PartSection& t : sections)
        if (mirror != s.part && t.part == mirror && t.ok) {
          a = (s.voxels * s.a + t.voxels * t.a) / (s.voxels + t.voxels);
          b = (s.voxels * s.b + t.voxels * t.b) / (s.voxels + t.voxels);
          n += t.voxels;
        }
    }
    const Cone& c = model.parts()[s.part].cone;
    const double sa = std::clamp(a / c.a, 1 - o.max_change, 1 + o.max_change);
    const double sb = std::clamp(b / c.b, 1 - o.max_change, 1 + o.max_change);
    m = m.WithPartScale(s.part, 1.0, sa, sb);
    l << s.name << ": " << n << " voxels, a " << c.a << " -> " << a << " (x" << sa << "), b " << c.b << " -> " << b
      << " (x" << sb << ")\n";
  }
  if (log) *log = l.str();
  return m;
}

}  // namespace conetrack::tracker
