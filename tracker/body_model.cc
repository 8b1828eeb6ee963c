#include "tracker/body_model.h"

#include <cmath>
#include <fstream>
#include <iomanip>
#include <map>
#include <sstream>

namespace conetrack::tracker {
namespace {

constexpr double kDeg = M_PI / 180.0;

std::string Trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t\r");
  return s.substr(b, e - b + 1);
}

// Reads tokens of one statement and reports errors with file and line.
class LineReader {
 public:
  LineReader(const std::string& source, int line, const std::string& text)
      : source_(source), line_(line), in_(text) {}

  [[noreturn]] void Fail(const std::string& what) const {
    throw ModelError(source_ + ":" + std::to_string(line_) + ": " + what);
  }
  std::string Word(const char* what) {
    std::string w;
    if (!(in_ >> w)) Fail(std::string("expected ") + what);
    return w;
  }
  void Keyword(const char* kw) {
    const std::string w = Word(kw);
    if (w != kw) Fail(std::string("expected '") + kw + "', found '" + w + "'");
  }
  // Consumes the next word when it is `kw`; returns whether it was (nothing read at the end of the line).
  bool OptionalKeyword(const char* kw) {
    const std::streampos at = in_.tellg();
    std::string w;
    if (!(in_ >> w)) {
      in_.clear();
      return false;
    }
    if (w == kw) return true;
    in_.seekg(at);
    return false;
  }
  double Number(const char* what) {
    const std::string w = Word(what);
    char* end = nullptr;
    const double v = std::strtod(w.c_str(), &end);
    if (end == w.c_str() || *end != '\0' || !std::isfinite(v))
      Fail(std::string("expected a number for ") + what + ", found '" + w + "'");
    return v;
  }
  Eigen::Vector3d Vec3(const char* what) {
    return {Number(what), Number(what), Number(what)};
  }
  void End() {
    std::string w;
    if (in_ >> w) Fail("unexpected '" + w + "' at end of line");
  }

 private:
  std::string source_;
  int line_;
  std::istringstream in_;
};

Eigen::Vector3d ParseAxis(LineReader& r, const std::string& word) {
  if (word == "x") return Eigen::Vector3d::UnitX();
  if (word == "y") return Eigen::Vector3d::UnitY();
  if (word == "z") return Eigen::Vector3d::UnitZ();
  std::istringstream in(word);
  Eigen::Vector3d v;
  char c1 = 0, c2 = 0;
  if (!(in >> v.x() >> c1 >> v.y() >> c2 >> v.z()) || c1 != ',' || c2 != ',')
    r.Fail("expected an axis (x, y, z or ax,ay,az), found '" + word + "'");
  if (v.norm() < 1e-9) r.Fail("the axis '" + word + "' is zero");
  return v.normalized();
}

std::string Fmt(double v) {
  std::ostringstream o;
  o << std::setprecision(10) << v;
  return o.str();
}
std::string Fmt(const Eigen::Vector3d& v) { return Fmt(v.x()) + " " + Fmt(v.y()) + " " + Fmt(v.z()); }

}  // namespace

