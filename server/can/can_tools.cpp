#include "server/can/can_tools.hpp"

#include <algorithm>
#include <array>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <iostream>
#include <optional>
#include <stdexcept>

#include <fcntl.h>
#include <poll.h>
#include <unistd.h>

#include "server/can/codec.hpp"
#include "server/can/frame_format.hpp"

namespace craneassist::can {
namespace {

double monotonicSeconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// Waits until one of `fds` is ready or `timeout_s` has passed (< 0: no timeout). EINTR
// counts as a timeout: the caller looks at its clock and its descriptors again.
int waitFor(pollfd* fds, nfds_t n, double timeout_s) {
  timespec ts{};
  timespec* tsp = nullptr;
  if (timeout_s >= 0) {
    const double whole = std::floor(timeout_s);
    ts.tv_sec = static_cast<time_t>(whole);
    ts.tv_nsec = static_cast<long>((timeout_s - whole) * 1e9);
    tsp = &ts;
  }
  for (nfds_t i = 0; i < n; ++i) fds[i].revents = 0;
  const int r = ::ppoll(fds, n, tsp, nullptr);
  if (r < 0) {
    const int err = errno;
    if (err == EINTR) return 0;
    throw std::runtime_error(errnoText("ppoll", err));
  }
  return r;
}

void sendFrames(CanSocket& socket, const std::vector<can_frame>& frames, SendStats& stats, std::ostream& log) {
  for (const can_frame& f : frames) {
    const std::string err = socket.writeFrame(f);
    if (err.empty()) {
      ++stats.frames_sent;
      continue;
    }
    ++stats.write_failures;
    if (err != stats.last_failure) log << "craneassist can-sim: " << err << std::endl;
    stats.last_failure = err;
  }
}

}  // namespace

std::optional<CanSocket> openInterfaceOrReport(const char* command, const std::string& name,
                                               const std::vector<can_filter>& filters) {
  try {
    return CanSocket::openInterface(name, filters);
  } catch (const std::runtime_error& e) {
    std::string hint;
    if (std::strstr(e.what(), "socket(PF_CAN)")) hint = " (this kernel offers no SocketCAN)";
    else if (std::strstr(e.what(), "if_nametoindex")) hint = " (no such network interface: see `ip link`)";
    std::fprintf(stderr, "craneassist %s: error: cannot open CAN interface \"%s\": %s%s\n", command, name.c_str(),
                 e.what(), hint.c_str());
    return std::nullopt;
  }
}

// ---------------------------------------------------------------- signals and terminal

SignalStop::SignalStop() {
  int p[2];
  if (::pipe2(p, O_CLOEXEC | O_NONBLOCK) != 0) throw std::runtime_error(errnoText("pipe2", errno));
  read_fd_ = p[0];
  own_write_fd_ = p[1];
  signal_ = 0;
  write_fd_ = p[1];
  struct sigaction sa {};
  sa.sa_handler = &SignalStop::handle;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = 0;  // no SA_RESTART: a blocking call returns EINTR
  for (std::size_t i = 0; i < kSignals.size(); ++i) ::sigaction(kSignals[i], &sa, &previous_[i]);
}

SignalStop::~SignalStop() {
  for (std::size_t i = 0; i < kSignals.size(); ++i) ::sigaction(kSignals[i], &previous_[i], nullptr);
  write_fd_ = -1;
  ::close(own_write_fd_);
  ::close(read_fd_);
}

const char* SignalStop::received() {
  switch (signal_) {
    case SIGINT: return "SIGINT";
    case SIGTERM: return "SIGTERM";
    case SIGHUP: return "SIGHUP";
    default: return nullptr;
  }
}

void SignalStop::handle(int sig) {
  signal_ = sig;
  const int saved = errno;
  if (write_fd_ >= 0) {
    const char b = 1;
    [[maybe_unused]] ssize_t n = ::write(write_fd_, &b, 1);
  }
  errno = saved;
}

RawTerminal::RawTerminal(int fd) : fd_(fd) {
  if (::tcgetattr(fd_, &saved_) != 0) throw std::runtime_error(errnoText("tcgetattr", errno));
  termios raw = saved_;
  raw.c_lflag &= ~static_cast<tcflag_t>(ICANON | ECHO | IEXTEN);
  raw.c_iflag &= ~static_cast<tcflag_t>(IXON | ICRNL);
  raw.c_cc[VMIN] = 1;
  raw.c_cc[VTIME] = 0;
  raw.c_cc[VSUSP] = _POSIX_VDISABLE;
  if (::tcsetattr(fd_, TCSANOW, &raw) != 0) throw std::runtime_error(errnoText("tcsetattr", errno));
}

RawTerminal::~RawTerminal() { ::tcsetattr(fd_, TCSANOW, &saved_); }

// ---------------------------------------------------------------- can-dump

DumpResult dumpFrames(const FrameMap& map, CanSocket& socket, std::ostream& out, const DumpOptions& options,
                      int stop_fd, const std::function<double()>& clock) {
  DumpResult result;
  pollfd fds[2] = {{socket.fd(), POLLIN, 0}, {stop_fd, POLLIN, 0}};
  for (;;) {
    waitFor(fds, 2, -1.0);
    if (fds[1].revents) {
      result.end = DumpResult::End::kStopped;
      return result;
    }
    const short ev = fds[0].revents;
    if (ev & (POLLIN | POLLERR)) {
      // what is pending, bounded so that the stop descriptor is seen under a flood
      for (int i = 0; i < 256; ++i) {
        std::optional<Received> r = socket.readFrame();
        if (!r) break;
        const bool failure = r->kind == Received::Kind::kFailure;
        if (failure && (ev & POLLHUP)) {  // the end of the stream, not a frame
          result.end = DumpResult::End::kClosed;
          return result;
        }
        const double t = clock();
        if (options.json) out << formatFrameJson(map, *r, t).dump() << std::endl;
        else out << formatFrameText(map, *r, t) << std::endl;
        if (failure) break;
        if (++result.frames == options.count) {
          result.end = DumpResult::End::kCount;
          return result;
        }
      }
    } else if (ev & (POLLHUP | POLLNVAL)) {
      result.end = DumpResult::End::kClosed;
      return result;
    }
  }
}

int runCanDumpCommand(const CanDumpCommand& command) {
  if (command.count < 0) throw std::invalid_argument("--count must be >= 1");
  const FrameMap map = loadFrameMap(command.config_file);
  const std::string name = command.interface_name.empty() ? map.interface_name : command.interface_name;
  const std::vector<can_filter> filters = receiveFilters(map);
  std::optional<CanSocket> socket = openInterfaceOrReport("can-dump", name, filters);
  if (!socket) return 1;
  SignalStop stop;
  std::fprintf(stderr, "craneassist can-dump: reading %s (%zu receive filters from %s, and error frames); "
               "Ctrl-C to stop\n", name.c_str(), filters.size(), command.config_file.c_str());
  const double start = monotonicSeconds();
  const DumpResult r = dumpFrames(map, *socket, std::cout, {command.json, command.count}, stop.fd(),
                                  [start] { return monotonicSeconds() - start; });
  switch (r.end) {
    case DumpResult::End::kCount:
      std::fprintf(stderr, "craneassist can-dump: %ld frames\n", r.frames);
      return 0;
    case DumpResult::End::kStopped:
      std::fprintf(stderr, "craneassist can-dump: %ld frames; stopped by %s\n", r.frames,
                   SignalStop::received() ? SignalStop::received() : "a signal");
      return 0;
    case DumpResult::End::kClosed: break;
  }
  std::fprintf(stderr, "craneassist can-dump: error: the CAN socket was closed after %ld frames\n", r.frames);
  return 1;
}

// ---------------------------------------------------------------- can-sim

SendStats playScript(const ScriptPlayer& player, CanSocket& socket, int stop_fd, std::ostream& log) {
  SendStats stats;
  pollfd fds[1] = {{stop_fd, POLLIN, 0}};
  const double start = monotonicSeconds();
  for (int k = 0; k < player.ticks(); ++k) {
    const double t = player.tickTime(k);
    for (double wait = start + t - monotonicSeconds(); wait > 0; wait = start + t - monotonicSeconds()) {
      waitFor(fds, 1, wait);
      if (fds[0].revents) {
        sendFrames(socket, encodeJoystickCommand(player.map(), {}), stats, log);
        stats.stopped = true;
        return stats;
      }
    }
    sendFrames(socket, player.framesAt(t), stats, log);
  }
  return stats;
}

SendStats playKeyboard(const FrameMap& map, KeyboardJoystick& keyboard, CanSocket& socket, int input_fd, int stop_fd,
                       double rate_hz, std::ostream& log, std::ostream* status) {
  if (!(rate_hz > 0)) throw std::invalid_argument("rate must be > 0");
  SendStats stats;
  const double period = 1.0 / rate_hz;
  const double start = monotonicSeconds();
  double next = 0.0;  // the next tick, s from start
  std::string shown;
  pollfd fds[2] = {{input_fd, POLLIN, 0}, {stop_fd, POLLIN, 0}};
  for (bool quit = false; !quit;) {
    double now = monotonicSeconds() - start;
    if (now >= next) {
      sendFrames(socket, encodeJoystickCommand(map, keyboard.commandAt(now)), stats, log);
      next += period;
      if (next <= now) next = now + period;  // fell behind (a stopped process): no burst
    }
    if (status) {
      const std::string line = keyboard.describe(now);
      if (line != shown) *status << "\r" << line << "\033[K" << std::flush;
      shown = line;
    }
    waitFor(fds, 2, std::max(0.0, next - now));
    if (fds[1].revents) {
      stats.stopped = true;
      break;
    }
    if (fds[0].revents) {
      char keys[64];
      const ssize_t n = ::read(input_fd, keys, sizeof keys);
      if (n < 0 && errno != EAGAIN && errno != EINTR) {
        log << "craneassist can-sim: " << errnoText("read(keyboard)", errno) << std::endl;
        break;
      }
      if (n == 0) break;  // end of input
      now = monotonicSeconds() - start;
      for (ssize_t i = 0; i < n && !quit; ++i) quit = keyboard.press(keys[i], now) == KeyboardJoystick::Effect::kQuit;
    }
  }
  sendFrames(socket, encodeJoystickCommand(map, {}), stats, log);
  if (status) *status << "\rsent neutral, enable released\033[K\n" << std::flush;
  return stats;
}

int runCanSimCommand(const CanSimCommand& command) {
  if (command.keyboard == !command.script_file.empty())
    throw std::invalid_argument("give exactly one of --script FILE and --keyboard");
  if (!(command.rate_hz > 0) || !std::isfinite(command.rate_hz)) throw std::invalid_argument("--rate-hz must be > 0");
  if (!(command.hold_s > 0)) throw std::invalid_argument("--hold-s must be > 0");
  const FrameMap map = loadFrameMap(command.config_file);
  std::optional<ScriptPlayer> player;
  if (!command.keyboard) player.emplace(map, loadJoystickScript(command.script_file), command.rate_hz);
  const std::string name = command.interface_name.empty() ? map.interface_name : command.interface_name;
  if (1.0 / command.rate_hz > map.joystick_timeout_s)
    std::fprintf(stderr, "craneassist can-sim: warning: a period of %.3f s is longer than the map's joystick timeout "
                 "(%.3f s): a receiver will report joystick_lost between frames\n", 1.0 / command.rate_hz,
                 map.joystick_timeout_s);
  // receive nothing: the simulator only writes
  std::optional<CanSocket> socket = openInterfaceOrReport("can-sim", name, {});
  if (!socket) return 1;
  SignalStop stop;
  SendStats stats;
  const double start = monotonicSeconds();
  if (player) {
    std::fprintf(stderr, "craneassist can-sim: playing %s on %s at %.1f Hz (%.2f s, %d ticks)\n",
                 command.script_file.c_str(), name.c_str(), command.rate_hz, player->end_s(), player->ticks());
    stats = playScript(*player, *socket, stop.fd(), std::cerr);
  } else {
    std::fprintf(stderr, "craneassist can-sim: keyboard on %s at %.1f Hz\n%s", name.c_str(), command.rate_hz,
                 KeyboardJoystick::keyMap());
    KeyboardJoystick keyboard(command.hold_s);
    std::optional<RawTerminal> raw;
    if (::isatty(STDIN_FILENO)) raw.emplace(STDIN_FILENO);
    else std::fprintf(stderr, "craneassist can-sim: stdin is not a terminal: reading keys from it as they come\n");
    stats = playKeyboard(map, keyboard, *socket, STDIN_FILENO, stop.fd(), command.rate_hz, std::cerr,
                         ::isatty(STDERR_FILENO) ? &std::cerr : nullptr);
  }
  std::fprintf(stderr, "craneassist can-sim: sent %ld frames in %.2f s", stats.frames_sent,
               monotonicSeconds() - start);
  if (stats.write_failures) std::fprintf(stderr, ", %ld write failures (last: %s)", stats.write_failures,
                                         stats.last_failure.c_str());
  if (stats.stopped) std::fprintf(stderr, "; stopped by %s", SignalStop::received() ? SignalStop::received() : "a signal");
  std::fprintf(stderr, "\n");
  return 0;
}

}  // namespace craneassist::can
