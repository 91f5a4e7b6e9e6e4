#include "server/blackbox_command.hpp"

#include <cmath>
#include <cstdio>
#include <ctime>
#include <limits>
#include <regex>
#include <stdexcept>

#include <nlohmann/json.hpp>

#include "server/blackbox.hpp"
#include "server/server_config.hpp"
#include "server/service.hpp"

namespace craneassist::server {

namespace {

std::string isoTime(double utc) {
  const std::time_t whole = static_cast<std::time_t>(std::floor(utc));
  std::tm tm{};
  gmtime_r(&whole, &tm);
  char buf[64];
  std::snprintf(buf, sizeof buf, "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", tm.tm_year + 1900, tm.tm_mon + 1, tm.tm_mday,
                tm.tm_hour, tm.tm_min, tm.tm_sec, static_cast<int>((utc - std::floor(utc)) * 1000));
  return buf;
}

std::string csvField(const std::string& s) {
  if (s.find_first_of(",\"\n\r") == std::string::npos) return s;
  std::string out = "\"";
  for (const char c : s) {
    if (c == '"') out += '"';
    out += c;
  }
  return out + "\"";
}

}  // namespace

double parseLogTime(const std::string& value, const std::string& option, double now) {
  std::smatch m;
  static const std::regex span(R"(^([0-9]+(?:\.[0-9]+)?)([smhd])$)");
  static const std::regex iso(
      R"(^([0-9]{4})-([0-9]{2})-([0-9]{2})(?:[T ]([0-9]{2}):([0-9]{2})(?::([0-9]{2}(?:\.[0-9]+)?))?)?Z?$)");
  if (std::regex_match(value, m, span)) {
    const double n = std::stod(m[1]);
    const double unit = m[2] == "s" ? 1 : m[2] == "m" ? 60 : m[2] == "h" ? 3600 : 86400;
    return now - n * unit;
  }
  if (std::regex_match(value, m, iso)) {
    std::tm tm{};
    tm.tm_year = std::stoi(m[1]) - 1900;
    tm.tm_mon = std::stoi(m[2]) - 1;
    tm.tm_mday = std::stoi(m[3]);
    tm.tm_hour = m[4].matched ? std::stoi(m[4]) : 0;
    tm.tm_min = m[5].matched ? std::stoi(m[5]) : 0;
    const double sec = m[6].matched ? std::stod(m[6]) : 0;
    if (tm.tm_mon > 11 || tm.tm_mday < 1 || tm.tm_mday > 31 || tm.tm_hour > 23 || tm.tm_min > 59 || sec >= 61) {
      throw std::runtime_error(option + ": '" + value + "' is not a valid time");
    }
    return static_cast<double>(timegm(&tm)) + sec;
  }
  throw std::runtime_error(option + ": '" + value +
                           "' is neither a UTC time (2026-12-18T14:05:00Z) nor a span back from now (90s, 15m, 2h, 3d)");
}

int runLogCommand(const LogCommandOptions& o) {
  if (o.csv && o.json) throw std::runtime_error("--csv and --json exclude each other");
  std::string path = o.path;
  if (path.empty()) {
    ServeOptions serve;
    serve.config_file = o.config_file;
    const ServerConfig c = resolveServeConfig(serve);
    if (!c.blackbox) throw std::runtime_error(c.config_file + ": no blackbox configured, so there is no log to read");
    path = c.blackbox->path;
  }
  const double now = utcNow();
  const double since = o.since.empty() ? 0 : parseLogTime(o.since, "--since", now);
  const double until = o.until.empty() ? std::numeric_limits<double>::max() : parseLogTime(o.until, "--until", now);
  if (until < since) throw std::runtime_error("--until lies before --since");
  const std::vector<BlackBoxRow> rows = readBlackBox(path, since, until, o.kind);
  if (o.json) {
    nlohmann::json out = nlohmann::json::array();
    for (const BlackBoxRow& row : rows) {
      const BlackBoxRecord& r = row.record;
      nlohmann::json j = {{"id", row.id},     {"utc", isoTime(r.utc)},       {"service_time", r.service_time},
                          {"kind", r.kind},   {"session", r.session},        {"role", r.role},
                          {"command_id", r.command_id}, {"code", r.code},    {"text", r.text}};
      // The detail as the JSON it is (a command as received, the start's facts), else as text.
      const nlohmann::json detail = nlohmann::json::parse(r.detail, nullptr, false);
      j["detail"] = r.detail.empty() ? nlohmann::json(nullptr) : detail.is_discarded() ? nlohmann::json(r.detail) : detail;
      out.push_back(std::move(j));
    }
    std::printf("%s\n", out.dump(1).c_str());
  } else if (o.csv) {
    std::printf("id,utc,service_time,kind,session,role,command_id,code,text,detail\n");
    for (const BlackBoxRow& row : rows) {
      const BlackBoxRecord& r = row.record;
      std::printf("%lld,%s,%.3f,%s,%s,%s,%s,%s,%s,%s\n", static_cast<long long>(row.id), isoTime(r.utc).c_str(),
                  r.service_time, csvField(r.kind).c_str(), csvField(r.session).c_str(), csvField(r.role).c_str(),
                  csvField(r.command_id).c_str(), csvField(r.code).c_str(), csvField(r.text).c_str(),
                  csvField(r.detail).c_str());
    }
  } else {
    for (const BlackBoxRow& row : rows) {
      const BlackBoxRecord& r = row.record;
      std::printf("%s  %-10s %-5s %-8s %-10s %-22s %s%s%s\n", isoTime(r.utc).c_str(), r.kind.c_str(), r.session.c_str(),
                  r.role.c_str(), r.command_id.c_str(), r.code.c_str(), r.text.c_str(), r.detail.empty() ? "" : "  ",
                  r.detail.c_str());
    }
  }
  std::fprintf(stderr, "craneassist log: %zu records from %s\n", rows.size(), path.c_str());
  return 0;
}

}  // namespace craneassist::server