BodyModel BodyModel::Parse(const std::string& text, const std::string& source) {
  BodyModel m;
  std::istringstream in(text);
  std::string raw;
  int line = 0;
  bool header = false;
  std::map<int, int> cone_line;  // part -> line of its cone
  while (std::getline(in, raw)) {
    ++line;
    const auto hash = raw.find('#');
    const std::string s = Trim(hash == std::string::npos ? raw : raw.substr(0, hash));
    if (s.empty()) continue;
    LineReader r(source, line, s);
    const std::string kw = r.Word("a statement");
    if (!header) {
      if (kw != "conetrack-body") r.Fail("the file must start with 'conetrack-body 1'");
      if (r.Number("format version") != 1) r.Fail("unsupported format version (this build reads 1)");
      r.End();
      header = true;
      continue;
    }
    if (kw == "name") {
      m.name_ = r.Word("a model name");
      r.End();
    } else if (kw == "height") {
      m.height_m_ = r.Number("height");
      if (m.height_m_ < 0.3 || m.height_m_ > 3.0) r.Fail("height must be in metres, between 0.3 and 3");
      r.End();
    } else if (kw == "part") {
      Part p;
      p.name = r.Word("a part name");
      if (m.PartIndex(p.name) >= 0) r.Fail("part '" + p.name + "' is defined twice");
      const std::string parent = r.Word("a parent part or '-'");
      if (parent == "-") {
        if (!m.parts_.empty()) r.Fail("only the first part may be the root ('-' parent)");
      } else {
        p.parent = m.PartIndex(parent);
        if (p.parent < 0) r.Fail("unknown parent part '" + parent + "' (parents must come first)");
      }
      if (m.parts_.empty() && p.parent != -1) r.Fail("the first part must be the root, with parent '-'");
      r.Keyword("joint");
      p.joint_in_world_zero = r.Vec3("joint position");
      r.End();
      m.parts_.push_back(p);
    } else if (kw == "dof") {
      const std::string part = r.Word("a part name");
      const int pi = m.PartIndex(part);
      if (pi < 0) r.Fail("unknown part '" + part + "'");
      if (pi == 0) r.Fail("the root part has the 6 free parameters and takes no 'dof' line");
      Dof d;
      d.part = pi;
      d.name = part + "." + r.Word("a DOF name");
      if (m.DofIndex(d.name) >= 0) r.Fail("DOF '" + d.name + "' is defined twice");
      d.axis_in_part = ParseAxis(r, r.Word("an axis"));
      d.lower_rad = r.Number("lower limit (deg)") * kDeg;
      d.upper_rad = r.Number("upper limit (deg)") * kDeg;
      if (!(d.lower_rad <= 0 && d.upper_rad >= 0))
        r.Fail("limits must contain 0 (the zero pose), got [" + Fmt(d.lower_rad / kDeg) + ", " +
               Fmt(d.upper_rad / kDeg) + "]");
      if (d.upper_rad - d.lower_rad > 2 * M_PI + 1e-9) r.Fail("limits span more than 360 degrees");
      if (r.OptionalKeyword("rest")) {
        d.rest_prior_scale = r.Number("the rest prior factor");
        if (!(d.rest_prior_scale >= 0)) r.Fail("the rest prior factor must be >= 0, got " + Fmt(d.rest_prior_scale));
      }
      r.End();
      m.parts_[pi].dofs.push_back(static_cast<int>(m.dofs_.size()));
      m.dofs_.push_back(d);
    } else if (kw == "cone") {
      const std::string part = r.Word("a part name");
      const int pi = m.PartIndex(part);
      if (pi < 0) r.Fail("unknown part '" + part + "'");
      if (cone_line.count(pi)) r.Fail("part '" + part + "' already has a cone (line " + std::to_string(cone_line[pi]) + ")");
      cone_line[pi] = line;
      r.Keyword("from");
      const Eigen::Vector3d from = r.Vec3("cone start");
      r.Keyword("to");
      const Eigen::Vector3d to = r.Vec3("cone end");
      r.Keyword("radii");
      const double a = r.Number("radius a"), b = r.Number("radius b");
      r.Keyword("scale");
      const double scale = r.Number("end/start scale");
      r.Keyword("xaxis");
      const Eigen::Vector3d hint = r.Vec3("x-axis hint");
      r.End();
      const double length = (to - from).norm();
      if (length < 1e-3) r.Fail("the cone is shorter than 1 mm");
      if (a <= 0 || b <= 0) r.Fail("cone radii must be positive");
      if (scale <= 0.05 || scale > 20) r.Fail("cone scale must be in (0.05, 20]");
      const Eigen::Vector3d z = (to - from) / length;
      Eigen::Vector3d x = hint - hint.dot(z) * z;
      if (x.norm() < 1e-6) r.Fail("the x-axis hint is parallel to the cone axis");
      x.normalize();
      Cone c;
      c.a = a;
      c.b = b;
      c.z1 = 0;
      c.z2 = length;
      c.k = (scale - 1.0) / length;
      c.part_from_cone.linear().col(0) = x;
      c.part_from_cone.linear().col(1) = z.cross(x);
      c.part_from_cone.linear().col(2) = z;
      c.part_from_cone.translation() = from;
      m.parts_[pi].cone = c;
    } else {
      r.Fail("unknown statement '" + kw + "' (expected name, height, part, dof or cone)");
    }
  }
  if (!header) throw ModelError(source + ": empty model file (expected 'conetrack-body 1')");
  if (m.parts_.empty()) throw ModelError(source + ": the model has no parts");
  for (size_t i = 0; i < m.parts_.size(); ++i)
    if (!cone_line.count(static_cast<int>(i)))
      throw ModelError(source + ": part '" + m.parts_[i].name + "' has no 'cone' line");
  m.Finalize();
  return m;
}

BodyModel BodyModel::Load(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw ModelError(path + ": cannot open the body model file");
  std::stringstream ss;
  ss << f.rdbuf();
  return Parse(ss.str(), path);
}

BodyModel BodyModel::DefaultAdult() { return Parse(DefaultAdultText(), "<default_adult.body>"); }

void BodyModel::Finalize() {
  for (auto& p : parts_) {
    p.joint_in_parent = p.parent < 0 ? Eigen::Vector3d::Zero()
                                     : Eigen::Vector3d(p.joint_in_world_zero - parts_[p.parent].joint_in_world_zero);
  }
  param_moves_part_.assign(num_params(), std::vector<bool>(parts_.size(), false));
  for (size_t part = 0; part < parts_.size(); ++part) {
    for (int q = 0; q < kRootParams; ++q) param_moves_part_[q][part] = true;
    for (int a = static_cast<int>(part); a >= 0; a = parts_[a].parent)
      for (int d : parts_[a].dofs) param_moves_part_[kRootParams + d][part] = true;
  }
}

