// Minimal JSON reader for the shared test vectors (test/vectors/frames.json). Test-only code:
// objects, arrays, strings (basic escapes), integers, doubles, true/false/null.
#pragma once

#include <cctype>
#include <cstdint>
#include <fstream>
#include <map>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace mini_json {

struct Value {
  enum class Kind { kNull, kBool, kInt, kDouble, kString, kArray, kObject } kind = Kind::kNull;
  bool b = false;
  std::int64_t i = 0;
  double d = 0.0;
  std::string s;
  std::vector<Value> a;
  std::map<std::string, Value> o;

  const Value& operator[](const std::string& key) const {
    auto it = o.find(key);
    if (kind != Kind::kObject || it == o.end()) throw std::runtime_error("missing key " + key);
    return it->second;
  }
  bool has(const std::string& key) const { return kind == Kind::kObject && o.count(key) != 0; }
  std::int64_t as_int() const {
    if (kind != Kind::kInt) throw std::runtime_error("not an integer");
    return i;
  }
  const std::string& as_str() const {
    if (kind != Kind::kString) throw std::runtime_error("not a string");
    return s;
  }
};

class Parser {
 public:
  explicit Parser(const std::string& text) : t_(text) {}
  Value parse() {
    Value v = value();
    ws();
    if (p_ != t_.size()) fail("trailing data");
    return v;
  }

 private:
  [[noreturn]] void fail(const char* what) const {
    throw std::runtime_error(std::string("json: ") + what + " at " + std::to_string(p_));
  }
  void ws() {
    while (p_ < t_.size() && (t_[p_] == ' ' || t_[p_] == '\n' || t_[p_] == '\r' || t_[p_] == '\t')) ++p_;
  }
  char peek() {
    ws();
    if (p_ >= t_.size()) fail("unexpected end");
    return t_[p_];
  }
  void expect(char c) {
    if (peek() != c) fail("unexpected character");
    ++p_;
  }
  bool lit(const char* w) {
    const std::string s(w);
    if (t_.compare(p_, s.size(), s) == 0) {
      p_ += s.size();
      return true;
    }
    return false;
  }
  std::string str() {
    expect('"');
    std::string out;
    while (p_ < t_.size() && t_[p_] != '"') {
      char c = t_[p_++];
      if (c == '\\') {
        if (p_ >= t_.size()) fail("bad escape");
        const char e = t_[p_++];
        switch (e) {
          case 'n': out += '\n'; break;
          case 't': out += '\t'; break;
          case 'r': out += '\r'; break;
          case 'b': out += '\b'; break;
          case 'f': out += '\f'; break;
          case 'u': fail("\\u escapes not supported");
          default: out += e;
        }
      } else {
        out += c;
      }
    }
    if (p_ >= t_.size()) fail("unterminated string");
    ++p_;
    return out;
  }
  Value value() {
    Value v;
    const char c = peek();
    if (c == '{') {
      ++p_;
      v.kind = Value::Kind::kObject;
      if (peek() == '}') { ++p_; return v; }
      for (;;) {
        std::string k = str();
        expect(':');
        v.o[k] = value();
        if (peek() == ',') { ++p_; continue; }
        expect('}');
        return v;
      }
    }
    if (c == '[') {
      ++p_;
      v.kind = Value::Kind::kArray;
      if (peek() == ']') { ++p_; return v; }
      for (;;) {
        v.a.push_back(value());
        if (peek() == ',') { ++p_; continue; }
        expect(']');
        return v;
      }
    }
    if (c == '"') {
      v.kind = Value::Kind::kString;
      v.s = str();
      return v;
    }
    if (lit("true")) { v.kind = Value::Kind::kBool; v.b = true; return v; }
    if (lit("false")) { v.kind = Value::Kind::kBool; return v; }
    if (lit("null")) return v;
    const std::size_t start = p_;
    bool is_double = false;
    while (p_ < t_.size() && (std::isdigit(static_cast<unsigned char>(t_[p_])) || t_[p_] == '-' ||
                              t_[p_] == '+' || t_[p_] == '.' || t_[p_] == 'e' || t_[p_] == 'E')) {
      if (t_[p_] == '.' || t_[p_] == 'e' || t_[p_] == 'E') is_double = true;
      ++p_;
    }
    if (start == p_) fail("bad value");
    const std::string num = t_.substr(start, p_ - start);
    if (is_double) {
      v.kind = Value::Kind::kDouble;
      v.d = std::stod(num);
    } else {
      v.kind = Value::Kind::kInt;
      v.i = std::stoll(num);
    }
    return v;
  }

  const std::string& t_;
  std::size_t p_ = 0;
};

inline Value parse_file(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw std::runtime_error("cannot open " + path);
  std::stringstream ss;
  ss << f.rdbuf();
  const std::string text = ss.str();
  return Parser(text).parse();
}

}  // namespace mini_json
