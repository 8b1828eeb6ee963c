#include "tracker/retarget.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <functional>
#include <iomanip>
#include <map>
#include <sstream>
#include <stdexcept>

#include "tracker/render.h"

namespace conetrack::tracker {
namespace {

constexpr double kDeg = M_PI / 180.0;

std::vector<std::string> SplitWords(const std::string& line) {
  std::vector<std::string> out;
  std::istringstream is(line);
  std::string w;
  while (is >> w) {
    if (w[0] == '#') break;
    out.push_back(w);
  }
  return out;
}

std::vector<std::string> SplitAlternatives(const std::string& s) {
  std::vector<std::string> out;
  std::string cur;
  for (char c : s) {
    if (c == '|') {
      if (!cur.empty()) out.push_back(cur);
      cur.clear();
    } else {
      cur.push_back(c);
    }
  }
  if (!cur.empty()) out.push_back(cur);
  return out;
}

// Joint name without a namespace prefix ("mixamorig:LeftArm" -> "LeftArm").
std::string BareName(const std::string& n) {
  const size_t p = n.rfind(':');
  return p == std::string::npos ? n : n.substr(p + 1);
}

int FindJoint(const Bvh& bvh, const std::string& alternatives) {
  for (const auto& name : SplitAlternatives(alternatives))
    for (size_t i = 0; i < bvh.joints.size(); ++i)
      if (bvh.joints[i].name == name || BareName(bvh.joints[i].name) == name) return static_cast<int>(i);
  return -1;
}

bool IsDescendant(const Bvh& bvh, int joint, int ancestor) {
  for (int a = bvh.joints[joint].parent; a >= 0; a = bvh.joints[a].parent)
    if (a == ancestor) return true;
  return false;
}

// Minimal rotation taking unit vector a onto unit vector b.
Eigen::Matrix3d MinRotation(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return Eigen::Quaterniond::FromTwoVectors(a, b).toRotationMatrix();
}

// BVH axes -> model axes.
Eigen::Matrix3d AxesFromBvh(char up) {
  Eigen::Matrix3d W = Eigen::Matrix3d::Identity();
  if (up == 'y') W << 1, 0, 0, 0, 0, -1, 0, 1, 0;  // (x, y, z) -> (x, -z, y)
  return W;
}

// Zero-pose bone direction of a model part (world): towards its main child's
// joint (the child nearest to the body's mid-plane x = 0, i.e. the neck for the
// thorax and the abdomen for the pelvis), or towards the far end of its cone.
Eigen::Vector3d ModelBoneDirection(const BodyModel& m, int part) {
  const Part& p = m.parts()[part];
  int best = -1;
  for (int c = 0; c < m.num_parts(); ++c)
    if (m.parts()[c].parent == part &&
        (best < 0 || std::abs(m.parts()[c].joint_in_world_zero.x()) < std::abs(m.parts()[best].joint_in_world_zero.x()) - 1e-9))
      best = c;
  Eigen::Vector3d d;
  if (best >= 0) {
    d = m.parts()[best].joint_in_world_zero - p.joint_in_world_zero;
  } else {
    d = p.cone.part_from_cone * Eigen::Vector3d(0, 0, p.cone.z2);  // part frame = world axes at zero pose
  }
  return d.normalized();
}

// Bounded least squares (method step 8): minimises |r(q)|^2 over the DOFs `vars` of *q within the model's joint
// limits, from *q (clamped first). Levenberg-Marquardt with numeric central differences and an active set: a
// variable at a bound whose gradient points out of the box is held there for the step, the others take the
// damped Gauss-Newton step, which is then projected into the box. Returns the final |r|^2.
double BoundedLeastSquares(const BodyModel& model, const std::vector<int>& vars,
                           const std::function<Eigen::VectorXd(const Eigen::VectorXd&)>& residual, Eigen::VectorXd* q) {
  const int n = static_cast<int>(vars.size());
  auto project = [&](Eigen::VectorXd* x) {
    for (int v : vars) (*x)[v] = std::clamp((*x)[v], model.dofs()[v].lower_rad, model.dofs()[v].upper_rad);
  };
  project(q);
  Eigen::VectorXd r = residual(*q);
  double cost = r.squaredNorm();
  double lambda = 1e-4;
  constexpr double kH = 1e-6, kAtBound = 1e-9;
  for (int it = 0; it < 100 && cost > 1e-28; ++it) {
    Eigen::MatrixXd J(r.size(), n);
    for (int k = 0; k < n; ++k) {
      Eigen::VectorXd qp = *q, qm = *q;
      qp[vars[k]] += kH;
      qm[vars[k]] -= kH;
      J.col(k) = (residual(qp) - residual(qm)) / (2 * kH);
    }
    const Eigen::VectorXd g = J.transpose() * r;
    std::vector<int> moving;  // the variables not held at a bound
    for (int k = 0; k < n; ++k) {
      const Dof& d = model.dofs()[vars[k]];
      const double x = (*q)[vars[k]];
      const bool held = (x <= d.lower_rad + kAtBound && g[k] > 0) || (x >= d.upper_rad - kAtBound && g[k] < 0);
      if (!held) moving.push_back(k);
    }
    if (moving.empty()) break;
    const int m = static_cast<int>(moving.size());
    Eigen::MatrixXd A(m, m);
    Eigen::VectorXd b(m);
    for (int i = 0; i < m; ++i) {
      b[i] = g[moving[i]];
      for (int j = 0; j < m; ++j) A(i, j) = J.col(moving[i]).dot(J.col(moving[j]));
    }
    bool improved = false;
    while (lambda <= 1e8) {
      Eigen::MatrixXd D = A;
      D.diagonal().array() += lambda * (1.0 + A.diagonal().array());
      const Eigen::VectorXd step = -D.ldlt().solve(b);
      Eigen::VectorXd trial = *q;
      for (int i = 0; i < m; ++i) trial[vars[moving[i]]] += step[i];
      project(&trial);
      const Eigen::VectorXd rt = residual(trial);
      const double ct = rt.squaredNorm();
      if (ct < cost) {
        const double moved = (trial - *q).norm();
        *q = trial;
        r = rt;
        improved = cost - ct > 1e-14 * cost && moved > 1e-12;
        cost = ct;
        lambda = std::max(1e-9, lambda * 0.3);
        break;
      }
      lambda *= 10;
    }
    if (!improved) break;
  }
  return cost;
}

struct ResolvedEntry {
  int part = -1;
  int joint = -1;
  int end_joint = -1;       // -1 with use_end_site: End Site
  bool use_end_site = false;
  int roll_joint = -1;      // method step 6 (-1: none)
  bool swing_only = false;  // method step 7 (and RetargetOptions::swing_only_parts)
  Eigen::Matrix3d correction = Eigen::Matrix3d::Identity();  // C_p
};

}  // namespace

RetargetMapping CmuMapping() {
  RetargetMapping m;
  m.source = "cmu";
  m.entries = {
      {"pelvis", "Hips", "LowerBack|Spine", 0, "", false},
      {"abdomen", "LowerBack|Spine", "Spine|Spine1", 0, "", false},
      {"thorax", "Spine1|Spine2|Spine", "Neck|Neck1|Head", 0, "", false},
      {"neck", "Neck1|Neck", "Head", 0, "", false},
      {"head", "Head", "end|HeadTop_End", 0, "", false},
      {"l_clavicle", "LeftShoulder", "LeftArm", 0, "", false},
      {"l_upperarm", "LeftArm", "LeftForeArm", 0, "", false},
      {"l_forearm", "LeftForeArm", "LeftHand", 0, "LeftHand", false},
      {"l_hand", "LeftFingerBase|LeftHand", "LeftHandIndex1|LeftHandMiddle1|end", 0, "", false},
      {"r_clavicle", "RightShoulder", "RightArm", 0, "", false},
      {"r_upperarm", "RightArm", "RightForeArm", 0, "", false},
      {"r_forearm", "RightForeArm", "RightHand", 0, "RightHand", false},
      {"r_hand", "RightFingerBase|RightHand", "RightHandIndex1|RightHandMiddle1|end", 0, "", false},
      {"l_thigh", "LeftUpLeg", "LeftLeg", 0, "", false},
      {"l_shin", "LeftLeg", "LeftFoot", 0, "", false},
      {"l_foot", "LeftFoot", "LeftToeBase|LeftToe|end", 0, "", true},
      {"r_thigh", "RightUpLeg", "RightLeg", 0, "", false},
      {"r_shin", "RightLeg", "RightFoot", 0, "", false},
      {"r_foot", "RightFoot", "RightToeBase|RightToe|end", 0, "", true},
  };
  return m;
}

RetargetMapping CommonMapping() {
  RetargetMapping m;
  m.source = "common";
  m.entries = {
      {"pelvis", "Hips", "Abdomen|Spine|Chest", 0, "", false},
      {"abdomen", "Abdomen|Spine|Chest", "Chest|Chest2|Neck", 0, "", false},
      {"thorax", "Chest2|Chest|Spine1", "Neck|Head", 0, "", false},
      {"neck", "Neck", "Head", 0, "", false},
      {"head", "Head", "end", 0, "", false},
      {"l_clavicle", "LeftCollar|LeftClavicle", "LeftShoulder", 0, "", false},
      {"l_upperarm", "LeftShoulder", "LeftElbow", 0, "", false},
      {"l_forearm", "LeftElbow", "LeftWrist", 0, "", false},
      {"l_hand", "LeftWrist", "", 0, "", false},
      {"r_clavicle", "RightCollar|RightClavicle", "RightShoulder", 0, "", false},
      {"r_upperarm", "RightShoulder", "RightElbow", 0, "", false},
      {"r_forearm", "RightElbow", "RightWrist", 0, "", false},
      {"r_hand", "RightWrist", "", 0, "", false},
      {"l_thigh", "LeftHip", "LeftKnee", 0, "", false},
      {"l_shin", "LeftKnee", "LeftAnkle", 0, "", false},
      {"l_foot", "LeftAnkle", "", 0, "", false},
      {"r_thigh", "RightHip", "RightKnee", 0, "", false},
      {"r_shin", "RightKnee", "RightAnkle", 0, "", false},
      {"r_foot", "RightAnkle", "", 0, "", false},
  };
  return m;
}

RetargetMapping ParseRetargetMapping(const std::string& text, const std::string& source) {
  RetargetMapping m;
  m.source = source;
  std::istringstream is(text);
  std::string line;
  int n = 0;
  bool header = false;
  auto fail = [&](const std::string& msg) { throw BvhError(source + ":" + std::to_string(n) + ": " + msg); };
  while (std::getline(is, line)) {
    ++n;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    const auto w = SplitWords(line);
    if (w.empty()) continue;
    if (!header) {
      if (w.size() != 2 || w[0] != "conetrack-bvh-map" || w[1] != "1")
        fail("expected the header 'conetrack-bvh-map 1', found '" + line + "'");
      header = true;
      continue;
    }
    if (w[0] == "map") {
      if (w.size() < 3 || w.size() > 4) fail("expected 'map <model part> <bvh joint> [<bone end joint>|end]'");
      m.entries.push_back({w[1], w[2], w.size() == 4 ? w[3] : "", n, "", false});
    } else if (w[0] == "roll") {
      if (w.size() != 3) fail("expected 'roll <model part> <bvh joint>'");
      auto it = std::find_if(m.entries.begin(), m.entries.end(), [&](const auto& e) { return e.part == w[1]; });
      if (it == m.entries.end()) fail("'roll " + w[1] + "' before the part's 'map' line");
      it->roll_joint = w[2];
    } else if (w[0] == "swing") {
      if (w.size() != 2) fail("expected 'swing <model part>'");
      auto it = std::find_if(m.entries.begin(), m.entries.end(), [&](const auto& e) { return e.part == w[1]; });
      if (it == m.entries.end()) fail("'swing " + w[1] + "' before the part's 'map' line");
      it->swing_only = true;
    } else if (w[0] == "scale") {
      char* end = nullptr;
      const double v = w.size() == 2 ? std::strtod(w[1].c_str(), &end) : 0;
      if (w.size() != 2 || end != w[1].c_str() + w[1].size() || !(v > 0)) fail("expected 'scale <metres per unit>' > 0");
      m.scale_m_per_unit = v;
    } else if (w[0] == "up") {
      if (w.size() != 2 || (w[1] != "y" && w[1] != "z")) fail("expected 'up y' or 'up z'");
      m.up_axis = w[1][0];
    } else {
      fail("unknown statement '" + w[0] + "' (expected map, roll, swing, scale or up)");
    }
  }
  if (!header) throw BvhError(source + ":1: empty mapping file (expected 'conetrack-bvh-map 1')");
  if (m.entries.empty()) throw BvhError(source + ":" + std::to_string(n) + ": the mapping has no 'map' line");
  return m;
}

RetargetMapping LoadRetargetMapping(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw BvhError(path + ": cannot open the mapping file");
  std::stringstream ss;
  ss << in.rdbuf();
  return ParseRetargetMapping(ss.str(), path);
}

std::string RetargetReport::Summary() const {
  std::ostringstream o;
  o.setf(std::ios::fixed);
  o.precision(2);
  o << "retarget: naming " << naming << ", " << mapping.size() << " parts mapped, scale " << std::setprecision(4)
    << scale_m_per_unit << " m/unit" << (scale_auto_detected ? " (auto-detected)" : "") << std::setprecision(2)
    << ", subject height ~" << subject_height_m << " m, " << bvh_frames_used << " BVH frames at " << bvh_fps
    << " fps (skipped " << skipped_frames << ")\n";
  o << "retarget: residuals: joint centres mean " << std::setprecision(1) << mean_joint_residual_mm << " mm, max "
    << max_joint_residual_mm << " mm (includes bone-length differences between model and subject); bone directions mean "
    << std::setprecision(2) << mean_bone_direction_error_deg << " deg, max " << max_bone_direction_error_deg
    << " deg; " << clamped_angles << " joint-angle values outside the limits\n";
  if (!outside_limits_per_dof.empty()) {
    o << "retarget: most often outside the limits (BVH frames):";
    for (size_t k = 0; k < outside_limits_per_dof.size() && k < 6; ++k)
      o << " " << outside_limits_per_dof[k].first << " " << outside_limits_per_dof[k].second;
    o << "\n";
  }
  if (fits_outside_limits > 0)
    o << "retarget: " << fits_outside_limits << " joint fits left the limits, " << bounded_fits
      << " of them re-solved inside (step 8); the limits cost those parts " << std::setprecision(2)
      << mean_limit_residual_deg << " deg of orientation on average, at most " << max_limit_residual_deg << " deg\n";
  if (!bone_direction_error_deg_per_part.empty()) {
    auto worst = bone_direction_error_deg_per_part;
    std::sort(worst.begin(), worst.end(), [](const auto& a, const auto& b) { return a.second > b.second; });
    o << "retarget: largest bone-direction errors (mean deg):";
    for (size_t k = 0; k < worst.size() && k < 5; ++k) o << " " << worst[k].first << " " << worst[k].second;
    o << "\n";
  }
  o << "retarget: re-centred by (" << recentre_offset_m.x() << ", " << recentre_offset_m.y()
    << ") m; horizontal range " << horizontal_range_m.x() << " x " << horizontal_range_m.y() << " m\n";
  for (const auto& w : warnings) o << "warning: " << w << "\n";
  return o.str();
}

RetargetResult RetargetBvh(const Bvh& bvh, const BodyModel& model_in, const RetargetOptions& options,
                           const RetargetMapping* mapping_in) {
  RetargetResult result{model_in, {}, {}};
  RetargetReport& rep = result.report;
  const std::string where = bvh.source + ": ";
  if (bvh.num_frames() == 0) throw BvhError(where + "the clip has no frame");

  RetargetMapping mapping;
  if (mapping_in) {
    mapping = *mapping_in;
  } else if (FindJoint(bvh, "LeftUpLeg") >= 0 && FindJoint(bvh, "LeftArm") >= 0) {
    mapping = CmuMapping();
  } else if (FindJoint(bvh, "LeftHip") >= 0 && FindJoint(bvh, "LeftKnee") >= 0) {
    mapping = CommonMapping();
  } else {
    throw BvhError(where + "unknown skeleton naming (neither CMU 'LeftUpLeg/LeftArm' nor 'LeftHip/LeftKnee' "
                           "joints): give a mapping file (see tracker/retarget.h)");
  }
  rep.naming = mapping.source;
  const Eigen::Matrix3d W = AxesFromBvh(mapping.up_axis);

  // Rest pose of the BVH.
  std::vector<Eigen::Isometry3d> rest;
  bvh.ForwardKinematics(-1, &rest);
  // A bone end must lie away from its joint in the rest pose: skeletons such as
  // the CMU conversion have zero-length links (Hips -> LowerBack, Spine1 -> Neck,
  // LeftHand -> LeftFingerBase). A zero-length end is replaced by its first
  // descendant that is not at the joint.
  auto rest_distance = [&](int joint, int end) {
    return (rest[end].translation() - rest[joint].translation()).norm();
  };
  double rest_extent = 0;
  for (const auto& T : rest) rest_extent = std::max(rest_extent, T.translation().norm());
  const double zero_length = 1e-6 * std::max(rest_extent, 1e-9);
  auto away_from = [&](int joint, int end) {
    while (end >= 0 && rest_distance(joint, end) <= zero_length) {
      const auto& ch = bvh.joints[end].children;
      end = ch.empty() ? -1 : ch[0];
    }
    return end;
  };

  // Resolve the mapping.
  std::vector<ResolvedEntry> entries;
  std::vector<int> entry_of_part(model_in.num_parts(), -1);
  for (const auto& e : mapping.entries) {
    const std::string at = e.line > 0 ? mapping.source + ":" + std::to_string(e.line) + ": " : where;
    ResolvedEntry r;
    r.part = model_in.PartIndex(e.part);
    if (r.part < 0) {
      if (e.line > 0) throw BvhError(at + "unknown model part '" + e.part + "'");
      continue;
    }
    if (entry_of_part[r.part] >= 0) throw BvhError(at + "part '" + e.part + "' is mapped twice");
    r.joint = FindJoint(bvh, e.joint);
    if (r.joint < 0) {
      if (e.line > 0) throw BvhError(at + "the BVH has no joint '" + e.joint + "'");
      rep.warnings.push_back("part " + e.part + " not mapped: no BVH joint " + e.joint);
      continue;
    }
    const BvhJoint& j = bvh.joints[r.joint];
    bool resolved = false;
    for (const auto& alt : SplitAlternatives(e.end_joint)) {
      if (alt == "end") {
        if (j.has_end_site) {
          r.use_end_site = true;
          resolved = true;
          break;
        }
        continue;
      }
      const int k = FindJoint(bvh, alt);
      if (k >= 0 && IsDescendant(bvh, k, r.joint) && rest_distance(r.joint, k) > zero_length) {
        r.end_joint = k;
        resolved = true;
        break;
      }
    }
    for (const auto& alt : SplitAlternatives(e.end_joint)) {  // only zero-length ends named: descend
      const int k = alt == "end" ? -1 : FindJoint(bvh, alt);
      if (resolved || k < 0 || !IsDescendant(bvh, k, r.joint)) continue;
      const int d = away_from(r.joint, k);
      if (d >= 0) {
        r.end_joint = d;
        resolved = true;
      }
    }
    if (!resolved && !e.end_joint.empty() && e.line > 0)
      throw BvhError(at + "no bone end '" + e.end_joint + "' below joint '" + j.name + "'");
    if (!resolved) {
      if (!j.children.empty() && away_from(r.joint, j.children[0]) >= 0) {
        r.end_joint = away_from(r.joint, j.children[0]);
      } else if (j.has_end_site) {
        r.use_end_site = true;
      } else {
        throw BvhError(where + "joint '" + j.name + "' (line " + std::to_string(j.line) +
                       ") has neither a child nor an End Site to give the bone direction of part " + e.part);
      }
    }
    if (options.roll_joints && !e.roll_joint.empty()) {
      for (const auto& alt : SplitAlternatives(e.roll_joint)) {
        const int k = FindJoint(bvh, alt);
        if (k >= 0 && IsDescendant(bvh, k, r.joint)) {
          r.roll_joint = k;
          break;
        }
      }
      if (r.roll_joint < 0 && e.line > 0)
        throw BvhError(at + "no roll joint '" + e.roll_joint + "' below joint '" + j.name + "'");
    }
    r.swing_only = e.swing_only && options.swing_only_parts;
    entry_of_part[r.part] = static_cast<int>(entries.size());
    entries.push_back(r);
    rep.mapping.emplace_back(e.part, j.name);
  }
  const int root_entry = entry_of_part[model_in.root()];
  if (root_entry < 0) throw BvhError(where + "the model's root part '" + model_in.parts()[0].name + "' is not mapped");

  auto bone_end = [&](const ResolvedEntry& r, const std::vector<Eigen::Isometry3d>& T) {
    return r.use_end_site ? bvh.EndSiteInWorld(r.joint, T) : Eigen::Vector3d(T[r.end_joint].translation());
  };

  // Leg length (hip -> knee -> ankle) of the BVH subject and of the model: the
  // unit scale (auto) and the subject's height. Torso proportions of BVH
  // skeletons vary too much (the CMU conversion's is short) to use the head.
  auto leg_length_bvh = [&](const char* thigh, const char* shin) {
    const int t = entry_of_part[model_in.PartIndex(thigh)], s = entry_of_part[model_in.PartIndex(shin)];
    if (t < 0 || s < 0) return 0.0;
    return (bone_end(entries[t], rest) - rest[entries[t].joint].translation()).norm() +
           (bone_end(entries[s], rest) - rest[entries[s].joint].translation()).norm();
  };
  const double leg_units = 0.5 * (leg_length_bvh("l_thigh", "l_shin") + leg_length_bvh("r_thigh", "r_shin"));
  const int mt = model_in.PartIndex("l_thigh"), ms = model_in.PartIndex("l_shin"), mf = model_in.PartIndex("l_foot");
  const double leg_model = (mt >= 0 && ms >= 0 && mf >= 0)
                               ? (model_in.parts()[ms].joint_in_world_zero - model_in.parts()[mt].joint_in_world_zero).norm() +
                                     (model_in.parts()[mf].joint_in_world_zero - model_in.parts()[ms].joint_in_world_zero).norm()
                               : 0.0;
  double scale = options.scale_m_per_unit > 0 ? options.scale_m_per_unit : mapping.scale_m_per_unit;
  if (!(scale > 0)) {
    if (!(leg_units > 0)) throw BvhError(where + "cannot auto-detect the unit scale (no legs mapped): give --bvh-scale");
    // Metres, centimetres, inches, CMU units (1/0.45 inch), millimetres: the one
    // that gives the most plausible leg length (0.85 m).
    double best = 0, best_err = 1e9;
    for (const double s : {1.0, 0.01, 0.0254, 0.0254 / 0.45, 0.001}) {
      const double err = std::abs(std::log(leg_units * s / 0.85));
      if (err < best_err) {
        best_err = err;
        best = s;
      }
    }
    if (best_err > std::log(1.6))
      rep.warnings.push_back("unit scale uncertain: leg length " + std::to_string(leg_units) + " units; using " +
                             std::to_string(best) + " m/unit (override with --bvh-scale)");
    scale = best;
    rep.scale_auto_detected = true;
  }
  rep.scale_m_per_unit = scale;
  rep.subject_height_m = (leg_model > 0 && leg_units > 0) ? model_in.height_m() * leg_units * scale / leg_model : 0;
  if (options.scale_model_to_subject && rep.subject_height_m > 0.5 && rep.subject_height_m < 2.5)
    result.model = model_in.Scaled(rep.subject_height_m);
  const BodyModel& model = result.model;

  // Heading of the BVH rest pose: the model's +x (subject's right) goes to the
  // direction from the left hip to the right hip.
  Eigen::Matrix3d H = Eigen::Matrix3d::Identity();
  {
    const int l = entry_of_part[model.PartIndex("l_thigh")], r = entry_of_part[model.PartIndex("r_thigh")];
    const int la = entry_of_part[model.PartIndex("l_upperarm")], ra = entry_of_part[model.PartIndex("r_upperarm")];
    Eigen::Vector3d right = Eigen::Vector3d::Zero();
    if (l >= 0 && r >= 0) right = W * (rest[entries[r].joint].translation() - rest[entries[l].joint].translation());
    if (right.head<2>().norm() < 1e-9 && la >= 0 && ra >= 0)
      right = W * (rest[entries[ra].joint].translation() - rest[entries[la].joint].translation());
    if (right.head<2>().norm() < 1e-9) {
      rep.warnings.push_back("cannot tell the subject's facing from the rest pose; assuming the model's");
    } else {
      H = Eigen::AngleAxisd(std::atan2(right.y(), right.x()), Eigen::Vector3d::UnitZ()).toRotationMatrix();
    }
  }
  for (auto& r : entries) {
    const Eigen::Vector3d d_bvh = (W * (bone_end(r, rest) - rest[r.joint].translation())).normalized();
    const Eigen::Vector3d d_model = H * ModelBoneDirection(model, r.part);
    r.correction = MinRotation(d_model, d_bvh) * H;
  }

  // Frames to use: drop an added T-pose frame 0 (all joint rotations small and
  // a jump of more than 20 degrees to frame 1), as in the CMU conversion.
  int skip = options.skip_frames;
  if (skip < 0) {
    skip = 0;
    if (bvh.num_frames() > 2) {
      double max0 = 0, jump = 0;
      for (size_t ji = 1; ji < bvh.joints.size(); ++ji) {
        const auto& j = bvh.joints[ji];
        for (size_t c = 0; c < j.channels.size(); ++c) {
          if (static_cast<int>(j.channels[c]) < 3) continue;
          const int col = j.first_channel + static_cast<int>(c);
          max0 = std::max(max0, std::abs(bvh.frames(0, col)));
          jump = std::max(jump, std::abs(bvh.frames(1, col) - bvh.frames(0, col)));
        }
      }
      if (max0 <= 25 && jump > 20) skip = 1;
    }
  }
  if (skip >= bvh.num_frames()) throw BvhError(where + "skipping " + std::to_string(skip) + " frames leaves none");
  rep.skipped_frames = skip;
  rep.bvh_frames_used = bvh.num_frames() - skip;
  // Frame times are printed with few digits (".0083333" for 120 fps): snap a
  // rate within 0.01 % of an integer to it, so that durations come out exact.
  rep.bvh_fps = bvh.fps();
  if (rep.bvh_fps > 0 && std::abs(rep.bvh_fps - std::round(rep.bvh_fps)) < 1e-4 * rep.bvh_fps)
    rep.bvh_fps = std::round(rep.bvh_fps);

  // Per frame: world rotations, then joint angles with the achieved parents.
  Motion raw;
  raw.name = bvh.source;
  raw.fps = rep.bvh_fps;
  std::vector<Eigen::Isometry3d> T;
  std::vector<Eigen::Matrix3d> achieved(model.num_parts());
  KinematicsData fk(model);
  double sum_res = 0, sum_dir = 0;
  std::vector<double> part_dir_sum(entries.size(), 0.0);
  long n_res = 0, n_dir = 0;
  std::vector<int> outside_per_dof(model.num_joint_dofs(), 0);
  double limit_residual_sum = 0;  // method step 8
  // Hinges (elbows, knees: fewer than 3 DOFs). Orientation transfer alone
  // would keep the BVH's own elbow/knee axis, which the model's hinge cannot
  // follow, and swing the forearm/shin off its bone. So a part p whose main
  // child c is a hinge is solved TOGETHER with c: the joint angles of both
  // minimise (Gauss-Newton, numeric derivatives, 4-5 unknowns)
  //   |R_p b_p - u|^2 + |R_c b_c - v|^2
  //   + eps^2 (|log(D_p^T R_p)|^2 + |log(D_c^T R_c)|^2)
  // with b the model bone directions, u, v the BVH bone directions and D the
  // orientation-transfer rotations: the bones follow the capture and the
  // orientations only settle what the bones leave free (the twist of a
  // straight limb). An exactly representable motion (a model-exported BVH) is
  // reproduced exactly: every term is zero at the truth.
  std::vector<int> hinge_child(model.num_parts(), -1);
  for (int c = 1; c < model.num_parts(); ++c) {
    const int p = model.parts()[c].parent;
    const auto& dofs = model.parts()[c].dofs;
    if (p <= 0 || dofs.empty() || dofs.size() >= 3 || entry_of_part[c] < 0 || entry_of_part[p] < 0) continue;
    if (model.parts()[p].dofs.empty()) continue;
    // Only the main child (the one that gives the parent's bone direction).
    if ((ModelBoneDirection(model, p) - (model.parts()[c].joint_in_world_zero - model.parts()[p].joint_in_world_zero).normalized()).norm() < 1e-9)
      hinge_child[p] = c;
  }
  // Roll-free round parts (method step 5): round cone coaxial with the bone (within 1 deg), 3 DOFs, no hinge
  // child, every child on a ball joint. roll_free_bone[p]: its bone direction (zero pose), set for those only.
  std::vector<char> roll_free(model.num_parts(), 0);
  std::vector<Eigen::Vector3d> roll_free_bone(model.num_parts(), Eigen::Vector3d::Zero());
  if (options.roll_free_round_parts)
    for (int p = 1; p < model.num_parts(); ++p) {
      const Part& part = model.parts()[p];
      if (part.dofs.size() != 3 || hinge_child[p] >= 0 || std::abs(part.cone.a - part.cone.b) > 1e-12) continue;
      const Eigen::Vector3d axis = part.cone.part_from_cone.linear().col(2);
      const Eigen::Vector3d bone = ModelBoneDirection(model, p);
      if (axis.dot(bone) < std::cos(M_PI / 180)) continue;
      bool ball_children = true, any_child = false;
      for (int c = 0; c < model.num_parts(); ++c)
        if (model.parts()[c].parent == p) {
          any_child = true;
          ball_children = ball_children && model.parts()[c].dofs.size() == 3;
        }
      roll_free[p] = any_child && ball_children;
      roll_free_bone[p] = bone;
    }
  // Swing-only parts (method step 7): the same swing, for the mapping's choice (no hinge child: its roll is the
  // hinge's).
  for (int p = 1; p < model.num_parts(); ++p)
    if (entry_of_part[p] >= 0 && entries[entry_of_part[p]].swing_only && hinge_child[p] < 0) {
      roll_free[p] = 1;
      roll_free_bone[p] = ModelBoneDirection(model, p);
    }
  // Orientation transfer (method step 3) of entry r's part: W R W^T C_p, where R is the BVH joint's world rotation,
  // turned by the roll of r's roll joint about the bone (method step 6): the twist part (about the bone axis a) of
  // the roll joint's rotation relative to the joint, q -> (q_w, (q_v . a) a) normalised.
  auto transferred = [&](const ResolvedEntry& r, const std::vector<Eigen::Isometry3d>& TT) {
    Eigen::Matrix3d R = TT[r.joint].linear();
    if (r.roll_joint >= 0) {
      const Eigen::Vector3d a = (bone_end(r, TT) - TT[r.joint].translation()).normalized();
      const Eigen::Quaterniond q(Eigen::Matrix3d(TT[r.roll_joint].linear() * R.transpose()));
      Eigen::Quaterniond twist(q.w(), 0, 0, 0);
      twist.vec() = q.vec().dot(a) * a;
      if (twist.norm() > 1e-9) R = twist.normalized().toRotationMatrix() * R;
    }
    return Eigen::Matrix3d(W * R * W.transpose() * r.correction);
  };
  std::vector<bool> solved_with_parent(model.num_parts(), false);
  auto bvh_dir = [&](int part, const std::vector<Eigen::Isometry3d>& TT) {
    const auto& r = entries[entry_of_part[part]];
    return Eigen::Vector3d((W * (bone_end(r, TT) - TT[r.joint].translation())).normalized());
  };
  // The residual of a hinge pair (p, c) (see above) for the parent's world rotation, the orientation-transfer
  // targets Dp, Dc and the BVH bone directions u, v.
  auto hinge_residual = [&model](int p, int c, const Eigen::Matrix3d& parent_world, const Eigen::Matrix3d& Dp,
                                 const Eigen::Matrix3d& Dc, const Eigen::Vector3d& u, const Eigen::Vector3d& v) {
    const Eigen::Vector3d bp = ModelBoneDirection(model, p), bc = ModelBoneDirection(model, c);
    return [&model, p, c, parent_world, Dp, Dc, u, v, bp, bc](const Eigen::VectorXd& qq) {
      constexpr double kEps = 0.1;
      const Eigen::Matrix3d Rp = parent_world * JointRotation(model, p, qq);
      const Eigen::Matrix3d Rc = Rp * JointRotation(model, c, qq);
      Eigen::Matrix<double, 12, 1> r;
      r << Rp * bp - u, Rc * bc - v, kEps * RotationVector(Dp.transpose() * Rp), kEps * RotationVector(Dc.transpose() * Rc);
      return r;
    };
  };
  // Joint solve of a hinge pair (p, c); writes both parts' angles (unclamped) into *q.
  auto solve_hinge_pair = [&](int p, int c, const Eigen::Matrix3d& parent_world, const Eigen::Matrix3d& Dp,
                              const Eigen::Matrix3d& Dc, const Eigen::Vector3d& u, const Eigen::Vector3d& v,
                              Eigen::VectorXd* q) {
    std::vector<int> vars = model.parts()[p].dofs;
    vars.insert(vars.end(), model.parts()[c].dofs.begin(), model.parts()[c].dofs.end());
    const auto residual = hinge_residual(p, c, parent_world, Dp, Dc, u, v);
    const int n = static_cast<int>(vars.size());
    Eigen::MatrixXd J(12, n);
    double lambda = 1e-6;
    Eigen::Matrix<double, 12, 1> r = residual(*q);
    for (int it = 0; it < 50 && r.squaredNorm() > 1e-28; ++it) {
      for (int k = 0; k < n; ++k) {
        Eigen::VectorXd qp = *q, qm = *q;
        qp[vars[k]] += 1e-6;
        qm[vars[k]] -= 1e-6;
        J.col(k) = (residual(qp) - residual(qm)) / 2e-6;
      }
      Eigen::MatrixXd A = J.transpose() * J;
      A.diagonal().array() += lambda * (1.0 + A.diagonal().array());
      const Eigen::VectorXd step = -A.ldlt().solve(J.transpose() * r);
      Eigen::VectorXd trial = *q;
      for (int k = 0; k < n; ++k) trial[vars[k]] += step[k];
      const Eigen::Matrix<double, 12, 1> rt = residual(trial);
      if (rt.squaredNorm() < r.squaredNorm()) {
        *q = trial;
        r = rt;
        lambda = std::max(1e-9, lambda * 0.3);
        if (step.norm() < 1e-13) break;
      } else {
        lambda *= 10;
        if (lambda > 1e6) break;
      }
    }
  };

  // Method step 8 for the fit of part p (with its hinge child c, or -1) over `vars`, whose free solution *q left
  // the limits: *q becomes the bounded solution of `target` (from the clamped angles and from `previous`, the
  // previous BVH frame's angles, with the continuity pull towards them), or the clamped angles when the bounded
  // solution is not bounded_fit_min_gain_deg nearer the free one. Returns what the limits cost (deg): the largest
  // angle between a part's world orientation (parent at parent_world) and the free solution's.
  auto solve_inside_limits = [&](int p, int c, const std::vector<int>& vars, const Eigen::Matrix3d& parent_world,
                                 const std::function<Eigen::VectorXd(const Eigen::VectorXd&)>& target,
                                 const Eigen::VectorXd* previous, Eigen::VectorXd* q) {
    const int nv = static_cast<int>(vars.size());
    auto residual = [&](const Eigen::VectorXd& qq) {
      const Eigen::VectorXd t = target(qq);
      Eigen::VectorXd r(t.size() + (previous ? nv : 0));
      r.head(t.size()) = t;
      if (previous)
        for (int k = 0; k < nv; ++k) r[t.size() + k] = options.bounded_fit_continuity * (qq[vars[k]] - (*previous)[vars[k]]);
      return r;
    };
    const Eigen::VectorXd free_solution = *q;
    Eigen::VectorXd best = free_solution;
    double best_cost = BoundedLeastSquares(model, vars, residual, &best);
    if (previous) {
      Eigen::VectorXd from_previous = free_solution;
      for (int d : vars) from_previous[d] = (*previous)[d];
      const double cost = BoundedLeastSquares(model, vars, residual, &from_previous);
      if (cost < best_cost) best = from_previous, best_cost = cost;
    }
    Eigen::VectorXd clamped = free_solution;
    for (int d : vars) clamped[d] = std::clamp(clamped[d], model.dofs()[d].lower_rad, model.dofs()[d].upper_rad);
    const Eigen::Matrix3d free_world = parent_world * JointRotation(model, p, free_solution);
    auto limit_cost_deg = [&](const Eigen::VectorXd& qq) {
      const Eigen::Matrix3d world = parent_world * JointRotation(model, p, qq);
      double deg = RotationVector(free_world.transpose() * world).norm() / kDeg;
      if (c >= 0) {
        const Eigen::Matrix3d free_c = free_world * JointRotation(model, c, free_solution);
        deg = std::max(deg, RotationVector(free_c.transpose() * (world * JointRotation(model, c, qq))).norm() / kDeg);
      }
      return deg;
    };
    const double cost_clamped = limit_cost_deg(clamped), cost_bounded = limit_cost_deg(best);
    const bool use_bounded = cost_clamped - cost_bounded >= options.bounded_fit_min_gain_deg;
    for (int d : vars) (*q)[d] = use_bounded ? best[d] : clamped[d];
    rep.bounded_fits += use_bounded;
    return use_bounded ? cost_bounded : cost_clamped;
  };

  for (int f = skip; f < bvh.num_frames(); ++f) {
    bvh.ForwardKinematics(f, &T);
    Pose pose = Pose::Zero(model);
    std::fill(solved_with_parent.begin(), solved_with_parent.end(), false);
    for (int p = 0; p < model.num_parts(); ++p) {
      const int e = entry_of_part[p];
      const int parent = model.parts()[p].parent;
      if (e < 0) {
        achieved[p] = parent < 0 ? Eigen::Matrix3d::Identity() : achieved[parent];
        continue;
      }
      const Eigen::Matrix3d desired = transferred(entries[e], T);
      if (parent < 0) {
        pose.root_rotation = desired;
        achieved[p] = desired;
        pose.root_translation_m = scale * (W * T[entries[e].joint].translation());
        continue;
      }
      Eigen::VectorXd unclamped = pose.joint_angles_rad;
      if (!solved_with_parent[p]) {
        Eigen::Matrix3d relative = achieved[parent].transpose() * desired;
        if (roll_free[p]) {
          // The swing only: the smallest rotation taking the bone (part frame = parent frame at zero) where the
          // transferred rotation takes it.
          const Eigen::Vector3d& b = roll_free_bone[p];
          relative = Eigen::Quaterniond::FromTwoVectors(b, relative * b).toRotationMatrix();
        }
        FitJointAngles(model, p, relative, false, &unclamped);
        const int c = hinge_child[p];
        const Eigen::Matrix3d desired_c = c >= 0 ? transferred(entries[entry_of_part[c]], T) : Eigen::Matrix3d::Identity();
        if (c >= 0) {
          FitJointAngles(model, c, (achieved[parent] * JointRotation(model, p, unclamped)).transpose() * desired_c, false,
                         &unclamped);
          solve_hinge_pair(p, c, achieved[parent], desired, desired_c, bvh_dir(p, T), bvh_dir(c, T), &unclamped);
        }
        // Method step 8: a solution outside the limits is replaced by the best one inside them.
        std::vector<int> vars = model.parts()[p].dofs;
        if (c >= 0) vars.insert(vars.end(), model.parts()[c].dofs.begin(), model.parts()[c].dofs.end());
        int outside = 0;
        for (int d : vars)
          if (unclamped[d] < model.dofs()[d].lower_rad || unclamped[d] > model.dofs()[d].upper_rad) {
            ++outside;
            if (options.clamp_to_limits) ++outside_per_dof[d];
          }
        if (options.clamp_to_limits) rep.clamped_angles += outside;
        if (outside > 0 && options.clamp_to_limits && options.bounded_fit) {  // method step 8
          std::function<Eigen::VectorXd(const Eigen::VectorXd&)> target;
          if (c >= 0) {
            const auto pair = hinge_residual(p, c, achieved[parent], desired, desired_c, bvh_dir(p, T), bvh_dir(c, T));
            target = [pair](const Eigen::VectorXd& qq) { return Eigen::VectorXd(pair(qq)); };
          } else {
            target = [&model, p, relative](const Eigen::VectorXd& qq) {
              return Eigen::VectorXd(RotationVector(JointRotation(model, p, qq).transpose() * relative));
            };
          }
          const double cost = solve_inside_limits(p, c, vars, achieved[parent], target,
                                                  raw.poses.empty() ? nullptr : &raw.poses.back().joint_angles_rad,
                                                  &unclamped);
          limit_residual_sum += cost;
          ++rep.fits_outside_limits;
          rep.max_limit_residual_deg = std::max(rep.max_limit_residual_deg, cost);
        }
        if (c >= 0) {
          for (int d : model.parts()[c].dofs) pose.joint_angles_rad[d] = unclamped[d];  // clamped when c is reached
          solved_with_parent[c] = true;
        }
      }
      for (int d : model.parts()[p].dofs) {
        double value = unclamped[d];
        if (options.clamp_to_limits) {
          value = std::clamp(unclamped[d], model.dofs()[d].lower_rad, model.dofs()[d].upper_rad);
          if (value != unclamped[d] && options.bounded_fit)
            throw std::logic_error("retarget: a bounded fit left a joint angle outside its limits");
        }
        pose.joint_angles_rad[d] = value;
      }
      achieved[p] = achieved[parent] * JointRotation(model, p, pose.joint_angles_rad);
    }
    // Residuals: joint centres and bone directions against the BVH.
    ForwardKinematics(model, pose, &fk);
    std::vector<Eigen::Vector3d> jp(entries.size());
    for (size_t k = 0; k < entries.size(); ++k) {
      const auto& r = entries[k];
      jp[k] = scale * (W * T[r.joint].translation());
      const double res = (fk.world_from_part[r.part].translation() - jp[k]).norm();
      sum_res += res;
      ++n_res;
      rep.max_joint_residual_mm = std::max(rep.max_joint_residual_mm, 1000 * res);
      const Eigen::Vector3d d_bvh = (W * (bone_end(r, T) - T[r.joint].translation())).normalized();
      const Eigen::Vector3d d_model = fk.world_from_part[r.part].linear() * ModelBoneDirection(model, r.part);
      const double ang = std::acos(std::clamp(d_bvh.dot(d_model), -1.0, 1.0)) / kDeg;
      sum_dir += ang;
      ++n_dir;
      part_dir_sum[k] += ang;
      rep.max_bone_direction_error_deg = std::max(rep.max_bone_direction_error_deg, ang);
    }
    raw.poses.push_back(pose);
  }
  rep.mean_joint_residual_mm = 1000 * sum_res / std::max<long>(1, n_res);
  rep.mean_bone_direction_error_deg = sum_dir / std::max<long>(1, n_dir);
  rep.mean_limit_residual_deg = limit_residual_sum / std::max(1, rep.fits_outside_limits);
  for (int d = 0; d < model.num_joint_dofs(); ++d)
    if (outside_per_dof[d] > 0) rep.outside_limits_per_dof.emplace_back(model.dofs()[d].name, outside_per_dof[d]);
  std::stable_sort(rep.outside_limits_per_dof.begin(), rep.outside_limits_per_dof.end(),
                   [](const auto& a, const auto& b) { return a.second > b.second; });
  for (size_t k = 0; k < entries.size(); ++k)
    rep.bone_direction_error_deg_per_part.emplace_back(model.parts()[entries[k].part].name,
                                                       part_dir_sum[k] / std::max(1, rep.bvh_frames_used));

  // Re-centre horizontally on the middle of the root's range.
  Eigen::Vector2d lo(1e300, 1e300), hi(-1e300, -1e300);
  for (const auto& p : raw.poses) {
    lo = lo.cwiseMin(p.root_translation_m.head<2>());
    hi = hi.cwiseMax(p.root_translation_m.head<2>());
  }
  rep.horizontal_range_m = hi - lo;
  if (options.recentre) {
    rep.recentre_offset_m = -0.5 * (lo + hi);
    for (auto& p : raw.poses) p.root_translation_m.head<2>() += rep.recentre_offset_m;
  }
  if (std::max(rep.horizontal_range_m.x(), rep.horizontal_range_m.y()) > options.capture_volume_m) {
    std::ostringstream o;
    o.precision(2);
    o << std::fixed << "the subject's root travels " << rep.horizontal_range_m.x() << " m x " << rep.horizontal_range_m.y()
      << " m, more than the " << options.capture_volume_m << " m capture volume: it may leave some views";
    rep.warnings.push_back(o.str());
  }
  if (rep.mean_bone_direction_error_deg > 5)
    rep.warnings.push_back("large bone-direction residual (" + std::to_string(rep.mean_bone_direction_error_deg) +
                           " deg mean): check the mapping");

  result.motion = (options.target_fps > 0 && std::abs(options.target_fps - raw.fps) > 1e-9)
                      ? ResampleMotion(raw, options.target_fps)
                      : raw;
  result.motion.name = bvh.source;
  if (options.max_frames > 0 && result.motion.num_frames() > options.max_frames)
    result.motion.poses.resize(options.max_frames);
  return result;
}

std::string MotionToBvh(const BodyModel& model, const Motion& motion, const BvhExportOptions& options) {
  static const std::map<std::string, std::string> kCommon = {
      {"pelvis", "Hips"},           {"abdomen", "Abdomen"},       {"thorax", "Chest"},          {"neck", "Neck"},
      {"head", "Head"},             {"l_clavicle", "LeftCollar"}, {"l_upperarm", "LeftShoulder"}, {"l_forearm", "LeftElbow"},
      {"l_hand", "LeftWrist"},      {"r_clavicle", "RightCollar"}, {"r_upperarm", "RightShoulder"}, {"r_forearm", "RightElbow"},
      {"r_hand", "RightWrist"},     {"l_thigh", "LeftHip"},       {"l_shin", "LeftKnee"},       {"l_foot", "LeftAnkle"},
      {"r_thigh", "RightHip"},      {"r_shin", "RightKnee"},      {"r_foot", "RightAnkle"}};
  const Eigen::Matrix3d W = AxesFromBvh('y');  // model -> BVH is W^T
  const double u = options.units_per_m;
  auto name_of = [&](int p) {
    const std::string& n = model.parts()[p].name;
    const auto it = kCommon.find(n);
    return options.name_prefix + (options.common_naming && it != kCommon.end() ? it->second : n);
  };
  const std::string& order = options.rotation_order;
  std::ostringstream o;
  o.precision(10);
  const char* nl = options.crlf ? "\r\n" : "\n";
  o << "HIERARCHY" << nl;
  std::vector<std::vector<int>> children(model.num_parts());
  for (int p = 1; p < model.num_parts(); ++p) children[model.parts()[p].parent].push_back(p);
  // Channel layout per part, in DFS order (= the order of the motion columns).
  std::vector<int> dfs;
  std::function<void(int, int)> emit = [&](int p, int depth) {
    dfs.push_back(p);
    const std::string ind(depth, '\t');
    o << ind << (p == model.root() ? "ROOT " : "JOINT ") << name_of(p) << nl << ind << "{" << nl;
    const Part& part = model.parts()[p];
    const Eigen::Vector3d off = p == model.root() ? Eigen::Vector3d::Zero() : Eigen::Vector3d(u * (W.transpose() * part.joint_in_parent));
    o << ind << "\tOFFSET " << off.x() << " " << off.y() << " " << off.z() << nl;
    const bool pos = p == model.root() || options.position_channels_on_all_joints;
    o << ind << "\tCHANNELS " << (pos ? 6 : 3);
    if (pos) o << " Xposition Yposition Zposition";
    for (char c : order) o << " " << static_cast<char>(std::toupper(c)) << "rotation";
    o << nl;
    for (int c : children[p]) emit(c, depth + 1);
    if (children[p].empty()) {
      const Eigen::Vector3d e = u * (W.transpose() * (part.cone.part_from_cone * Eigen::Vector3d(0, 0, part.cone.z2)));
      o << ind << "\tEnd Site" << nl << ind << "\t{" << nl << ind << "\t\tOFFSET " << e.x() << " " << e.y() << " " << e.z()
        << nl << ind << "\t}" << nl;
    }
    o << ind << "}" << nl;
  };
  emit(model.root(), 0);
  o << "MOTION" << nl << "Frames: " << motion.num_frames() << nl << "Frame Time: " << 1.0 / motion.fps << nl;
  int axis[3];
  for (int k = 0; k < 3; ++k) axis[k] = std::tolower(order[k]) - 'x';
  for (const Pose& pose : motion.poses) {
    bool first = true;
    auto put = [&](double v) {
      o << (first ? "" : " ") << v;
      first = false;
    };
    for (int p : dfs) {
      const Part& part = model.parts()[p];
      const bool is_root = p == model.root();
      if (is_root || options.position_channels_on_all_joints) {
        const Eigen::Vector3d t = is_root ? Eigen::Vector3d(u * (W.transpose() * pose.root_translation_m))
                                          : Eigen::Vector3d(u * (W.transpose() * part.joint_in_parent));
        const Eigen::Vector3d v = (options.position_channels_add_to_offset && !is_root)
                                      ? Eigen::Vector3d(t - u * (W.transpose() * part.joint_in_parent))
                                      : t;
        put(v.x());
        put(v.y());
        put(v.z());
      }
      const Eigen::Matrix3d R = is_root ? pose.root_rotation : JointRotation(model, p, pose.joint_angles_rad);
      const Eigen::Vector3d e = (W.transpose() * R * W).eulerAngles(axis[0], axis[1], axis[2]);
      for (int k = 0; k < 3; ++k) put(e[k] / kDeg);
    }
    o << nl;
  }
  return o.str();
}

std::vector<std::string> CheckMotionInViews(const BodyModel& model, const Motion& motion, const calib::Rig& rig) {
  std::vector<std::string> warnings;
  KinematicsData fk(model);
  const int nc = static_cast<int>(rig.cameras.size());
  std::vector<std::vector<int>> first(nc, std::vector<int>(model.num_parts(), -1));
  std::vector<std::vector<int>> count(nc, std::vector<int>(model.num_parts(), 0));
  std::vector<Eigen::Vector2d> outline;
  for (int f = 0; f < motion.num_frames(); ++f) {
    ForwardKinematics(model, motion.poses[f], &fk);
    for (int c = 0; c < nc; ++c) {
      const calib::Camera& cam = rig.cameras[c];
      for (int p = 0; p < model.num_parts(); ++p) {
        bool inside = PartOutlineInImage(model, fk, p, cam, &outline);
        if (inside)
          for (const auto& q : outline)
            if (!cam.InImage(q)) {
              inside = false;
              break;
            }
        if (!inside) {
          if (first[c][p] < 0) first[c][p] = f;
          ++count[c][p];
        }
      }
    }
  }
  for (int c = 0; c < nc; ++c) {
    std::string parts;
    int first_frame = -1, frames = 0;
    for (int p = 0; p < model.num_parts(); ++p)
      if (count[c][p] > 0) {
        parts += (parts.empty() ? "" : ", ") + model.parts()[p].name;
        first_frame = first_frame < 0 ? first[c][p] : std::min(first_frame, first[c][p]);
        frames = std::max(frames, count[c][p]);
      }
    if (!parts.empty())
      warnings.push_back("camera " + rig.cameras[c].name() + ": " + parts + " leave(s) the image (first at frame " +
                         std::to_string(first_frame) + ", up to " + std::to_string(frames) + " of " +
                         std::to_string(motion.num_frames()) + " frames)");
  }
  return warnings;
}

}  // namespace conetrack::tracker
