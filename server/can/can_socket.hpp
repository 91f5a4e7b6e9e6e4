// A non-blocking CAN socket: a SocketCAN raw socket bound to an interface, or any file
// descriptor with the same one-frame-per-read semantics (the transport seam: a
// socketpair(AF_UNIX, SOCK_SEQPACKET) carrying struct can_frame).
// Constructors throw std::runtime_error with the errno text (a std::system_error carrying
// the errno where a system call failed); readFrame/writeFrame do not
// throw and report failures as values.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <linux/can.h>

namespace craneassist::can {

// "<what> failed: <strerror(err)>", the errno text every failure of this module carries.
std::string errnoText(const std::string& what, int err);

// What an error frame (CAN_ERR_FLAG) says, decoded from <linux/can/error.h>.
struct BusError {
  bool bus_off = false;
  bool error_passive = false;  // rx or tx
  bool error_warning = false;  // rx or tx
  bool restarted = false;
  bool tx_timeout = false;
  bool no_ack = false;
  bool lost_arbitration = false;
  bool protocol_violation = false;
  bool bus_error = false;
  bool controller_overflow = false;
  std::uint8_t tx_error_count = 0;  // data[6] when CAN_ERR_CNT
  std::uint8_t rx_error_count = 0;  // data[7]
  std::string describe() const;
};
BusError decodeErrorFrame(const can_frame& frame);

struct Received {
  enum class Kind { kData, kError, kFailure } kind = Kind::kData;
  can_frame frame{};
  BusError error;       // kError
  std::string failure;  // kFailure: errno text or a short read
};

class CanSocket {
 public:
  // PF_CAN raw socket bound to `name`, receive filters set, error frames enabled, non-blocking.
  static CanSocket openInterface(const std::string& name, const std::vector<can_filter>& filters);
  // Takes ownership of `fd` and makes it non-blocking.
  static CanSocket fromFd(int fd);

  CanSocket(CanSocket&& other) noexcept;
  CanSocket& operator=(CanSocket&& other) noexcept;
  CanSocket(const CanSocket&) = delete;
  CanSocket& operator=(const CanSocket&) = delete;
  ~CanSocket();

  // nullopt when no frame is pending.
  std::optional<Received> readFrame();
  // Empty string on success, else the reason (EAGAIN included: the tx queue is full).
  std::string writeFrame(const can_frame& frame);
  int fd() const { return fd_; }

 private:
  explicit CanSocket(int fd) : fd_(fd) {}
  int fd_ = -1;
};

}  // namespace craneassist::can
