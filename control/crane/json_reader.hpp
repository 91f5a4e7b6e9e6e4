// Validated reading of JSON configuration: every error names the field's path and the
// problem, and keys nobody reads are refused (a typo is an error, not a default).
#pragma once

#include <cmath>
#include <exception>
#include <fstream>
#include <set>
#include <sstream>
#include <string>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "control/crane/parameters.hpp"

namespace craneassist::config {

using crane::ConfigError;
using nlohmann::json;

// Reads and parses a JSON file; errors name the file (and the line for bad JSON).
inline json readJsonFile(const std::string& path, const std::string& what) {
  std::ifstream in(path);
  if (!in) throw ConfigError(path + ": cannot open the " + what + " file");
  try {
    return json::parse(in);
  } catch (const json::parse_error& e) {
    throw ConfigError(path + ": invalid JSON: " + e.what());
  }
}

[[noreturn]] inline void fail(const std::string& path, const std::string& problem) {
  throw ConfigError(path + ": " + problem);
}

// A read cursor over one JSON object that remembers its path, so that every error names
// the field, and that refuses keys nobody reads (a typo is an error, not a default).
class Reader {
 public:
  Reader(const json& j, std::string path) : j_(j), path_(std::move(path)) {
    if (!j_.is_object()) fail(path_, "must be an object");
  }
  ~Reader() noexcept(false) {
    if (std::uncaught_exceptions() > 0) return;
    for (const auto& [key, value] : j_.items()) {
      if (!seen_.count(key)) fail(path_ + "." + key, "unknown field");
    }
  }
  Reader(const Reader&) = delete;
  Reader& operator=(const Reader&) = delete;

  std::string pathOf(const std::string& key) const { return path_ + "." + key; }

  const json& at(const std::string& key) {
    seen_.insert(key);
    auto it = j_.find(key);
    if (it == j_.end()) fail(pathOf(key), "missing");
    return *it;
  }
  bool has(const std::string& key) const { return j_.contains(key); }

  double number(const std::string& key) { return toNumber(at(key), pathOf(key)); }
  double positive(const std::string& key) {
    double v = number(key);
    if (!(v > 0)) fail(pathOf(key), "must be > 0 (got " + fmt(v) + ")");
    return v;
  }
  double nonNegative(const std::string& key) {
    double v = number(key);
    if (v < 0) fail(pathOf(key), "must be >= 0 (got " + fmt(v) + ")");
    return v;
  }
  double numberOr(const std::string& key, double fallback) { return has(key) ? number(key) : fallback; }
  bool boolean(const std::string& key) {
    const json& v = at(key);
    if (!v.is_boolean()) fail(pathOf(key), "must be true or false");
    return v.get<bool>();
  }
  std::string string(const std::string& key) {
    const json& v = at(key);
    if (!v.is_string()) fail(pathOf(key), "must be a string");
    return v.get<std::string>();
  }
  template <int N>
  Eigen::Matrix<double, N, 1> vector(const std::string& key) {
    const json& v = at(key);
    if (!v.is_array() || v.size() != N) fail(pathOf(key), "must be an array of " + std::to_string(N) + " numbers");
    Eigen::Matrix<double, N, 1> out;
    for (int i = 0; i < N; ++i) out[i] = toNumber(v[i], pathOf(key) + "[" + std::to_string(i) + "]");
    return out;
  }

  static double toNumber(const json& v, const std::string& path) {
    if (!v.is_number()) fail(path, "must be a number");
    double d = v.get<double>();
    if (!std::isfinite(d)) fail(path, "must be finite");
    return d;
  }
  static std::string fmt(double v) {
    std::ostringstream s;
    s << v;
    return s.str();
  }

 private:
  const json& j_;
  std::string path_;
  std::set<std::string> seen_;
};

}  // namespace craneassist::config
