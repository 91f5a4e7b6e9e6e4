// The crane backend on CAN through the test seam: one end of a
// socketpair(AF_UNIX, SOCK_SEQPACKET) carrying can_frame datagrams is the backend's socket,
// the other is "the bus", and the service's CAN I/O thread (IoThread) runs its loop. The test
// thread plays the control loop (joints(), joystick(), command(), neutral()).
//
// Frames are written byte by byte from the layout in deploy/config/can.json and
// server/can/README.md; expected numbers come from that layout, from crane.json's valve
// curves worked by hand, and from server.json's watchdog, not from the code under test.
#include <gtest/gtest.h>

#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdint>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <functional>
#include <initializer_list>
#include <memory>
#include <numbers>
#include <optional>
#include <thread>
#include <vector>

#include <linux/can.h>
#include <linux/can/error.h>
#include <nlohmann/json.hpp>

#include "control/crane/actuator.hpp"
#include "control/crane/parameters.hpp"
#include "server/can/can_socket.hpp"
#include "server/can/frame_map.hpp"
#include "server/clock.hpp"
#include "server/crane_backend.hpp"
#include "server/io_thread.hpp"

namespace craneassist::server {
namespace {

const std::string kConfigDir = std::string(CRANEASSIST_SOURCE_DIR) + "/deploy/config";

// can.json's ids, written out.
constexpr std::uint32_t kSensor0 = CAN_EFF_FLAG | 0x18FF1080;  // slew, boom, arm, telescope
constexpr std::uint32_t kSensor1 = CAN_EFF_FLAG | 0x18FF1180;  // rotator, sway x, sway y
constexpr std::uint32_t kBjm1Js0 = CAN_EFF_FLAG | 0x0CFDD633;  // priority 3, PGN 0xFDD6, source 0x33
constexpr std::uint32_t kBjm1Js1 = CAN_EFF_FLAG | 0x0CFDD634;
constexpr std::uint32_t kEjm1Js1 = CAN_EFF_FLAG | 0x0CFDD734;  // PGN 0xFDD7
constexpr std::uint32_t kValves0 = CAN_EFF_FLAG | 0x0CFF2080;  // slew, boom, arm, telescope
constexpr std::uint32_t kValves1 = CAN_EFF_FLAG | 0x0CFF2180;  // rotator

double shippedJointFeedbackWatchdog() {
  std::ifstream in(kConfigDir + "/server.json");
  return nlohmann::json::parse(in).at("watchdogs").at("joint_feedback_s").get<double>();
}

can_frame frame(std::uint32_t id, std::initializer_list<int> bytes) {
  can_frame f{};
  f.can_id = id;
  f.can_dlc = static_cast<std::uint8_t>(bytes.size());
  int i = 0;
  for (int b : bytes) f.data[i++] = static_cast<std::uint8_t>(b);
  return f;
}

int lo(int v) { return v & 0xFF; }
int hi(int v) { return (v >> 8) & 0xFF; }

// Counts as can.json scales them: angles 1e-4 rad, telescope 1e-3 m, sway 0.01 deg.
can_frame sensor0(int slew, int boom, int arm, int telescope) {
  return frame(kSensor0, {lo(slew), hi(slew), lo(boom), hi(boom), lo(arm), hi(arm), lo(telescope), hi(telescope)});
}
can_frame sensor1(int rotator, int sway_x, int sway_y) {
  return frame(kSensor1, {lo(rotator), hi(rotator), lo(sway_x), hi(sway_x), lo(sway_y), hi(sway_y)});
}

// One J1939 axis (two bytes): first byte bits 1-2 neutral, 3-4 negative, 5-6 positive
// status, 7-8 position bits 0-1; second byte position bits 2-9. counts in [-1000, 1000].
std::array<int, 2> axis(int counts) {
  const int p = std::abs(counts);
  const int neutral = counts == 0 ? 1 : 0, negative = counts < 0 ? 1 : 0, positive = counts > 0 ? 1 : 0;
  return {neutral | negative << 2 | positive << 4 | (p & 3) << 6, p >> 2};
}

// BJM1: axes x, y; buttons 1..4 in byte 6 (button 1 in bits 7-8), 5..12 off.
can_frame bjm1(std::uint32_t id, int x, int y, bool button1, bool button2) {
  const auto ax = axis(x), ay = axis(y);
  const int buttons = (button1 ? 1 : 0) << 6 | (button2 ? 1 : 0) << 4;
  return frame(id, {ax[0], ax[1], ay[0], ay[1], 0xFF, buttons, 0x00, 0x00});
}
// EJM1: grip_x, grip_y neutral, theta.
can_frame ejm1(std::uint32_t id, int theta) {
  const auto at = axis(theta), n = axis(0);
  return frame(id, {n[0], n[1], n[0], n[1], at[0], at[1], 0xFF, 0xFF});
}

int int16At(const can_frame& f, int byte) {
  return static_cast<std::int16_t>(static_cast<std::uint16_t>(f.data[byte] | f.data[byte + 1] << 8));
}
bool isNeutral(const can_frame& f) {
  for (int i = 0; i < f.can_dlc; ++i)
    if (f.data[i] != 0) return false;
  return true;
}

bool waitFor(const std::function<bool()>& done, double timeout_s) {
  const double end = serviceTime() + timeout_s;
  while (serviceTime() < end) {
    if (done()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  return done();
}

// The backend on one end of a socketpair, on the CAN I/O thread as the service runs it.
class Bus {
 public:
  explicit Bus(const std::function<void(can::FrameMap&)>& adjust = nullptr) {
    ::signal(SIGPIPE, SIG_IGN);  // the peer-closed test writes on a dead socket
    model_ = crane::loadCraneModel(kConfigDir + "/crane.json");
    can::FrameMap map = can::loadFrameMap(kConfigDir + "/can.json");
    if (adjust) adjust(map);
    map_ = map;
    int sv[2];
    if (::socketpair(AF_UNIX, SOCK_SEQPACKET, 0, sv) != 0) throw std::runtime_error("socketpair failed");
    peer_ = sv[1];
    const std::string dir = ::testing::TempDir() + "/crane_backend_test_replay";
    std::filesystem::create_directories(dir);
    CraneBackendSettings s;
    s.replay_dir = dir;
    s.velocity_filter_s = 0.05;
    backend_ = std::make_unique<CraneBackend>(model_, s, map, can::CanSocket::fromFd(sv[0]));
    io_.attach(*backend_);
    io_.start();
  }
  ~Bus() {
    io_.stop();  // joins the thread, detaches the backend
    backend_.reset();
    if (peer_ >= 0) ::close(peer_);
  }

  CraneBackend& backend() { return *backend_; }
  const crane::CraneModel& model() const { return model_; }
  const can::FrameMap& map() const { return map_; }
  void send(const can_frame& f) const { ASSERT_EQ(::write(peer_, &f, sizeof f), static_cast<ssize_t>(sizeof f)); }
  void closePeer() {
    ::close(peer_);
    peer_ = -1;
  }
  // The next frame the backend wrote, waiting at most timeout_s.
  std::optional<can_frame> next(double timeout_s) const {
    pollfd p{peer_, POLLIN, 0};
    if (::poll(&p, 1, static_cast<int>(timeout_s * 1000)) <= 0) return std::nullopt;
    can_frame f{};
    if (::recv(peer_, &f, sizeof f, MSG_DONTWAIT) != static_cast<ssize_t>(sizeof f)) return std::nullopt;
    return f;
  }
  // Every frame written so far.
  std::vector<can_frame> drain() const {
    std::vector<can_frame> out;
    can_frame f{};
    while (::recv(peer_, &f, sizeof f, MSG_DONTWAIT) == static_cast<ssize_t>(sizeof f)) out.push_back(f);
    return out;
  }
  // The next slew/boom/arm/telescope valve frame.
  std::optional<can_frame> nextValves0(double timeout_s) const {
    const double end = serviceTime() + timeout_s;
    while (serviceTime() < end) {
      auto f = next(end - serviceTime());
      if (f && f->can_id == kValves0) return f;
    }
    return std::nullopt;
  }

 private:
  crane::CraneModel model_;
  can::FrameMap map_;
  int peer_ = -1;
  std::unique_ptr<CraneBackend> backend_;
  IoThread io_{"can", 0};
};

// ---- joints ------------------------------------------------------------------------------

TEST(CraneBackendCan, SensorFramesArriveAsJointsWithFreshStampsAndRates) {
  Bus bus;
  EXPECT_LT(bus.backend().joints().stamp, 0) << "a reading before any frame";
  // slew ramps at 0.2 rad/s (its counts follow the clock at each send), the rest stands.
  const double t0 = serviceTime();
  int slew = 0;
  for (int k = 0; k < 60; ++k) {
    slew = static_cast<int>(std::lround(0.2 * (serviceTime() - t0) / 1e-4));
    bus.send(sensor0(slew, 6000, -16000, 2500));
    bus.send(sensor1(10000, 250, -120));
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  const double sent = serviceTime();
  ASSERT_TRUE(waitFor([&] { return bus.backend().joints().stamp >= sent - 0.012; }, 1.0))
      << "no fresh reading: stamp " << bus.backend().joints().stamp << ", sent until " << sent << "; "
      << bus.backend().health();
  const JointFeedback fb = bus.backend().joints();
  EXPECT_LT(serviceTime() - fb.stamp, 0.05);
  EXPECT_TRUE(fb.sway_measured);
  EXPECT_NEAR(fb.q[crane::kSlew], slew * 1e-4, 1e-9);
  EXPECT_NEAR(fb.q[crane::kBoom], 0.6, 1e-9);
  EXPECT_NEAR(fb.q[crane::kArm], -1.6, 1e-9);
  EXPECT_NEAR(fb.q[crane::kTelescope], 2.5, 1e-9);
  EXPECT_NEAR(fb.q[crane::kRotator], 1.0, 1e-9);
  EXPECT_NEAR(fb.q[5], 2.5 * std::numbers::pi / 180, 1e-9);   // 250 x 0.01 deg
  EXPECT_NEAR(fb.q[6], -1.2 * std::numbers::pi / 180, 1e-9);  // -120 x 0.01 deg
  // Rates: the ramp's slope within the quantisation (1e-4 rad in 10 ms = 0.01 rad/s) and
  // the arrival jitter that the low-pass leaves; a standing joint reads exactly 0.
  EXPECT_NEAR(fb.qd[crane::kSlew], 0.2, 0.06);
  EXPECT_DOUBLE_EQ(fb.qd[crane::kBoom], 0.0);
  EXPECT_DOUBLE_EQ(fb.qd[5], 0.0);
  EXPECT_EQ(bus.backend().health().find("joint_feedback_stale"), std::string::npos) << bus.backend().health();
}

TEST(CraneBackendCan, SilentSensorsLetTheStampAgePastTheControlLoopsWatchdog) {
  Bus bus;
  for (int k = 0; k < 5; ++k) {
    bus.send(sensor0(0, 6000, -16000, 2500));
    bus.send(sensor1(0, 0, 0));
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_TRUE(waitFor([&] { return bus.backend().joints().stamp >= 0; }, 1.0)) << bus.backend().health();
  // The second frame (rotator, sway) falls silent while the first keeps coming: the reading
  // is incomplete, so its stamp must stay where it was.
  const double last = bus.backend().joints().stamp;
  for (int k = 0; k < 30; ++k) {
    bus.send(sensor0(0, 6000, -16000, 2500));
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  const JointFeedback fb = bus.backend().joints();
  EXPECT_LE(fb.stamp, last + 0.012);  // at most the in-flight frames of the first 10 ms
  const double watchdog = shippedJointFeedbackWatchdog();
  EXPECT_GT(serviceTime() - fb.stamp, watchdog) << "the control loop's joint_feedback_stale would not fire";
  EXPECT_NE(bus.backend().health().find("joint_feedback_stale: sensor frame 1 silent"), std::string::npos)
      << bus.backend().health();
}

TEST(CraneBackendCan, WithoutSwaySensorsTheSwayReadsZeroAndIsFlagged) {
  Bus bus([](can::FrameMap& m) { m.sensors[1].fields.resize(1); });  // rotator only
  for (int k = 0; k < 5; ++k) {
    bus.send(sensor0(0, 6000, -16000, 2500));
    bus.send(sensor1(10000, 250, -120));  // the sway bytes are there but not in the map
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_TRUE(waitFor([&] { return bus.backend().joints().stamp >= 0; }, 1.0)) << bus.backend().health();
  const JointFeedback fb = bus.backend().joints();
  EXPECT_FALSE(fb.sway_measured);
  EXPECT_EQ(fb.q[5], 0.0);
  EXPECT_EQ(fb.q[6], 0.0);
  EXPECT_NEAR(fb.q[crane::kRotator], 1.0, 1e-9);
  EXPECT_NE(bus.backend().health().find("sway not measured"), std::string::npos) << bus.backend().health();
}

TEST(CraneBackendCan, AMapWithoutAnActuatedJointIsRefusedNamingIt) {
  try {
    Bus bus([](can::FrameMap& m) { m.sensors[0].fields.pop_back(); });  // no telescope
    FAIL() << "a map without the telescope was taken";
  } catch (const crane::ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("no field for joint 3 (telescope)"), std::string::npos) << e.what();
  }
}

// ---- joystick ----------------------------------------------------------------------------

TEST(CraneBackendCan, JoystickFramesGiveAValidReadingWithTheBoundAxes) {
  Bus bus;
  const JoystickState none = bus.backend().joystick();
  EXPECT_FALSE(none.valid);
  EXPECT_NE(none.why.find("joystick_lost"), std::string::npos) << none.why;
  const double before = serviceTime();
  bus.send(bjm1(kBjm1Js0, 300, 0, true, false));      // slew x +0.3, boom y 0, enable
  bus.send(bjm1(kBjm1Js1, -1000, 450, false, true));  // telescope x -1.0, arm y +0.45, mode
  bus.send(ejm1(kEjm1Js1, 125));                      // rotator theta +0.125
  ASSERT_TRUE(waitFor([&] { return bus.backend().joystick().valid; }, 1.0)) << bus.backend().joystick().why;
  const JoystickState js = bus.backend().joystick();
  // The I/O thread stamps what it reads with the time its turn began: a frame sent while
  // that turn was being scheduled carries a stamp up to a turn's latency before the send
  // (0.24 ms seen in a CI run).
  EXPECT_GE(js.stamp, before - 0.005);
  EXPECT_LT(serviceTime() - js.stamp, 0.1);
  EXPECT_DOUBLE_EQ(js.axes[crane::kSlew], 0.3);
  EXPECT_DOUBLE_EQ(js.axes[crane::kBoom], 0.0);
  EXPECT_DOUBLE_EQ(js.axes[crane::kArm], -0.45);        // sign -1 in can.json
  EXPECT_DOUBLE_EQ(js.axes[crane::kTelescope], -1.0);
  EXPECT_DOUBLE_EQ(js.axes[crane::kRotator], 0.125);
  EXPECT_TRUE(js.enable);
  EXPECT_TRUE(js.mode_button);
  EXPECT_TRUE(js.why.empty()) << js.why;
}

TEST(CraneBackendCan, AnInvalidJoystickFrameMakesTheReadingInvalidWithTheReason) {
  Bus bus;
  bus.send(bjm1(kBjm1Js0, 300, 0, true, false));
  bus.send(bjm1(kBjm1Js1, 0, 0, false, false));
  bus.send(ejm1(kEjm1Js1, 0));
  ASSERT_TRUE(waitFor([&] { return bus.backend().joystick().valid; }, 1.0)) << bus.backend().joystick().why;
  const double valid_stamp = bus.backend().joystick().stamp;
  // joystick 0, axis x: neutral status "error" (10), which J1939 says is never a command
  bus.send(frame(kBjm1Js0, {0x02, 0x00, 0x01, 0x00, 0xFF, 0x40, 0x00, 0x00}));
  ASSERT_TRUE(waitFor([&] { return !bus.backend().joystick().valid; }, 1.0));
  const JoystickState js = bus.backend().joystick();
  EXPECT_NE(js.why.find("joystick_lost: joystick 0 BJM1 invalid: axis x: neutral status is error"), std::string::npos)
      << js.why;
  EXPECT_FALSE(js.enable);
  EXPECT_EQ(js.axes.cwiseAbs().maxCoeff(), 0.0);
  EXPECT_EQ(js.stamp, valid_stamp);  // the last valid reading's
}

// ---- valves ------------------------------------------------------------------------------

TEST(CraneBackendCan, CommandedVelocitiesGoOutAsSpoolsThroughTheValveMapThenNeutralWhenCommandingStops) {
  Bus bus;
  ASSERT_TRUE(bus.nextValves0(0.5)) << "no valve frames before any command";
  // crane.json, worked by hand: slew u = 0.19 = 0.38 of 0.5 rad/s -> stroke 0.5 on the curve
  // (0.5, 0.38) -> c = 0.12 + 0.5 (1 - 0.12) = 0.56 -> 17920 of 32000; boom u = -0.22 is the
  // full negative velocity -> c = -1 -> -32000; arm 0 -> 0.
  crane::ActuatedVectorD u;
  u << 0.19, -0.22, 0.0, 0.2, -0.6;
  const auto& a = bus.model().actuators;
  ASSERT_NEAR(crane::velocityToValve(a[crane::kSlew].valve, 0.19), 0.56, 1e-12);
  const int telescope = static_cast<int>(std::lround(crane::velocityToValve(a[crane::kTelescope].valve, 0.2) * 32000));
  // rotator: linear curve, 0.6 of 1.2 rad/s -> c = -(0.08 + 0.5 (1 - 0.08)) = -0.54
  const int rotator = static_cast<int>(std::lround(crane::velocityToValve(a[crane::kRotator].valve, -0.6) * 32000));
  ASSERT_EQ(rotator, -17280);

  // The control loop's 10 Hz for 0.5 s.
  std::vector<can_frame> out;
  const double t0 = serviceTime();
  double last_command = t0;
  while (serviceTime() - t0 < 0.5) {
    bus.backend().command(u);
    last_command = serviceTime();
    const double cycle_end = last_command + 0.1;
    while (serviceTime() < cycle_end) {
      if (auto f = bus.next(cycle_end - serviceTime())) out.push_back(*f);
    }
  }
  int moving = 0;
  for (const can_frame& f : out) {
    if (f.can_id == kValves0 && !isNeutral(f)) {
      ++moving;
      ASSERT_EQ(f.can_dlc, 8);
      EXPECT_EQ(int16At(f, 0), 17920);
      EXPECT_EQ(int16At(f, 2), -32000);
      EXPECT_EQ(int16At(f, 4), 0);
      EXPECT_EQ(int16At(f, 6), telescope);
    }
    if (f.can_id == kValves1 && !isNeutral(f)) {
      ASSERT_EQ(f.can_dlc, 2);
      EXPECT_EQ(int16At(f, 0), rotator);
    }
  }
  // 0.5 s at the map's 0.02 s period is 25; the first command waits for its slot.
  EXPECT_GE(moving, 15) << "valve frames did not repeat at the period";
  EXPECT_LE(moving, 30);

  // The loop stops commanding: the frames turn neutral after the joystick timeout (0.2 s).
  double neutral_at = -1;
  while (serviceTime() - last_command < 1.0) {
    auto f = bus.nextValves0(0.1);
    if (f && isNeutral(*f)) {
      neutral_at = serviceTime();
      break;
    }
  }
  ASSERT_GE(neutral_at, 0) << "no neutral frame after commanding stopped";
  EXPECT_GT(neutral_at - last_command, bus.map().joystick_timeout_s - 0.02);
  EXPECT_LT(neutral_at - last_command, bus.map().joystick_timeout_s + 0.1);
  for (int k = 0; k < 5; ++k) {
    auto f = bus.nextValves0(0.1);
    ASSERT_TRUE(f);
    EXPECT_TRUE(isNeutral(*f)) << "a command came back";
  }
}

TEST(CraneBackendCan, NeutralGoesOutAtOnceNotAtTheNextSlot) {
  Bus bus;
  crane::ActuatedVectorD u;
  u << 0.25, 0, 0, 0, 0;
  bus.backend().command(u);
  std::optional<can_frame> f;
  // A moving frame just went out at its slot; the next slot is 0.02 s away.
  ASSERT_TRUE(waitFor([&] { f = bus.nextValves0(0.05); return f && !isNeutral(*f); }, 1.0));
  const double asked = serviceTime();
  bus.backend().neutral();
  f = bus.nextValves0(0.5);
  ASSERT_TRUE(f);
  EXPECT_TRUE(isNeutral(*f));
  EXPECT_LT(serviceTime() - asked, 0.5 * bus.map().valve_period_s);
}

// ---- bus and socket ----------------------------------------------------------------------

TEST(CraneBackendCan, BusOffIsInTheHealthTextAndNoCommandGoesOnTheDeadBus) {
  Bus bus;
  for (int k = 0; k < 5; ++k) {
    bus.send(sensor0(0, 6000, -16000, 2500));
    bus.send(sensor1(0, 0, 0));
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_TRUE(waitFor([&] { return bus.backend().joints().stamp >= 0; }, 1.0)) << bus.backend().health();
  crane::ActuatedVectorD u;
  u << 0.25, 0, 0, 0, 0;
  bus.backend().command(u);
  std::optional<can_frame> f;
  ASSERT_TRUE(waitFor([&] { f = bus.nextValves0(0.05); return f && !isNeutral(*f); }, 1.0));

  bus.send(frame(CAN_ERR_FLAG | CAN_ERR_BUSOFF, {0, 0, 0, 0, 0, 0, 0, 0}));
  ASSERT_TRUE(waitFor([&] { return bus.backend().health().find("bus-off") != std::string::npos; }, 1.0))
      << bus.backend().health();
  bus.drain();
  // The controller is off the bus: the sensors are silent and the loop keeps commanding.
  const double off = serviceTime();
  while (serviceTime() - off < 0.4) {
    bus.backend().command(u);
    for (const can_frame& g : bus.drain()) EXPECT_TRUE(isNeutral(g)) << "a command went out on a bus-off";
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_GT(serviceTime() - bus.backend().joints().stamp, shippedJointFeedbackWatchdog());
  const std::string health = bus.backend().health();
  EXPECT_NE(health.find("CAN can0: bus-off"), std::string::npos) << health;
  EXPECT_NE(health.find("joint_feedback_stale"), std::string::npos) << health;
}

TEST(CraneBackendCan, AClosedPeerIsASocketFailureRetriedAtTheTickNotSpunOn) {
  Bus bus;
  bus.closePeer();  // reads now return 0 bytes at once, forever
  ASSERT_TRUE(waitFor([&] { return bus.backend().health().find("socket: ") != std::string::npos; }, 1.0))
      << bus.backend().health();
  // Whichever the backend met first names it: the read of 0 bytes, the write into the
  // closed pipe (a valve command may go out before the next read), or the reset the
  // kernel reports when the peer closed with our frames still unread in its buffer.
  const std::string health = bus.backend().health();
  EXPECT_TRUE(health.find("short CAN read: 0 bytes") != std::string::npos ||
              health.find("Broken pipe") != std::string::npos ||
              health.find("Connection reset by peer") != std::string::npos)
      << health;
  // A loop that waited for readability again at once would burn a core on this socket.
  const std::clock_t cpu0 = std::clock();
  const double wall0 = serviceTime();
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  const double cpu_s = static_cast<double>(std::clock() - cpu0) / CLOCKS_PER_SEC;
  EXPECT_LT(cpu_s, 0.2 * (serviceTime() - wall0)) << "the network thread spins on the failing socket";
}

TEST(CraneBackendCan, AnInterfaceThatCannotBeOpenedFailsNamingItAndTheErrno) {
  const crane::CraneModel model = crane::loadCraneModel(kConfigDir + "/crane.json");
  can::FrameMap map = can::loadFrameMap(kConfigDir + "/can.json");
  map.interface_name = "nosuchcan7";  // absent on any machine; here AF_CAN is absent too
  CraneBackendSettings s;
  s.replay_dir = ::testing::TempDir();
  try {
    CraneBackend backend(model, s, map);
    FAIL() << "opened " << map.interface_name;
  } catch (const std::runtime_error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("cannot open CAN interface 'nosuchcan7'"), std::string::npos) << what;
    EXPECT_NE(what.find("(errno "), std::string::npos) << what;
  }
}

}  // namespace
}  // namespace craneassist::server
