#include "server/can/can_socket.hpp"

#include <cerrno>
#include <cstring>
#include <stdexcept>
#include <system_error>

#include <fcntl.h>
#include <linux/can/error.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <unistd.h>

namespace craneassist::can {

std::string errnoText(const std::string& what, int err) { return what + " failed: " + std::strerror(err); }

namespace {

// std::system_error keeps the errno for the caller (code()); what() reads
// "<call> failed: <strerror>", the same text as errnoText.
[[noreturn]] void throwErrno(const std::string& what, int err) {
  throw std::system_error(err, std::generic_category(), what + " failed");
}

void setNonBlocking(int fd) {
  int flags = ::fcntl(fd, F_GETFL, 0);
  if (flags < 0 || ::fcntl(fd, F_SETFL, flags | O_NONBLOCK) < 0) {
    int err = errno;
    throwErrno("fcntl(O_NONBLOCK)", err);
  }
}

}  // namespace

std::string BusError::describe() const {
  std::string s;
  auto add = [&](bool on, const char* name) {
    if (!on) return;
    if (!s.empty()) s += ", ";
    s += name;
  };
  add(bus_off, "bus-off");
  add(error_passive, "error passive");
  add(error_warning, "error warning");
  add(restarted, "restarted");
  add(tx_timeout, "tx timeout");
  add(no_ack, "no ack");
  add(lost_arbitration, "lost arbitration");
  add(protocol_violation, "protocol violation");
  add(bus_error, "bus error");
  add(controller_overflow, "controller overflow");
  return s.empty() ? "error frame" : s;
}

BusError decodeErrorFrame(const can_frame& f) {
  BusError e;
  const canid_t c = f.can_id & CAN_ERR_MASK;
  e.bus_off = c & CAN_ERR_BUSOFF;
  e.restarted = c & CAN_ERR_RESTARTED;
  e.tx_timeout = c & CAN_ERR_TX_TIMEOUT;
  e.no_ack = c & CAN_ERR_ACK;
  e.lost_arbitration = c & CAN_ERR_LOSTARB;
  e.protocol_violation = c & CAN_ERR_PROT;
  e.bus_error = c & CAN_ERR_BUSERROR;
  if (c & CAN_ERR_CRTL) {
    const std::uint8_t d1 = f.data[1];
    e.error_passive = d1 & (CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE);
    e.error_warning = d1 & (CAN_ERR_CRTL_RX_WARNING | CAN_ERR_CRTL_TX_WARNING);
    e.controller_overflow = d1 & (CAN_ERR_CRTL_RX_OVERFLOW | CAN_ERR_CRTL_TX_OVERFLOW);
  }
  if (c & CAN_ERR_CNT) {
    e.tx_error_count = f.data[6];
    e.rx_error_count = f.data[7];
  }
  return e;
}

CanSocket CanSocket::openInterface(const std::string& name, const std::vector<can_filter>& filters) {
  int fd = ::socket(PF_CAN, SOCK_RAW | SOCK_CLOEXEC, CAN_RAW);
  if (fd < 0) {
    int err = errno;
    throwErrno("socket(PF_CAN)", err);
  }
  CanSocket sock(fd);  // closes on throw
  if (name.size() >= IFNAMSIZ) throw std::runtime_error("interface name \"" + name + "\" too long");
  unsigned index = ::if_nametoindex(name.c_str());
  if (index == 0) {
    int err = errno;
    throwErrno("if_nametoindex(" + name + ")", err);
  }
  if (::setsockopt(fd, SOL_CAN_RAW, CAN_RAW_FILTER, filters.data(),
                   static_cast<socklen_t>(filters.size() * sizeof(can_filter))) < 0) {
    int err = errno;
    throwErrno("setsockopt(CAN_RAW_FILTER)", err);
  }
  can_err_mask_t err_mask = CAN_ERR_TX_TIMEOUT | CAN_ERR_LOSTARB | CAN_ERR_CRTL | CAN_ERR_PROT | CAN_ERR_ACK |
                            CAN_ERR_BUSOFF | CAN_ERR_BUSERROR | CAN_ERR_RESTARTED | CAN_ERR_CNT;
  if (::setsockopt(fd, SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &err_mask, sizeof(err_mask)) < 0) {
    int err = errno;
    throwErrno("setsockopt(CAN_RAW_ERR_FILTER)", err);
  }
  sockaddr_can addr{};
  addr.can_family = AF_CAN;
  addr.can_ifindex = static_cast<int>(index);
  if (::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) < 0) {
    int err = errno;
    throwErrno("bind(" + name + ")", err);
  }
  setNonBlocking(fd);
  return sock;
}

CanSocket CanSocket::fromFd(int fd) {
  if (fd < 0) throw std::runtime_error("CanSocket::fromFd: invalid descriptor");
  CanSocket sock(fd);
  setNonBlocking(fd);
  return sock;
}

CanSocket::CanSocket(CanSocket&& other) noexcept : fd_(other.fd_) { other.fd_ = -1; }
CanSocket& CanSocket::operator=(CanSocket&& other) noexcept {
  if (this != &other) {
    if (fd_ >= 0) ::close(fd_);
    fd_ = other.fd_;
    other.fd_ = -1;
  }
  return *this;
}
CanSocket::~CanSocket() {
  if (fd_ >= 0) ::close(fd_);
}

std::optional<Received> CanSocket::readFrame() {
  can_frame frame{};
  ssize_t n = ::read(fd_, &frame, sizeof(frame));
  if (n < 0) {
    int err = errno;
    if (err == EAGAIN || err == EWOULDBLOCK || err == EINTR) return std::nullopt;
    Received r;
    r.kind = Received::Kind::kFailure;
    r.failure = errnoText("read(CAN)", err);
    return r;
  }
  Received r;
  if (n != static_cast<ssize_t>(sizeof(frame))) {
    r.kind = Received::Kind::kFailure;
    r.failure = "short CAN read: " + std::to_string(n) + " bytes (expected " + std::to_string(sizeof(frame)) + ")";
    return r;
  }
  if (frame.can_dlc > CAN_MAX_DLEN) {
    r.kind = Received::Kind::kFailure;
    r.failure = "CAN frame with dlc " + std::to_string(frame.can_dlc) + " > 8";
    return r;
  }
  r.frame = frame;
  if (frame.can_id & CAN_ERR_FLAG) {
    r.kind = Received::Kind::kError;
    r.error = decodeErrorFrame(frame);
  }
  return r;
}

std::string CanSocket::writeFrame(const can_frame& frame) {
  ssize_t n = ::write(fd_, &frame, sizeof(frame));
  if (n < 0) {
    int err = errno;
    return errnoText("write(CAN)", err);
  }
  if (n != static_cast<ssize_t>(sizeof(frame))) return "short CAN write: " + std::to_string(n) + " bytes";
  return {};
}

}  // namespace craneassist::can
