#include "server/can/can_link.hpp"

#include <cstdio>

namespace craneassist::can {
namespace {

std::string fmtS(double s) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3f s", s);
  return buf;
}

}  // namespace

const char* busStateName(BusState s) {
  switch (s) {
    case BusState::kActive: return "active";
    case BusState::kWarning: return "warning";
    case BusState::kPassive: return "passive";
    case BusState::kBusOff: return "bus-off";
  }
  return "?";
}

CanLink::CanLink(FrameMap map, CanSocket socket, double now_s)
    : map_(std::move(map)), socket_(std::move(socket)), start_s_(now_s), sensor_frame_stamp_(map_.sensors.size()) {
  updateStaleness(now_s);
}

const LinkStatus& CanLink::receive(double now_s) {
  // bounded drain: a flooding bus cannot hold the loop forever
  for (int i = 0; i < 1024; ++i) {
    auto r = socket_.readFrame();
    if (!r) break;
    handle(*r, now_s);
    if (r->kind == Received::Kind::kFailure) break;
  }
  updateStaleness(now_s);
  return status_;
}

const LinkStatus& CanLink::poll(double now_s) {
  receive(now_s);
  const bool fresh = command_ && now_s - command_stamp_ <= map_.joystick_timeout_s;
  if (fresh) transmit(*command_, false);
  else {
    command_.reset();
    transmit(ValveCommand{}, true);
  }
  return status_;
}

void CanLink::handle(const Received& r, double now_s) {
  if (r.kind == Received::Kind::kFailure) {
    status_.last_failure = r.failure;
    status_.last_read_failure = r.failure;
    ++status_.read_failures;
    return;
  }
  ++status_.frames_received;
  if (r.kind == Received::Kind::kError) {
    const BusError& e = r.error;
    status_.last_bus_error = e.describe();
    if (e.bus_off) {
      status_.bus = BusState::kBusOff;
      command_.reset();  // never resend a command once the controller comes back
    } else if (e.restarted) status_.bus = BusState::kActive;
    else if (e.error_passive) status_.bus = BusState::kPassive;
    else if (e.error_warning && status_.bus != BusState::kBusOff) status_.bus = BusState::kWarning;
    return;
  }
  Decoded d = decodeFrame(map_, r.frame);
  if (d.kind == FrameKind::kJoystick) {
    if (!d.joystick.valid) {
      ++status_.frames_invalid;
      status_.last_invalid = "joystick " + std::to_string(d.joystick.joystick) + ": " + d.joystick.why_invalid;
      // an invalid frame withdraws the previous reading: the stick is not trusted
      const int slot = d.joystick.pgn == kPgnBjm1 ? 0 : 1;
      joystick_[d.joystick.joystick][slot].reset();
      joystick_invalid_[d.joystick.joystick][slot] = d.joystick.why_invalid;
      return;
    }
    int slot = d.joystick.pgn == kPgnBjm1 ? 0 : 1;
    joystick_[d.joystick.joystick][slot] = d.joystick;
    joystick_stamp_[d.joystick.joystick][slot] = now_s;
    joystick_invalid_[d.joystick.joystick][slot].clear();
  } else if (d.kind == FrameKind::kSensor) {
    if (!d.sensor.valid) {
      ++status_.frames_invalid;
      status_.last_invalid = "sensor frame " + std::to_string(d.sensor.frame) + ": " + d.sensor.why_invalid;
      return;
    }
    sensor_frame_stamp_[d.sensor.frame] = now_s;
    for (int j = 0; j < kJointSlots; ++j) {
      if (!d.sensor.has_joint[j]) continue;
      joint_[j] = d.sensor.joints[j];
      joint_stamp_[j] = now_s;
    }
  }
}

std::array<std::array<bool, 2>, kJoysticks> CanLink::neededMessages() const {
  std::array<std::array<bool, 2>, kJoysticks> needed{};
  for (const auto& b : map_.functions) needed[b.joystick][messageSlot(b.axis)] = true;
  needed[map_.enable.joystick][0] = true;
  needed[map_.mode.joystick][0] = true;
  return needed;
}

