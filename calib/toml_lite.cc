#include "calib/toml_lite.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <sstream>

namespace conetrack::calib::toml {

const Value* Table::Find(const std::string& key) const {
  for (const auto& [k, v] : entries)
    if (k == key) return &v;
  return nullptr;
}

const Table* Document::Find(const std::string& name) const {
  for (const Table& t : tables)
    if (t.name == name) return &t;
  return nullptr;
}

namespace {

class Parser {
 public:
  explicit Parser(const std::string& text) : s_(text) {}

  bool Run(Document* doc, std::string* error) {
    doc->tables.clear();
    doc->tables.push_back(Table{"", 1, {}});
    while (true) {
      SkipBlank(/*newlines=*/true);
      if (AtEnd()) break;
      const char c = s_[pos_];
      if (c == '[') {
        if (Peek(1) == '[') return Fail("arrays of tables ([[...]]) are not supported", error);
        ++pos_;
        SkipBlank(false);
        std::string name;
        if (!ParseKey(&name, error)) return false;
        SkipBlank(false);
        if (Peek(0) == '.') return Fail("dotted table names are not supported", error);
        if (Peek(0) != ']') return Fail("expected ']' after table name", error);
        ++pos_;
        if (doc->Find(name)) return Fail("table [" + name + "] defined twice", error);
        doc->tables.push_back(Table{name, line_, {}});
      } else {
        std::string key;
        if (!ParseKey(&key, error)) return false;
        SkipBlank(false);
        if (Peek(0) == '.') return Fail("dotted keys are not supported (key '" + key + "')", error);
        if (Peek(0) != '=') return Fail("expected '=' after key '" + key + "'", error);
        ++pos_;
        SkipBlank(false);
        Value v;
        if (!ParseValue(&v, error)) return false;
        Table& t = doc->tables.back();
        if (t.Find(key)) return Fail("key '" + key + "' defined twice", error);
        t.entries.emplace_back(key, std::move(v));
      }
      SkipBlank(false);
      if (!AtEnd() && s_[pos_] != '\n') return Fail("unexpected text after value", error);
    }
    return true;
  }

 private:
  bool AtEnd() const { return pos_ >= s_.size(); }
  char Peek(size_t k) const { return pos_ + k < s_.size() ? s_[pos_ + k] : '\0'; }
  bool Fail(const std::string& msg, std::string* error) {
    *error = "line " + std::to_string(line_) + ": " + msg;
    return false;
  }
  void SkipBlank(bool newlines) {
    while (!AtEnd()) {
      const char c = s_[pos_];
      if (c == ' ' || c == '\t' || c == '\r') {
        ++pos_;
      } else if (c == '#') {
        while (!AtEnd() && s_[pos_] != '\n') ++pos_;
      } else if (c == '\n' && newlines) {
        ++pos_;
        ++line_;
      } else {
        break;
      }
    }
  }
  static bool IsBare(char c) {
    return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_' || c == '-';
  }
  bool ParseKey(std::string* key, std::string* error) {
    if (Peek(0) == '"' || Peek(0) == '\'') return ParseString(key, error);
    const size_t start = pos_;
    while (!AtEnd() && IsBare(s_[pos_])) ++pos_;
    if (pos_ == start) return Fail(std::string("expected a key, found '") + Peek(0) + "'", error);
    *key = s_.substr(start, pos_ - start);
    return true;
  }
  bool ParseString(std::string* out, std::string* error) {
    const char quote = s_[pos_];
    if (Peek(1) == quote && Peek(2) == quote) return Fail("multi-line strings are not supported", error);
    ++pos_;
    out->clear();
    while (true) {
      if (AtEnd() || s_[pos_] == '\n') return Fail("unterminated string", error);
      char c = s_[pos_++];
      if (c == quote) return true;
      if (c == '\\' && quote == '"') {
        if (AtEnd()) return Fail("unterminated string", error);
        const char e = s_[pos_++];
        switch (e) {
          case 'n': c = '\n'; break;
          case 't': c = '\t'; break;
          case 'r': c = '\r'; break;
          case '"': c = '"'; break;
          case '\\': c = '\\'; break;
          default: return Fail(std::string("unsupported escape \\") + e, error);
        }
      }
      out->push_back(c);
    }
  }
  bool ParseValue(Value* v, std::string* error) {
    v->line = line_;
    const char c = Peek(0);
    if (c == '"' || c == '\'') {
      v->type = Value::Type::kString;
      return ParseString(&v->str, error);
    }
    if (c == '[') {
      v->type = Value::Type::kArray;
      ++pos_;
      while (true) {
        SkipBlank(true);
        if (Peek(0) == ']') {
          ++pos_;
          return true;
        }
        Value item;
        if (!ParseValue(&item, error)) return false;
        v->array.push_back(std::move(item));
        SkipBlank(true);
        if (Peek(0) == ',') {
          ++pos_;
        } else if (Peek(0) != ']') {
          return Fail("expected ',' or ']' in array", error);
        }
      }
    }
    if (c == '{') return Fail("inline tables are not supported", error);
    if (s_.compare(pos_, 4, "true") == 0 && !IsBare(Peek(4))) {
      v->type = Value::Type::kBool;
      v->boolean = true;
      pos_ += 4;
      return true;
    }
    if (s_.compare(pos_, 5, "false") == 0 && !IsBare(Peek(5))) {
      v->type = Value::Type::kBool;
      v->boolean = false;
      pos_ += 5;
      return true;
    }
    // Number.
    std::string token;
    while (!AtEnd()) {
      const char d = s_[pos_];
      if (IsBare(d) || d == '.' || d == '+') {
        if (d != '_') token.push_back(d);
        ++pos_;
      } else {
        break;
      }
    }
    if (token.empty()) return Fail(std::string("expected a value, found '") + c + "'", error);
    v->type = Value::Type::kNumber;
    std::string t = token;
    bool negative = false;
    if (!t.empty() && (t[0] == '+' || t[0] == '-')) {
      negative = t[0] == '-';
      t = t.substr(1);
    }
    if (t == "inf") {
      v->number = negative ? -INFINITY : INFINITY;
      return true;
    }
    if (t == "nan") {
      v->number = NAN;
      return true;
    }
    char* end = nullptr;
    v->number = std::strtod(token.c_str(), &end);
    if (end == token.c_str() || *end != '\0') return Fail("'" + token + "' is not a number", error);
    return true;
  }

  const std::string& s_;
  size_t pos_ = 0;
  int line_ = 1;
};

}  // namespace

bool Parse(const std::string& text, Document* doc, std::string* error) {
  Parser parser(text);
  return parser.Run(doc, error);
}

std::string FormatNumber(double value) {
  if (std::isnan(value)) return "nan";
  if (std::isinf(value)) return value > 0 ? "inf" : "-inf";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.17g", value);
  std::string s = buf;
  if (s.find_first_of(".eE") == std::string::npos) s += ".0";
  return s;
}

std::string QuoteString(const std::string& s) {
  std::string out = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') {
      out.push_back('\\');
      out.push_back(c);
    } else if (c == '\n') {
      out += "\\n";
    } else if (c == '\t') {
      out += "\\t";
    } else {
      out.push_back(c);
    }
  }
  return out + "\"";
}

}  // namespace conetrack::calib::toml
