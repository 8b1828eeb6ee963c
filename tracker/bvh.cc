#include "tracker/bvh.h"

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>

namespace conetrack::tracker {
namespace {

struct Token {
  std::string text;
  int line;
};

// Splits the text into lines (LF, CRLF or CR) and tokens.
class Lexer {
 public:
  Lexer(const std::string& text, const std::string& source) : source_(source) {
    std::string cur;
    int line = 1;
    auto flush_line = [&]() {
      lines_.push_back(cur);
      cur.clear();
      ++line;
    };
    for (size_t i = 0; i < text.size(); ++i) {
      const char c = text[i];
      if (c == '\n') {
        flush_line();
      } else if (c == '\r') {
        if (i + 1 < text.size() && text[i + 1] == '\n') ++i;
        flush_line();
      } else {
        cur.push_back(c);
      }
    }
    if (!cur.empty()) lines_.push_back(cur);
  }
  const std::vector<std::string>& lines() const { return lines_; }
  [[noreturn]] void Fail(int line, const std::string& msg) const {
    throw BvhError(source_ + ":" + std::to_string(line) + ": " + msg);
  }
  const std::string& source() const { return source_; }

 private:
  std::string source_;
  std::vector<std::string> lines_;
};

std::vector<std::string> Split(const std::string& line) {
  std::vector<std::string> out;
  std::istringstream is(line);
  std::string w;
  while (is >> w) out.push_back(w);
  return out;
}

bool ParseDouble(const std::string& s, double* v) {
  if (s.empty()) return false;
  char* end = nullptr;
  errno = 0;
  *v = std::strtod(s.c_str(), &end);
  return end == s.c_str() + s.size() && errno != ERANGE && std::isfinite(*v);
}

// A token stream over the hierarchy lines.
class Tokens {
 public:
  Tokens(const Lexer& lx, int first_line, int end_line) : lx_(lx) {
    for (int l = first_line; l < end_line; ++l)
      for (auto& w : Split(lx.lines()[l])) toks_.push_back({w, l + 1});
    last_line_ = end_line;
  }
  bool Done() const { return pos_ >= toks_.size(); }
  const Token& Peek() const {
    if (Done()) lx_.Fail(last_line_, "unexpected end of the HIERARCHY section");
    return toks_[pos_];
  }
  Token Next() {
    const Token& t = Peek();
    ++pos_;
    return t;
  }
  void Expect(const std::string& word, const std::string& context) {
    const Token t = Next();
    if (t.text != word) lx_.Fail(t.line, "expected '" + word + "' " + context + ", found '" + t.text + "'");
  }
  double Number(const std::string& what) {
    const Token t = Next();
    double v;
    if (!ParseDouble(t.text, &v)) lx_.Fail(t.line, "expected a number (" + what + "), found '" + t.text + "'");
    return v;
  }
  int Line() const { return Done() ? last_line_ : toks_[pos_].line; }
  const Lexer& lexer() const { return lx_; }

