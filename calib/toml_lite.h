// toml_lite: a small TOML reader/writer for calibration files (Calib.toml of
// Pose2Sim / anipose). Internal to calib/.
//
// Supported: comments, [table] headers (bare or quoted names), key = value
// with bare or quoted keys, basic and literal strings, integers and floats
// (with exponent, underscores, inf, nan), booleans, and (nested, multi-line)
// arrays with optional trailing commas. Not supported, reported as errors
// naming the line: dotted keys, [[arrays of tables]], inline tables,
// multi-line strings, dates.
// Thread-safety: plain values and pure functions.
#pragma once

#include <string>
#include <utility>
#include <vector>

namespace conetrack::calib::toml {

struct Value {
  enum class Type { kString, kNumber, kBool, kArray };
  Type type = Type::kNumber;
  std::string str;
  double number = 0;
  bool boolean = false;
  std::vector<Value> array;
  int line = 0;  // 1-based line where the value starts
};

struct Table {
  std::string name;  // "" for keys before the first header
  int line = 0;
  std::vector<std::pair<std::string, Value>> entries;  // in file order
  const Value* Find(const std::string& key) const;
};

struct Document {
  std::vector<Table> tables;  // in file order; tables[0] is the root table
  const Table* Find(const std::string& name) const;
};

// Parses `text`. On error returns false and sets *error to "LINE: message".
bool Parse(const std::string& text, Document* doc, std::string* error);

// Formats a double so that it parses back to the same value ("%.17g", with
// a ".0" added to integral values so that TOML sees a float).
std::string FormatNumber(double value);
std::string QuoteString(const std::string& s);

}  // namespace conetrack::calib::toml
