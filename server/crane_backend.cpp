#include "server/crane_backend.hpp"

#include <algorithm>
#include <array>
#include <cstring>
#include <limits>
#include <optional>
#include <stdexcept>
#include <system_error>
#include <thread>

#include <boost/asio/io_context.hpp>
#include <boost/asio/posix/stream_descriptor.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/steady_timer.hpp>

#include "control/crane/actuator.hpp"
#include "perception/point_cloud_io.hpp"
#include "server/can/can_link.hpp"
#include "server/can/can_socket.hpp"
#include "server/can/codec.hpp"
#include "server/can/frame_map.hpp"
#include "server/log.hpp"

namespace craneassist::server {

namespace fs = std::filesystem;
namespace asio = boost::asio;

namespace {

// Which joint slots the map's sensor frames fill.
std::array<bool, can::kJointSlots> fittedSlots(const can::FrameMap& map) {
  std::array<bool, can::kJointSlots> fitted{};
  for (const can::SensorFrame& f : map.sensors) {
    for (const can::SensorField& field : f.fields) fitted[field.joint] = true;
  }
  return fitted;
}

void checkMap(const can::FrameMap& map) {
  const auto fitted = fittedSlots(map);
  for (int j = 0; j < crane::kActuated; ++j) {
    if (!fitted[j]) {
      throw crane::ConfigError(std::string("can.sensors: no field for joint ") + std::to_string(j) + " (" +
                               crane::kJointNames[j] + "): the crane backend needs every actuated joint");
    }
  }
}

can::CanSocket openCan(const can::FrameMap& map) {
  checkMap(map);
  const std::string what =
      "crane backend: cannot open CAN interface '" + map.interface_name + "' (the CAN frame map's \"interface\"): ";
  try {
    return can::CanSocket::openInterface(map.interface_name, can::receiveFilters(map));
  } catch (const std::system_error& e) {
    const int err = e.code().value();
    const char* name = ::strerrorname_np(err);
    throw std::runtime_error(what + e.what() + " (errno " + std::to_string(err) + (name ? std::string(" ") + name : "") + ")");
  } catch (const std::runtime_error& e) {
    throw std::runtime_error(what + e.what());
  }
}

}  // namespace

// ---- the CAN side ------------------------------------------------------------------------
//
// Two halves. The loop's half (link, filter state, the Asio objects) is touched only by the
// thread that runs the io_context once attached, or by stop() while detached. The shared
// half (below `mutex`) is what crosses threads: plain values copied in and out.
struct CraneBackend::Can {
  enum class Request { kNone, kCommand, kNeutral };

  // Per joint slot: the last value seen with its stamp, and the filtered rate.
  struct Slot {
    double stamp = -1;
    double value = 0;
    double rate = 0;
    bool has_rate = false;  // two samples without a gap since the last gap
  };

  Can(const can::FrameMap& map, can::CanSocket socket, double filter_s)
      : link(map, std::move(socket), serviceTime()),
        interface_name(map.interface_name),
        valve_period_s(map.valve_period_s),
        gap_s(map.sensor_timeout_s),
        filter_s(filter_s),
        fitted(fittedSlots(map)) {
    sway_measured = fitted[crane::kJoints - 2] && fitted[crane::kJoints - 1];
    feedback.sway_measured = sway_measured;
    joystick.why = link.status().joystick_reason;
    publish();
  }

  // ---- the loop's half ----

  // One turn: drain the socket, pass on what the control thread asked for, publish the
  // readings. `tick`: the valve timer's turn, which also sends the periodic valve frames
  // and neutral after the command timeout. Reads never send, and a new command waits for
  // the next tick (CanLink::sendValves), so the frames keep the period; neutral goes at once.
  void service(bool tick) {
    const double now = serviceTime();
    Request r;
    can::ValveCommand command;
    {
      std::lock_guard lock(mutex);
      r = request;
      request = Request::kNone;
      command = pending;
      wake_posted = false;
    }
    link.receive(now);  // a bus-off that is pending is seen before any command goes out
    if (r == Request::kCommand) {
      if (link.sendValves(command, now)) holds_command = true;
    } else if (r == Request::kNeutral && (holds_command || !link.status().valves_neutral)) {
      link.neutral();
      holds_command = false;
    }
    if (tick) link.poll(now);
    publish();
  }

  void armRead() {
    if (read_armed || !descriptor) return;
    read_armed = true;
    descriptor->async_wait(asio::posix::stream_descriptor::wait_read, [this](const boost::system::error_code& ec) {
      read_armed = false;
      if (ec == asio::error::operation_aborted) return;
      if (ec) {
        noteFailure("wait on the CAN socket: " + ec.message());
        return;  // the next tick waits again
      }
      wait_failure.clear();
      const long failures = link.status().read_failures;
      service(false);
      // A failing socket (interface down, a closed peer) is readable all the time: retry it
      // at the tick instead of spinning the network thread.
      if (link.status().read_failures == failures) armRead();
    });
  }

