// The fleet telemetry's settings (server.json's `fleet` section, /tmp contract of issue 19):
// which broker, who this crane is, how it authenticates, the rates and the bounds. Parsed
// from JSON where it enters: a bad field throws fleet::ConfigError naming its path
// ("fleet.port: must be a whole number in 1..65535"); inside, the values are trusted.
#pragma once

#include <cstddef>
#include <stdexcept>
#include <string>

#include <nlohmann/json_fwd.hpp>

namespace craneassist::fleet {

class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct TlsSettings {
  bool enabled = false;
  std::string ca_file;    // PEM: the broker's certificate is checked against it (and its host name)
  std::string cert_file;  // PEM: this crane's client certificate (with key_file), may be empty
  std::string key_file;
};

struct FleetConfig {
  bool enabled = false;
  std::string crane_id = "crane-01";  // [A-Za-z0-9_-]{1,64}: the topic segment and the client id's tail
  std::string host = "127.0.0.1";
  int port = 1883;
  std::string username;               // empty: the crane_id
  std::string password_file;          // a file holding the password (absolute after parsing); empty: none
  TlsSettings tls;
  double status_hz = 1.0;             // craneassist/<id>/status
  double health_period_s = 5.0;       // craneassist/<id>/health
  int keepalive_s = 5;                // MQTT keepalive: a silent broker is given up after about 1.5 times this
  double reconnect_min_s = 0.25;      // first wait after a lost connection, doubling ...
  double reconnect_max_s = 2.0;       // ... up to this (each wait with jitter)
  std::size_t event_hold = 1000;      // events kept until the broker's PUBACK; beyond: the oldest dropped
  std::string dashboard_url;          // empty: the service's own /dashboard

  std::string clientId() const { return "craneassist-" + crane_id; }
  std::string user() const { return username.empty() ? crane_id : username; }
  // "craneassist/<crane_id>/<leaf>"
  std::string topic(const std::string& leaf) const { return "craneassist/" + crane_id + "/" + leaf; }
};

bool validCraneId(const std::string& id);

// `path` names the object in errors ("server.fleet"); relative file names are resolved
// against `base_dir` (the config file's folder). Every key is optional (the defaults
// above); an unknown key is an error.
FleetConfig parseFleetConfig(const nlohmann::json& j, const std::string& path, const std::string& base_dir);

// The password held in `path`: its first line, without the line end. Throws ConfigError
// naming `field` when the file cannot be read or holds no password.
std::string readPasswordFile(const std::string& path, const std::string& field);

}  // namespace craneassist::fleet