void CanLink::updateStaleness(double now_s) {
  // joystick: every message some binding or button needs must be fresh
  const auto needed = neededMessages();
  status_.joystick_lost = false;
  status_.joystick_reason.clear();
  for (int k = 0; k < kJoysticks && !status_.joystick_lost; ++k) {
    for (int m = 0; m < 2; ++m) {
      if (!needed[k][m]) continue;
      const char* msg = m == 0 ? "BJM1" : "EJM1";
      std::string who = "joystick " + std::to_string(k) + " " + msg;
      if (!joystick_[k][m]) {
        status_.joystick_lost = true;
        const std::string& why = joystick_invalid_[k][m];
        status_.joystick_reason = "joystick_lost: " + who + (why.empty() ? " has no valid frame" : " invalid: " + why);
        break;
      }
      double age = now_s - joystick_stamp_[k][m];
      if (age > map_.joystick_timeout_s) {
        status_.joystick_lost = true;
        status_.joystick_reason = "joystick_lost: " + who + " silent for " + fmtS(age);
        break;
      }
    }
  }
  status_.joint_feedback_stale = false;
  status_.sensor_reason.clear();
  for (std::size_t i = 0; i < map_.sensors.size(); ++i) {
    const auto& st = sensor_frame_stamp_[i];
    double age = now_s - (st ? *st : start_s_);
    if (!st || age > map_.sensor_timeout_s) {
      status_.joint_feedback_stale = true;
      status_.sensor_reason = "joint_feedback_stale: sensor frame " + std::to_string(i) +
                              (st ? " silent for " + fmtS(age) : std::string(" has no valid frame"));
      break;
    }
  }
}

bool CanLink::sendValves(const ValveCommand& command, double now_s) {
  if (status_.bus == BusState::kBusOff) return false;  // a dead bus gets no command
  command_ = command;
  command_stamp_ = now_s;
  return true;
}

void CanLink::neutral() {
  command_.reset();
  transmit(ValveCommand{}, true);
}

void CanLink::transmit(const ValveCommand& command, bool is_neutral) {
  for (const can_frame& f : encodeValves(map_, command)) {
    std::string err = socket_.writeFrame(f);
    if (!err.empty()) {
      status_.last_failure = err;
      status_.last_write_failure = err;
      ++status_.write_failures;
    } else {
      ++status_.valve_frames_sent;
    }
  }
  status_.valves_neutral = is_neutral;
}

OperatorInput CanLink::operatorInput() const {
  OperatorInput in;
  if (status_.joystick_lost) return in;
  for (int f = 0; f < kFunctions; ++f) {
    const AxisBinding& b = map_.functions[f];
    const auto& r = joystick_[b.joystick][messageSlot(b.axis)];
    if (!r) return OperatorInput{};
    in.functions[f] = b.sign * r->axes[static_cast<int>(b.axis)];
  }
  const auto& e = joystick_[map_.enable.joystick][0];
  const auto& m = joystick_[map_.mode.joystick][0];
  if (!e || !m) return OperatorInput{};
  in.enable = e->buttons[map_.enable.button - 1] == TwoBit::kOn;
  in.mode = m->buttons[map_.mode.button - 1] == TwoBit::kOn;
  in.valid = true;
  return in;
}

std::optional<double> CanLink::operatorInputStamp() const {
  if (!operatorInput().valid) return std::nullopt;
  const auto needed = neededMessages();
  std::optional<double> oldest;
  for (int k = 0; k < kJoysticks; ++k) {
    for (int m = 0; m < 2; ++m) {
      if (needed[k][m] && (!oldest || joystick_stamp_[k][m] < *oldest)) oldest = joystick_stamp_[k][m];
    }
  }
  return oldest;
}

std::optional<double> CanLink::joint(int index) const { return joint_[index]; }
std::optional<double> CanLink::jointStamp(int index) const {
  if (!joint_[index]) return std::nullopt;
  return joint_stamp_[index];
}

}  // namespace craneassist::can