  void armTimer() {
    timer->expires_at(next_tick);
    timer->async_wait([this](const boost::system::error_code& ec) {
      if (ec) return;  // cancelled: detached
      service(true);
      armRead();
      const auto period = std::chrono::duration_cast<SteadyClock::duration>(std::chrono::duration<double>(valve_period_s));
      next_tick += period;
      const auto now = SteadyClock::now();
      if (next_tick < now) next_tick = now + period;  // late (a long handler): skip, no burst
      armTimer();
    });
  }

  void dropIo() {
    if (descriptor) descriptor->release();  // the CanSocket owns the fd: never closed here
    descriptor.reset();
    timer.reset();
    read_armed = false;
  }

  void noteFailure(const std::string& text) {
    if (text == wait_failure) return;
    wait_failure = text;
    log::write(log::kWarning, "can", "%s: %s", interface_name.c_str(), text.c_str());
  }

  // The link's readings into the shared half; logs what changed.
  void publish() {
    const can::LinkStatus& st = link.status();

    // Joints: a complete reading has every fitted slot with a value and a rate while no
    // sensor frame is stale; its stamp is that of its oldest part.
    bool complete = !st.joint_feedback_stale;
    double oldest = std::numeric_limits<double>::infinity();
    for (int j = 0; j < can::kJointSlots; ++j) {
      if (!fitted[j]) continue;
      const std::optional<double> t = link.jointStamp(j);
      if (!t) {
        complete = false;
        continue;
      }
      Slot& s = slots[j];
      if (*t != s.stamp) {
        const double value = *link.joint(j);
        const double dt = *t - s.stamp;
        if (s.stamp >= 0 && dt > 0 && dt <= gap_s) {
          const double raw = (value - s.value) / dt;
          // first-order low-pass (backward Euler of 1 / (filter_s s + 1)); dt-aware, so
          // jittered arrivals weigh by their spacing
          s.rate = s.has_rate && filter_s > 0 ? s.rate + dt / (filter_s + dt) * (raw - s.rate) : raw;
          s.has_rate = true;
        } else {
          s.rate = 0;  // first sample, or after a gap: no difference across it
          s.has_rate = false;
        }
        s.value = value;
        s.stamp = *t;
      }
      if (!s.has_rate) complete = false;
      oldest = std::min(oldest, s.stamp);
    }

    // Joystick.
    const can::OperatorInput in = link.operatorInput();
    const std::optional<double> in_stamp = link.operatorInputStamp();

    // Socket health: a direction is failing from its first failure until it works again.
    if (st.read_failures != seen_read_failures) read_failing = true;
    else if (st.frames_received != seen_frames) read_failing = false;
    if (st.write_failures != seen_write_failures) write_failing = true;
    else if (st.valve_frames_sent != seen_sent) write_failing = false;
    seen_read_failures = st.read_failures;
    seen_write_failures = st.write_failures;
    seen_frames = st.frames_received;
    seen_sent = st.valve_frames_sent;
    logChanges(st);

    std::string text = "CAN " + interface_name + ": ";
    std::string problems;
    auto add = [&problems](const std::string& p) { problems += (problems.empty() ? "" : "; ") + p; };
    if (st.bus != can::BusState::kActive) {
      const std::string state = st.bus == can::BusState::kBusOff    ? "bus-off"
                                : st.bus == can::BusState::kPassive ? "error passive"
                                                                    : "error warning";
      // the last error frame, where it says more than the state
      add(state + (st.last_bus_error.empty() || st.last_bus_error == state ? "" : " (" + st.last_bus_error + ")"));
    }
    if (read_failing) add("socket: " + st.last_read_failure);
    if (write_failing) add("socket: " + st.last_write_failure);
    if (!wait_failure.empty()) add(wait_failure);
    if (st.joint_feedback_stale) add(st.sensor_reason);
    if (st.joystick_lost) add(st.joystick_reason);
    text += problems.empty() ? "ok" : problems;
    if (!sway_measured) text += " (sway not measured)";

    if (complete && history && oldest > feedback.stamp) {
      crane::JointVectorD q = crane::JointVectorD::Zero();
      for (int j = 0; j < can::kJointSlots; ++j) q[j] = fitted[j] ? slots[j].value : 0.0;
      history->add(oldest, q);
    }
    std::lock_guard lock(mutex);
    if (complete) {
      feedback.stamp = oldest;
      for (int j = 0; j < can::kJointSlots; ++j) {
        feedback.q[j] = fitted[j] ? slots[j].value : 0.0;
        feedback.qd[j] = fitted[j] ? slots[j].rate : 0.0;
      }
    }
    if (in.valid && in_stamp) {
      joystick.stamp = *in_stamp;
      for (int f = 0; f < can::kFunctions; ++f) joystick.axes[f] = in.functions[f];
      joystick.enable = in.enable;
      joystick.mode_button = in.mode;
      joystick.valid = true;
      joystick.why.clear();
    } else {
      // the stamp stays that of the last valid reading
      joystick.axes.setZero();
      joystick.enable = false;
      joystick.mode_button = false;
      joystick.valid = false;
      joystick.why = st.joystick_reason;
    }
    health = std::move(text);
  }