BodyModel BodyModel::Scaled(double height_m) const {
  BodyModel m = *this;
  const double s = height_m / height_m_;
  m.height_m_ = height_m;
  for (auto& p : m.parts_) {
    p.joint_in_world_zero *= s;
    p.cone.a *= s;
    p.cone.b *= s;
    p.cone.z1 *= s;
    p.cone.z2 *= s;
    p.cone.k /= s;
    p.cone.part_from_cone.translation() *= s;
  }
  m.Finalize();
  return m;
}

BodyModel BodyModel::WithPartScale(int part, double length_scale, double radius_scale) const {
  return WithPartScale(part, length_scale, radius_scale, radius_scale);
}

BodyModel BodyModel::WithPartScale(int part, double length_scale, double a_scale, double b_scale) const {
  BodyModel m = *this;
  Part& p = m.parts_.at(part);
  // Children's joints move away from this part's joint by length_scale; the
  // whole subtree below shifts with them.
  for (size_t c = part + 1; c < m.parts_.size(); ++c) {
    int a = static_cast<int>(c);
    while (a >= 0 && m.parts_[a].parent != part) a = m.parts_[a].parent;
    if (a < 0) continue;
    const Eigen::Vector3d shift = (length_scale - 1.0) * (parts_[a].joint_in_world_zero - p.joint_in_world_zero);
    m.parts_[c].joint_in_world_zero += shift;
  }
  Cone& c = p.cone;
  c.a *= a_scale;
  c.b *= b_scale;
  c.z1 *= length_scale;
  c.z2 *= length_scale;
  c.k /= length_scale;
  c.part_from_cone.translation() *= length_scale;
  m.Finalize();
  return m;
}

int BodyModel::PartIndex(const std::string& name) const {
  for (size_t i = 0; i < parts_.size(); ++i)
    if (parts_[i].name == name) return static_cast<int>(i);
  return -1;
}

int BodyModel::DofIndex(const std::string& name) const {
  for (size_t i = 0; i < dofs_.size(); ++i)
    if (dofs_[i].name == name) return static_cast<int>(i);
  return -1;
}

bool BodyModel::IsTwist(int d) const {
  const Dof& dof = dofs_.at(d);
  const Eigen::Vector3d cone_axis = parts_[dof.part].cone.part_from_cone.linear().col(2);
  return std::abs(dof.axis_in_part.normalized().dot(cone_axis.normalized())) >= 0.9;
}

bool BodyModel::ParamMovesPart(int param, int part) const { return param_moves_part_[param][part]; }

std::vector<std::string> BodyModel::ParamNames() const {
  std::vector<std::string> names = {"root.rx", "root.ry", "root.rz", "root.x", "root.y", "root.z"};
  for (const auto& d : dofs_) names.push_back(d.name);
  return names;
}

int BodyModel::MirrorPart(int part) const {
  const std::string& n = parts_[part].name;
  if (n.size() > 2 && n[1] == '_' && (n[0] == 'l' || n[0] == 'r')) {
    const int m = PartIndex(std::string(1, n[0] == 'l' ? 'r' : 'l') + n.substr(1));
    if (m >= 0) return m;
  }
  return part;
}

std::string BodyModel::ToText() const {
  std::ostringstream o;
  o << "conetrack-body 1\nname " << name_ << "\nheight " << Fmt(height_m_) << "\n";
  for (const auto& p : parts_) {
    o << "part " << p.name << " " << (p.parent < 0 ? std::string("-") : parts_[p.parent].name) << " joint "
      << Fmt(p.joint_in_world_zero) << "\n";
    for (int di : p.dofs) {
      const Dof& d = dofs_[di];
      const Eigen::Vector3d& ax = d.axis_in_part;
      o << "dof " << p.name << " " << d.name.substr(p.name.size() + 1) << " " << Fmt(ax.x()) << "," << Fmt(ax.y())
        << "," << Fmt(ax.z()) << " " << Fmt(d.lower_rad / kDeg) << " " << Fmt(d.upper_rad / kDeg);
      if (d.rest_prior_scale != 1.0) o << " rest " << Fmt(d.rest_prior_scale);
      o << "\n";
    }
    const Cone& c = p.cone;
    const Eigen::Vector3d from = c.part_from_cone * Eigen::Vector3d(0, 0, c.z1);
    const Eigen::Vector3d to = c.part_from_cone * Eigen::Vector3d(0, 0, c.z2);
    const double s1 = 1 + c.k * c.z1, s2 = 1 + c.k * c.z2;
    o << "cone " << p.name << " from " << Fmt(from) << " to " << Fmt(to) << " radii " << Fmt(c.a * s1) << " "
      << Fmt(c.b * s1) << " scale " << Fmt(s2 / s1) << " xaxis " << Fmt(Eigen::Vector3d(c.part_from_cone.linear().col(0)))
      << "\n";
  }
  return o.str();
}

}  // namespace conetrack::tracker
