// `craneassist log [--config FILE | --path DB] [--since T] [--until T] [--kind K] [--csv|--json]`:
// the black box's records, oldest first (blackbox.hpp). T is a UTC time
// (2026-12-18T14:05:00Z, the date alone, or with fractional seconds) or a span back from
// now (90s, 15m, 2h, 3d).
#pragma once

#include <string>

namespace craneassist::server {

struct LogCommandOptions {
  std::string config_file;  // server.json whose blackbox.path is read (default: the shipped one)
  std::string path;         // the database itself; overrides config_file
  std::string since, until, kind;
  bool csv = false, json = false;
};

int runLogCommand(const LogCommandOptions& options);

// Parses a --since / --until value into s since 1970 UTC; throws std::runtime_error naming
// the option and the value.
double parseLogTime(const std::string& value, const std::string& option, double now);

}  // namespace craneassist::server