  void logChanges(const can::LinkStatus& st) {
    const char* name = interface_name.c_str();
    if (st.bus != logged_bus) {
      if (st.bus == can::BusState::kActive) {
        log::write(log::kInfo, "can", "%s: bus active again (%s)", name, st.last_bus_error.c_str());
      } else {
        log::write(st.bus == can::BusState::kBusOff ? log::kError : log::kWarning, "can", "%s: bus %s (%s)%s", name,
                   can::busStateName(st.bus), st.last_bus_error.c_str(),
                   st.bus == can::BusState::kBusOff ? ": valve commands dropped, only neutral until restarted" : "");
      }
      logged_bus = st.bus;
    }
    // per direction: the first failure, a different one, and the recovery
    auto failure = [name](bool failing, const std::string& text, std::string& logged, const char* direction) {
      if (failing && text != logged) {
        log::write(log::kError, "can", "%s: %s", name, text.c_str());
        logged = text;
      } else if (!failing && !logged.empty()) {
        log::write(log::kInfo, "can", "%s: %s work again", name, direction);
        logged.clear();
      }
    };
    failure(read_failing, st.last_read_failure, logged_read_failure, "reads");
    failure(write_failing, st.last_write_failure, logged_write_failure, "writes");
    if (st.joint_feedback_stale != logged_stale) {
      if (st.joint_feedback_stale) log::write(log::kWarning, "can", "%s: %s", name, st.sensor_reason.c_str());
      else log::write(log::kInfo, "can", "%s: every sensor frame is arriving", name);
      logged_stale = st.joint_feedback_stale;
    }
    if (st.joystick_lost != logged_lost) {
      if (st.joystick_lost) log::write(log::kWarning, "can", "%s: %s", name, st.joystick_reason.c_str());
      else log::write(log::kInfo, "can", "%s: joysticks valid", name);
      logged_lost = st.joystick_lost;
    }
  }

  can::CanLink link;
  const std::string interface_name;
  const double valve_period_s;
  const double gap_s;     // a longer silence is a gap: no difference across it
  const double filter_s;
  const std::array<bool, can::kJointSlots> fitted;
  bool sway_measured = false;
  std::array<Slot, can::kJointSlots> slots{};
  bool holds_command = false;  // a command went to the link since the last neutral
  std::optional<asio::posix::stream_descriptor> descriptor;
  std::optional<asio::steady_timer> timer;
  SteadyClock::time_point next_tick;
  bool read_armed = false;
  // what was last logged, and the socket's failure tracking
  can::BusState logged_bus = can::BusState::kActive;
  std::string logged_read_failure, logged_write_failure, wait_failure;
  bool logged_stale = true, logged_lost = true;  // the state before any frame
  long seen_read_failures = 0, seen_write_failures = 0, seen_frames = 0, seen_sent = 0;
  bool read_failing = false, write_failing = false;

  // ---- the shared half ----
  std::mutex mutex;
  lidar::JointHistory* history = nullptr;  // the backend's: each new complete reading
  asio::io_context* io = nullptr;  // set while attached
  bool wake_posted = false;       // a service() is queued on the loop
  Request request = Request::kNone;
  can::ValveCommand pending;
  JointFeedback feedback;
  JoystickState joystick;
  std::string health;

