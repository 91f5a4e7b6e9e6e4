#include "fleet/fleet_config.hpp"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>

#include <nlohmann/json.hpp>

namespace craneassist::fleet {

namespace fs = std::filesystem;

namespace {

[[noreturn]] void fail(const std::string& path, const std::string& problem) { throw ConfigError(path + ": " + problem); }

std::string fmt(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%g", v);
  return b;
}

// One JSON object read key by key; finish() refuses the keys nobody read.
class Fields {
 public:
  Fields(const nlohmann::json& j, std::string path) : j_(j), path_(std::move(path)) {
    if (!j_.is_object()) fail(path_, "must be an object");
  }
  std::string pathOf(const std::string& key) const { return path_ + "." + key; }
  const nlohmann::json* find(const std::string& key) {
    read_.insert(key);
    const auto it = j_.find(key);
    return it == j_.end() ? nullptr : &*it;
  }
  bool boolean(const std::string& key, bool fallback) {
    const nlohmann::json* v = find(key);
    if (!v) return fallback;
    if (!v->is_boolean()) fail(pathOf(key), "must be true or false");
    return v->get<bool>();
  }
  std::string string(const std::string& key, const std::string& fallback) {
    const nlohmann::json* v = find(key);
    if (!v) return fallback;
    if (!v->is_string()) fail(pathOf(key), "must be a string");
    return v->get<std::string>();
  }
  double number(const std::string& key, double fallback, double min, double max) {
    const nlohmann::json* v = find(key);
    if (!v) return fallback;
    if (!v->is_number()) fail(pathOf(key), "must be a number");
    const double x = v->get<double>();
    if (!std::isfinite(x) || x < min || x > max) {
      fail(pathOf(key), "must be in " + fmt(min) + ".." + fmt(max) + " (got " + fmt(x) + ")");
    }
    return x;
  }
  long long whole(const std::string& key, long long fallback, long long min, long long max) {
    const nlohmann::json* v = find(key);
    if (!v) return fallback;
    const double x = v->is_number() ? v->get<double>() : NAN;
    if (!(x == std::floor(x)) || x < static_cast<double>(min) || x > static_cast<double>(max)) {
      fail(pathOf(key), "must be a whole number in " + std::to_string(min) + ".." + std::to_string(max));
    }
    return static_cast<long long>(x);
  }
  void finish() const {
    for (const auto& [key, value] : j_.items()) {
      if (!read_.count(key)) fail(pathOf(key), "unknown field");
    }
  }

 private:
  const nlohmann::json& j_;
  std::string path_;
  std::set<std::string> read_;
};

std::string resolvedFile(Fields& f, const std::string& key, const std::string& base_dir) {
  const std::string name = f.string(key, "");
  if (name.empty()) return name;
  const fs::path p(name);
  const std::string path = p.is_absolute() ? p.string() : (fs::path(base_dir) / p).lexically_normal().string();
  if (!fs::is_regular_file(path)) fail(f.pathOf(key), "no such file '" + path + "'");
  return path;
}

}  // namespace

bool validCraneId(const std::string& id) {
  if (id.empty() || id.size() > 64) return false;
  for (const char c : id) {
    const bool ok = (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_' || c == '-';
    if (!ok) return false;
  }
  return true;
}

FleetConfig parseFleetConfig(const nlohmann::json& j, const std::string& path, const std::string& base_dir) {
  Fields f(j, path);
  FleetConfig c;
  c.enabled = f.boolean("enabled", c.enabled);
  c.crane_id = f.string("crane_id", c.crane_id);
  if (!validCraneId(c.crane_id)) fail(f.pathOf("crane_id"), "must be 1 to 64 of A-Z a-z 0-9 _ - (got '" + c.crane_id + "')");
  c.host = f.string("host", c.host);
  if (c.host.empty()) fail(f.pathOf("host"), "must name the broker's host");
  c.port = static_cast<int>(f.whole("port", c.port, 1, 65535));
  c.username = f.string("username", c.username);
  c.password_file = resolvedFile(f, "password_file", base_dir);
  if (const nlohmann::json* t = f.find("tls")) {
    Fields tf(*t, f.pathOf("tls"));
    c.tls.enabled = tf.boolean("enabled", false);
    c.tls.ca_file = resolvedFile(tf, "ca_file", base_dir);
    c.tls.cert_file = resolvedFile(tf, "cert_file", base_dir);
    c.tls.key_file = resolvedFile(tf, "key_file", base_dir);
    tf.finish();
    if (c.tls.enabled && c.tls.ca_file.empty()) {
      fail(tf.pathOf("ca_file"), "must name the CA that signed the broker's certificate when tls.enabled is true");
    }
    if (c.tls.cert_file.empty() != c.tls.key_file.empty()) {
      fail(tf.pathOf(c.tls.cert_file.empty() ? "cert_file" : "key_file"), "cert_file and key_file go together");
    }
  }
  c.status_hz = f.number("status_hz", c.status_hz, 0.01, 10);
  c.health_period_s = f.number("health_period_s", c.health_period_s, 0.1, 3600);
  // libmosquitto refuses a keepalive below 5 s.
  c.keepalive_s = static_cast<int>(f.whole("keepalive_s", c.keepalive_s, 5, 65535));
  c.reconnect_min_s = f.number("reconnect_min_s", c.reconnect_min_s, 0.01, 60);
  c.reconnect_max_s = f.number("reconnect_max_s", c.reconnect_max_s, 0.01, 3600);
  if (c.reconnect_max_s < c.reconnect_min_s) {
    fail(f.pathOf("reconnect_max_s"), "must be >= reconnect_min_s (" + fmt(c.reconnect_min_s) + ")");
  }
  c.event_hold = static_cast<std::size_t>(f.whole("event_hold", static_cast<long long>(c.event_hold), 1, 1000000));
  c.dashboard_url = f.string("dashboard_url", c.dashboard_url);
  f.finish();
  if (!c.password_file.empty()) readPasswordFile(c.password_file, f.pathOf("password_file"));
  return c;
}

std::string readPasswordFile(const std::string& path, const std::string& field) {
  std::ifstream in(path);
  if (!in) fail(field, "cannot read '" + path + "'");
  std::string line;
  std::getline(in, line);
  if (!line.empty() && line.back() == '\r') line.pop_back();
  if (line.empty()) fail(field, "'" + path + "' holds no password on its first line");
  return line;
}

}  // namespace craneassist::fleet
