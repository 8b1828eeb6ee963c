#include "tracker/pose_table.h"

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <vector>

namespace conetrack::tracker {

namespace {

std::vector<std::string> SplitLine(const std::string& line, char sep) {
  std::vector<std::string> out;
  std::string cell;
  std::istringstream in(line);
  while (std::getline(in, cell, sep)) {
    while (!cell.empty() && (cell.back() == '\r' || cell.back() == ' ')) cell.pop_back();
    while (!cell.empty() && cell.front() == ' ') cell.erase(cell.begin());
    out.push_back(cell);
  }
  return out;
}

bool ParseDouble(const std::string& s, double* v) {
  if (s.empty()) return false;
  char* end = nullptr;
  *v = std::strtod(s.c_str(), &end);
  return end == s.c_str() + s.size() && std::isfinite(*v);
}

}  // namespace

Pose ReadPoseFromTable(const std::string& path, int frame, const BodyModel& model) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open the pose table");
  std::string line;
  int line_no = 0;
  std::vector<std::string> header;
  char sep = ',';
  while (std::getline(in, line)) {
    ++line_no;
    if (line.empty() || line[0] == '#') continue;
    sep = line.find('\t') != std::string::npos ? '\t' : ',';
    header = SplitLine(line, sep);
    break;
  }
  if (header.empty()) throw std::runtime_error(path + ": no header line (expected \"frame,root.rx,...\")");
  int frame_col = -1;
  for (size_t i = 0; i < header.size(); ++i)
    if (header[i] == "frame") frame_col = static_cast<int>(i);
  if (frame_col < 0) throw std::runtime_error(path + ":" + std::to_string(line_no) + ": no \"frame\" column");
  const std::vector<std::string> names = model.ParamNames();
  std::vector<int> cols(names.size(), -1);
  std::string missing;
  for (size_t p = 0; p < names.size(); ++p) {
    for (size_t i = 0; i < header.size(); ++i)
      if (header[i] == names[p]) cols[p] = static_cast<int>(i);
    if (cols[p] < 0) missing += (missing.empty() ? "" : ", ") + names[p];
  }
  if (!missing.empty())
    throw std::runtime_error(path + ":" + std::to_string(line_no) + ": no column for the model's parameter(s) " +
                             missing + " (is it a pose table of this body model?)");
  int rows = 0;
  while (std::getline(in, line)) {
    ++line_no;
    if (line.empty() || line[0] == '#') continue;
    ++rows;
    const std::vector<std::string> cells = SplitLine(line, sep);
    const std::string where = path + ":" + std::to_string(line_no);
    double f = 0;
    if (frame_col >= static_cast<int>(cells.size()) || !ParseDouble(cells[frame_col], &f))
      throw std::runtime_error(where + ": the frame column is not a number");
    if (frame >= 0 && f != frame) continue;
    Eigen::VectorXd v(names.size());
    for (size_t p = 0; p < names.size(); ++p) {
      if (cols[p] >= static_cast<int>(cells.size()) || !ParseDouble(cells[cols[p]], &v[p]))
        throw std::runtime_error(where + ": " + names[p] + " is not a finite number");
    }
    return Pose::FromVector(v);
  }
  if (frame >= 0)
    throw std::runtime_error(path + ": no row for frame " + std::to_string(frame) + " (" + std::to_string(rows) +
                             " rows)");
  throw std::runtime_error(path + ": no pose rows after the header");
}

std::string SplitPoseSpec(const std::string& spec, int* frame) {
  *frame = -1;
  const size_t colon = spec.rfind(':');
  if (colon == std::string::npos || colon + 1 >= spec.size()) return spec;
  const std::string tail = spec.substr(colon + 1);
  if (tail.size() > 9 || tail.find_first_not_of("0123456789") != std::string::npos) return spec;
  *frame = std::stoi(tail);
  return spec.substr(0, colon);
}

}  // namespace conetrack::tracker
