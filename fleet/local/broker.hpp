// A real mosquitto for the tests and `bench fleet`: its configuration in a folder of its own, on a
// free port of 127.0.0.1, started with fork/exec and ended by the destructor (SIGTERM, then
// SIGKILL after 5 s; the child also dies with the test process: PR_SET_PDEATHSIG).
#pragma once

#include <string>
#include <sys/types.h>

namespace craneassist::fleet::local {

constexpr const char* kMosquitto = "/usr/sbin/mosquitto";
bool mosquittoInstalled();

int freePort();
// Runs a shell command; its exit code (-1: it could not run).
int shell(const std::string& command);

// A fresh folder under /tmp, removed with everything in it by the destructor.
class TempDir {
 public:
  TempDir();
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::string& path() const { return path_; }
  std::string file(const std::string& name) const { return path_ + "/" + name; }

 private:
  std::string path_;
};

class Broker {
 public:
  // `listener`: the configuration's listener lines (empty: "listener <port> 127.0.0.1" and
  // allow_anonymous true); "{port}" in it becomes the port. Persistence into `dir`.
  Broker(const std::string& dir, int port = 0, std::string listener = "");
  ~Broker();
  Broker(const Broker&) = delete;
  Broker& operator=(const Broker&) = delete;

  // Starts it and waits (at most 5 s) until the port accepts. False on failure (the log is
  // in <dir>/mosquitto.log).
  bool start();
  // SIGTERM (mosquitto saves its persistent sessions on the way out) and waits for it.
  void stop();
  bool running() const { return pid_ > 0; }
  int port() const { return port_; }
  pid_t pid() const { return pid_; }
  std::string log() const;

 private:
  std::string dir_;
  int port_;
  pid_t pid_ = -1;
};

}  // namespace craneassist::fleet::local