 private:
  const Lexer& lx_;
  std::vector<Token> toks_;
  size_t pos_ = 0;
  int last_line_ = 0;
};

bool ChannelFromName(const std::string& n, BvhChannel* c) {
  static const char* names[] = {"Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation"};
  for (int i = 0; i < 6; ++i)
    if (n == names[i]) {
      *c = static_cast<BvhChannel>(i);
      return true;
    }
  return false;
}

void ParseJointBody(Tokens* t, Bvh* bvh, int joint, int depth) {
  const Lexer& lx = t->lexer();
  if (depth > 256) lx.Fail(t->Line(), "hierarchy nested more than 256 levels deep");
  t->Expect("{", "after the joint name '" + bvh->joints[joint].name + "'");
  t->Expect("OFFSET", "at the start of joint '" + bvh->joints[joint].name + "'");
  Eigen::Vector3d off;
  for (int k = 0; k < 3; ++k) off[k] = t->Number("OFFSET coordinate");
  bvh->joints[joint].offset = off;
  if (t->Peek().text == "CHANNELS") {
    const Token kw = t->Next();
    const Token nt = t->Next();
    double n;
    if (!ParseDouble(nt.text, &n) || n != std::floor(n) || n < 0 || n > 6)
      lx.Fail(nt.line, "CHANNELS count must be an integer from 0 to 6, found '" + nt.text + "'");
    bvh->joints[joint].first_channel = bvh->num_channels;
    bool seen[6] = {};
    for (int i = 0; i < static_cast<int>(n); ++i) {
      const Token ct = t->Next();
      BvhChannel c;
      if (!ChannelFromName(ct.text, &c))
        lx.Fail(ct.line, "unknown channel '" + ct.text + "' (expected Xposition, Yposition, Zposition, Xrotation, "
                         "Yrotation or Zrotation)");
      if (seen[static_cast<int>(c)]) lx.Fail(ct.line, "channel '" + ct.text + "' listed twice");
      seen[static_cast<int>(c)] = true;
      bvh->joints[joint].channels.push_back(c);
    }
    bvh->num_channels += static_cast<int>(n);
  } else {
    bvh->joints[joint].first_channel = bvh->num_channels;
  }
  while (true) {
    const Token tok = t->Next();
    if (tok.text == "}") return;
    if (tok.text == "JOINT") {
      const Token name = t->Next();
      if (name.text == "{" || name.text == "}") lx.Fail(name.line, "JOINT without a name");
      if (bvh->JointIndex(name.text) >= 0) lx.Fail(name.line, "duplicate joint name '" + name.text + "'");
      BvhJoint j;
      j.name = name.text;
      j.parent = joint;
      j.line = tok.line;
      bvh->joints.push_back(j);
      const int idx = static_cast<int>(bvh->joints.size()) - 1;
      bvh->joints[joint].children.push_back(idx);
      ParseJointBody(t, bvh, idx, depth + 1);
    } else if (tok.text == "End") {
      t->Expect("Site", "after 'End'");
      if (bvh->joints[joint].has_end_site) lx.Fail(tok.line, "joint '" + bvh->joints[joint].name + "' has two End Sites");
      t->Expect("{", "after 'End Site'");
      t->Expect("OFFSET", "in the End Site");
      Eigen::Vector3d e;
      for (int k = 0; k < 3; ++k) e[k] = t->Number("End Site OFFSET coordinate");
      t->Expect("}", "closing the End Site");
      bvh->joints[joint].has_end_site = true;
      bvh->joints[joint].end_site = e;
    } else {
      lx.Fail(tok.line, "expected JOINT, End Site or '}' in joint '" + bvh->joints[joint].name + "', found '" +
                            tok.text + "'");
    }
  }
}

}  // namespace

const char* BvhChannelName(BvhChannel c) {
  static const char* names[] = {"Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation"};
  return names[static_cast<int>(c)];
}

int Bvh::JointIndex(const std::string& name) const {
  for (size_t i = 0; i < joints.size(); ++i)
    if (joints[i].name == name) return static_cast<int>(i);
  return -1;
}

void Bvh::ForwardKinematics(int frame, std::vector<Eigen::Isometry3d>* world_from_joint) const {
  world_from_joint->resize(joints.size());
  constexpr double kDeg = M_PI / 180.0;
  for (size_t i = 0; i < joints.size(); ++i) {
    const BvhJoint& j = joints[i];
    Eigen::Vector3d t = j.offset;
    Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
    if (frame >= 0) {
      const auto row = frames.row(frame);
      for (size_t c = 0; c < j.channels.size(); ++c) {
        const double v = row[j.first_channel + static_cast<int>(c)];
        const int k = static_cast<int>(j.channels[c]);
        if (k < 3) {
          t[k] = options.position_channels_add_to_offset ? j.offset[k] + v : v;
        } else {
          R = R * Eigen::AngleAxisd(v * kDeg, Eigen::Vector3d::Unit(k - 3)).toRotationMatrix();
        }
      }
    }
    Eigen::Isometry3d local = Eigen::Isometry3d::Identity();
    local.linear() = R;
    local.translation() = t;
    (*world_from_joint)[i] = j.parent < 0 ? local : (*world_from_joint)[j.parent] * local;
  }
}

Eigen::Vector3d Bvh::EndSiteInWorld(int joint, const std::vector<Eigen::Isometry3d>& world_from_joint) const {
  return world_from_joint[joint] * joints[joint].end_site;
}

Bvh ParseBvh(const std::string& text, const std::string& source, const BvhOptions& options) {
  const Lexer lx(text, source);
  const auto& lines = lx.lines();
  Bvh bvh;
  bvh.source = source;
  bvh.options = options;
  // Find HIERARCHY and MOTION.
  int hierarchy = -1, motion = -1;
  for (int l = 0; l < static_cast<int>(lines.size()); ++l) {
    const auto w = Split(lines[l]);
    if (w.empty()) continue;
    if (hierarchy < 0) {
      if (w[0] != "HIERARCHY") lx.Fail(l + 1, "expected 'HIERARCHY' at the start of a BVH file, found '" + w[0] + "'");
      if (w.size() > 1) lx.Fail(l + 1, "unexpected text after 'HIERARCHY'");
      hierarchy = l;
    } else if (w[0] == "MOTION") {
      motion = l;
      break;
    }
  }
  if (hierarchy < 0) lx.Fail(1, "empty file (expected 'HIERARCHY')");
  if (motion < 0) lx.Fail(static_cast<int>(lines.size()), "no 'MOTION' section");

  Tokens t(lx, hierarchy + 1, motion);
  const Token root = t.Next();
  if (root.text != "ROOT") lx.Fail(root.line, "expected 'ROOT', found '" + root.text + "'");
  const Token name = t.Next();
  if (name.text == "{") lx.Fail(name.line, "ROOT without a name");
  BvhJoint r;
  r.name = name.text;
  r.line = root.line;
  bvh.joints.push_back(r);
  ParseJointBody(&t, &bvh, 0, 0);
  if (!t.Done()) {
    const Token extra = t.Next();
    lx.Fail(extra.line, "unexpected '" + extra.text + "' after the ROOT's closing '}' (one ROOT only)");
  }

  // MOTION: Frames, Frame Time, data lines.
  int l = motion + 1;
  auto next_nonempty = [&](const std::string& what) {
    while (l < static_cast<int>(lines.size()) && Split(lines[l]).empty()) ++l;
    if (l >= static_cast<int>(lines.size())) lx.Fail(static_cast<int>(lines.size()), "missing " + what);
    return Split(lines[l]);
  };
  auto w = next_nonempty("'Frames: N'");
  double nf;
  if (w.size() != 2 || w[0] != "Frames:" || !ParseDouble(w[1], &nf) || nf < 0 || nf != std::floor(nf))
    lx.Fail(l + 1, "expected 'Frames: N' with N a non-negative integer, found '" + lines[l] + "'");
  ++l;
  w = next_nonempty("'Frame Time: t'");
  double ft;
  if (w.size() != 3 || w[0] != "Frame" || w[1] != "Time:" || !ParseDouble(w[2], &ft) || !(ft > 0))
    lx.Fail(l + 1, "expected 'Frame Time: t' with t > 0 seconds, found '" + lines[l] + "'");
  bvh.frame_time_s = ft;
  ++l;
  const int n = static_cast<int>(nf);
  bvh.frames.resize(n, bvh.num_channels);
  int f = 0;
  for (; l < static_cast<int>(lines.size()); ++l) {
    const auto vals = Split(lines[l]);
    if (vals.empty()) continue;
    if (f >= n)
      lx.Fail(l + 1, "more motion lines than the " + std::to_string(n) + " announced by 'Frames:'");
    if (static_cast<int>(vals.size()) != bvh.num_channels)
      lx.Fail(l + 1, "frame " + std::to_string(f) + " has " + std::to_string(vals.size()) + " values, the hierarchy has " +
                         std::to_string(bvh.num_channels) + " channels");
    for (int c = 0; c < bvh.num_channels; ++c) {
      double v;
      if (!ParseDouble(vals[c], &v))
        lx.Fail(l + 1, "frame " + std::to_string(f) + ", value " + std::to_string(c + 1) + ": '" + vals[c] +
                           "' is not a number");
      bvh.frames(f, c) = v;
    }
    ++f;
  }
  if (f != n)
    lx.Fail(static_cast<int>(lines.size()), "'Frames:' announces " + std::to_string(n) + " frames, the file has " +
                                                std::to_string(f));
  return bvh;
}

Bvh LoadBvh(const std::string& path, const BvhOptions& options) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw BvhError(path + ": cannot open the file (" + std::string(std::strerror(errno)) + ")");
  std::stringstream ss;
  ss << in.rdbuf();
  return ParseBvh(ss.str(), path, options);
}

}  // namespace conetrack::tracker
