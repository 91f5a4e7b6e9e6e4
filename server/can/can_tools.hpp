// The integrator tools `craneassist can-dump` and `craneassist can-sim`: their loops over
// a CanSocket (so that tests run them over the socketpair seam), and the commands around
// them that open the interface, turn SIGINT/SIGTERM into a clean stop and, for the
// keyboard, put the terminal into raw mode and back.
// The loops wait in poll(2)/ppoll(2) on the descriptors involved, never in a busy loop;
// `stop_fd` is a descriptor that becomes readable when the loop should end (-1: none).
#pragma once

#include <array>
#include <csignal>
#include <functional>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

#include <termios.h>

#include "server/can/can_socket.hpp"
#include "server/can/frame_map.hpp"
#include "server/can/joystick_player.hpp"

namespace craneassist::can {

// Opens `name` for a tool, or prints why not on stderr ("craneassist <command>: error:
// cannot open CAN interface "can0": socket(PF_CAN) failed: ... (this kernel offers no
// SocketCAN)") and returns nullopt.
std::optional<CanSocket> openInterfaceOrReport(const char* command, const std::string& name,
                                               const std::vector<can_filter>& filters);

// ---------------------------------------------------------------- can-dump

struct DumpOptions {
  bool json = false;  // one JSON object a line instead of text
  long count = 0;     // stop after this many frames (data and error frames); 0: no limit
};

struct DumpResult {
  enum class End { kCount, kStopped, kClosed } end = End::kStopped;
  long frames = 0;  // frames printed (read failures are printed too, but not counted)
};

// Prints one line per frame read from `socket` to `out` (flushed per line) until `count`
// frames, until stop_fd is readable, or until the peer hangs up (only a seam can). `clock`
// gives each line's stamp in seconds. Throws std::runtime_error if poll(2) fails.
DumpResult dumpFrames(const FrameMap& map, CanSocket& socket, std::ostream& out, const DumpOptions& options,
                      int stop_fd, const std::function<double()>& clock);

// ---------------------------------------------------------------- can-sim

struct SendStats {
  long frames_sent = 0;
  long write_failures = 0;
  std::string last_failure;
  bool stopped = false;  // ended by stop_fd
};

// Sends the player's ticks in real time from now: tick k's frames at tickTime(k) (the
// last one neutral). When stop_fd becomes readable it sends neutral frames at once and
// returns. A write failure (e.g. EAGAIN: the tx queue is full) is counted, its text
// written to `log` when it differs from the previous one, and playing goes on.
SendStats playScript(const ScriptPlayer& player, CanSocket& socket, int stop_fd, std::ostream& log);

// Reads keys from input_fd and sends the keyboard's command at rate_hz until 'q', the end
// of the input, or stop_fd; then sends neutral frames with enable released. When `status`
// is given, a status line is rewritten on it ("\r") whenever it changes.
SendStats playKeyboard(const FrameMap& map, KeyboardJoystick& keyboard, CanSocket& socket, int input_fd, int stop_fd,
                       double rate_hz, std::ostream& log, std::ostream* status);

// ---------------------------------------------------------------- signals and terminal

// SIGINT, SIGTERM and SIGHUP become a byte on a pipe that the loops poll (fd()): no work in
// the handler, no race between looking at a flag and going to sleep. The previous
// handlers come back on destruction. One instance at a time.
class SignalStop {
 public:
  SignalStop();
  ~SignalStop();
  SignalStop(const SignalStop&) = delete;
  SignalStop& operator=(const SignalStop&) = delete;

  int fd() const { return read_fd_; }
  // "SIGINT", "SIGTERM", "SIGHUP": the last signal that arrived; nullptr if none did.
  static const char* received();

 private:
  static void handle(int sig);
  static constexpr std::array<int, 3> kSignals{SIGINT, SIGTERM, SIGHUP};
  static inline volatile std::sig_atomic_t signal_ = 0;
  static inline volatile std::sig_atomic_t write_fd_ = -1;
  int read_fd_ = -1;
  int own_write_fd_ = -1;
  std::array<struct sigaction, 3> previous_{};
};

// Raw keys from a terminal: no line buffering, no echo, no suspend on Ctrl-Z (a suspended
// process would leave the terminal raw); Ctrl-C still raises SIGINT (and so reaches
// SignalStop). Restores the saved settings on destruction, which every way out of
// can-sim passes (return, exception, and the signals through SignalStop).
class RawTerminal {
 public:
  explicit RawTerminal(int fd);  // throws std::runtime_error if fd is not a terminal
  ~RawTerminal();
  RawTerminal(const RawTerminal&) = delete;
  RawTerminal& operator=(const RawTerminal&) = delete;

 private:
  int fd_;
  termios saved_{};
};

// ---------------------------------------------------------------- the commands

struct CanDumpCommand {
  std::string config_file;     // the frame map (can.json)
  std::string interface_name;  // empty: the map's
  long count = 0;
  bool json = false;
};

struct CanSimCommand {
  std::string config_file;
  std::string interface_name;  // empty: the map's
  std::string script_file;     // exactly one of script_file and keyboard
  bool keyboard = false;
  double rate_hz = 20.0;
  double hold_s = 0.5;  // keyboard: a function's return to neutral after its last key press
};

// Both return the exit code: 0 after a normal end (count reached, script played, 'q',
// SIGINT or SIGTERM), 1 when the CAN interface cannot be opened (the message on stderr
// names the interface and the system's reason) or the socket closed under can-dump.
// A bad frame map or script throws crane::ConfigError naming the field; bad options throw
// std::invalid_argument (exit 2 in main, like every other command's input errors).
int runCanDumpCommand(const CanDumpCommand& command);
int runCanSimCommand(const CanSimCommand& command);

}  // namespace craneassist::can