  // Control thread: keeps the latest request and wakes the loop (once per turn).
  void ask(Request r, const can::ValveCommand& command) {
    std::lock_guard lock(mutex);
    request = r;
    pending = command;
    if (io && !wake_posted) {
      wake_posted = true;
      asio::post(*io, [this] { service(false); });
    }
  }
};

// ---- CraneBackend ------------------------------------------------------------------------

CraneBackend::CraneBackend(const crane::CraneModel& model, const CraneBackendSettings& settings,
                           const can::FrameMap& map)
    : CraneBackend(model, settings, map, openCan(map)) {}

CraneBackend::CraneBackend(const crane::CraneModel& model, const CraneBackendSettings& settings,
                           const can::FrameMap& map, can::CanSocket socket)
    : model_(model), ground_z_(settings.ground_z),
      history_(std::make_unique<lidar::JointHistory>()) {
  checkMap(map);
  if (settings.lidars.empty()) {
    replay_ = std::make_unique<ReplayScans>(settings.replay_dir, settings.replay_hz);
    log::write(log::kInfo, "crane", "replaying %zu point clouds from %s at %.1f Hz", replay_->files(),
               settings.replay_dir.c_str(), settings.replay_hz);
  } else {
    lidars_ = std::make_unique<LidarScans>(model_, settings.lidars, *history_, settings.no_return_range);
    log::write(log::kInfo, "crane", "%zu live LiDAR(s), frames deskewed with the joint readings", settings.lidars.size());
  }
  can_ = std::make_unique<Can>(map, std::move(socket), settings.velocity_filter_s);
  can_->history = history_.get();
  log::write(log::kInfo, "crane", "CAN on %s: %zu sensor frames, %zu valve frames every %.3f s", map.interface_name.c_str(),
             map.sensors.size(), map.valves.size(), map.valve_period_s);
  if (!can_->sway_measured) {
    log::write(log::kWarning, "crane",
               "the frame map has no sensor for %s: that sway reads 0 (JointFeedback::sway_measured = false), "
               "and the controller cannot damp what it does not see",
               can_->fitted[crane::kJoints - 2] ? "sway_y" : can_->fitted[crane::kJoints - 1] ? "sway_x" : "either sway angle");
  }
}

CraneBackend::~CraneBackend() {
  bool attached = false;
  {
    std::lock_guard lock(can_->mutex);
    attached = can_->io != nullptr;
  }
  if (attached) detach();
}

void CraneBackend::attach(boost::asio::io_context& io) {
  Can& c = *can_;
  try {
    c.descriptor.emplace(io, c.link.fd());
    c.timer.emplace(io);
  } catch (...) {
    c.dropIo();
    throw;
  }
  c.next_tick = SteadyClock::now();
  c.armRead();
  c.armTimer();
  std::lock_guard lock(c.mutex);
  c.io = &io;
  if (c.request != Can::Request::kNone) {
    c.wake_posted = true;
    asio::post(io, [&c] { c.service(false); });
  }
}

void CraneBackend::detach() {
  Can& c = *can_;
  {
    std::lock_guard lock(c.mutex);
    c.io = nullptr;
    c.wake_posted = false;
  }
  c.dropIo();
}

void CraneBackend::start() {
  std::lock_guard lock(mutex_);
  running_ = true;
  if (replay_) replay_->restart();
}

void CraneBackend::stop() {
  {
    std::lock_guard lock(mutex_);
    running_ = false;
  }
  Can& c = *can_;
  std::lock_guard lock(c.mutex);
  if (c.io) {
    c.request = Can::Request::kNeutral;
    if (!c.wake_posted) {
      c.wake_posted = true;
      asio::post(*c.io, [&c] { c.service(false); });
    }
  } else {
    // no loop drives the link: this thread is the only one touching it
    c.link.neutral();
    c.holds_command = false;
  }
}

JointFeedback CraneBackend::joints() {
  std::lock_guard lock(can_->mutex);
  return can_->feedback;
}

void CraneBackend::command(const crane::ActuatedVectorD& velocities) {
  can::ValveCommand c;
  for (int i = 0; i < crane::kActuated; ++i) c.spool[i] = crane::velocityToValve(model_.actuators[i].valve, velocities[i]);
  can_->ask(Can::Request::kCommand, c);
}

void CraneBackend::neutral() { can_->ask(Can::Request::kNeutral, can::ValveCommand{}); }

JoystickState CraneBackend::joystick() {
  std::lock_guard lock(can_->mutex);
  return can_->joystick;
}

std::string CraneBackend::health() {
  std::string text;
  {
    std::lock_guard lock(can_->mutex);
    text = can_->health;
  }
  if (lidars_) text += "; LiDAR " + lidars_->health();
  return text;
}

std::vector<LidarHealth> CraneBackend::lidarHealth() {
  return lidars_ ? lidars_->links() : std::vector<LidarHealth>{};
}

std::vector<assist::LidarStamp> CraneBackend::lidarStamps() {
  return lidars_ ? lidars_->stamps() : std::vector<assist::LidarStamp>{};
}

std::vector<IoAttachment*> CraneBackend::lidarAttachments() {
  return lidars_ ? lidars_->attachments() : std::vector<IoAttachment*>{};
}

std::optional<std::vector<perception::PointCloud>> CraneBackend::nextScans(double timeout_s) {
  bool wait_only = false;
  {
    std::lock_guard lock(mutex_);
    wait_only = !running_;
  }
  if (lidars_ && !wait_only) return lidars_->next(timeout_s);
  if (wait_only || !replay_) {
    std::this_thread::sleep_for(std::chrono::duration<double>(timeout_s));
    return std::nullopt;
  }
  return replay_->next(timeout_s);
}

}  // namespace craneassist::server
