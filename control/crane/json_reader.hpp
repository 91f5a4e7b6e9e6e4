// Validated reading of JSON configuration: every error names the field's path and the
// problem, and keys nobody reads are refused (a typo is an error, not a default).
#pragma once

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <fstream>
#include <set>
#include <sstream>
#include <string>
#include <vector>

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
//
// Readers nest as the objects do: one opened while another is open on this thread is its
// child, and at its end hands the keys nobody read up to it. The outermost one (the root)
// must end with finish(), which throws the ConfigError naming the first unknown field of
// the whole tree; no destructor throws. A root that ends without finish() and without an
// exception in flight is a bug in the loader: it says so on stderr and aborts (every
// loader's tests would).
class Reader {
 public:
  Reader(const json& j, std::string path) : j_(j), path_(std::move(path)), parent_(open_) {
    if (!j_.is_object()) fail(path_, "must be an object");
    open_ = this;
  }
  ~Reader() {
    open_ = parent_;
    if (finished_) return;
    if (parent_) {  // hand up what its own children found, then its own unread keys
      parent_->unknown_.insert(parent_->unknown_.end(), unknown_.begin(), unknown_.end());
      collectUnknown(parent_->unknown_);
      return;
    }
    if (std::uncaught_exceptions() > 0) return;
    std::fprintf(stderr, "config::Reader for %s ended without finish() (a bug in its loader)\n", path_.c_str());
    std::abort();
  }
  Reader(const Reader&) = delete;
  Reader& operator=(const Reader&) = delete;

  // Ends the reading of this object and of every one read inside it: throws ConfigError
  // for the first key nobody read.
  void finish() {
    finished_ = true;
    collectUnknown(unknown_);
    if (!unknown_.empty()) fail(unknown_.front(), "unknown field");
  }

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
  void collectUnknown(std::vector<std::string>& into) const {
    for (const auto& [key, value] : j_.items()) {
      if (!seen_.count(key)) into.push_back(path_ + "." + key);
    }
  }

  const json& j_;
  std::string path_;
  std::set<std::string> seen_;
  Reader* parent_;                     // the reader open when this one opened, if any
  std::vector<std::string> unknown_;   // unread keys handed up by children, in the order they ended
  bool finished_ = false;
  static inline thread_local Reader* open_ = nullptr;  // the innermost open reader on this thread
};

}  // namespace craneassist::config
