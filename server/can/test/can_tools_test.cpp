// can-dump and can-sim end to end over the transport seam (socketpair(AF_UNIX,
// SOCK_SEQPACKET)): the simulator's loops write on one end, the dump's loop decodes the
// other end's frames, and the printed lines are checked.
#include <chrono>
#include <csignal>
#include <cstdlib>
#include <functional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <fcntl.h>
#include <gtest/gtest.h>
#include <linux/can/error.h>
#include <poll.h>
#include <termios.h>
#include <unistd.h>

#include "server/can/can_tools.hpp"
#include "server/can/test/tools_test_support.hpp"

using namespace craneassist::can;
using namespace craneassist::can::test;
using nlohmann::json;

TEST(CanToolsSeam, TheSimulatorsFramesArriveDecodedInTheDump) {
  const FrameMap map = shippedMap();
  SocketPair pair;
  CanSocket sim_end = pair.take(0);
  CanSocket dump_end = pair.take(1);
  JoystickScript script = parseJoystickScript(json::parse(R"([
      {"t": 0, "functions": [0.6, 0, 0, 0, 0], "enable": true},
      {"t": 0.04, "functions": [0, 0.253, 0, 0, -0.5], "enable": true, "mode": true}])"));
  const ScriptPlayer player(map, script, 50.0);  // ticks 0, 0.02, 0.04 and the neutral one at 0.06
  ASSERT_EQ(player.ticks(), 4);
  std::ostringstream sim_log;
  SendStats stats;
  std::thread sim([&] { stats = playScript(player, sim_end, -1, sim_log); });
  std::ostringstream out;
  int stamp = 0;
  const DumpResult r = dumpFrames(map, dump_end, out, {false, 12}, -1, [&] { return 0.001 * stamp++; });
  sim.join();
  EXPECT_EQ(stats.frames_sent, 12);
  EXPECT_EQ(stats.write_failures, 0) << sim_log.str();
  EXPECT_EQ(r.end, DumpResult::End::kCount);
  EXPECT_EQ(r.frames, 12);
  const std::vector<std::string> got = lines(out.str());
  ASSERT_EQ(got.size(), 12u) << out.str();
  // tick 0: slew 0.6, enable held
  EXPECT_EQ(got[0], "0.000000 0CFDD633 [8] 10 96 01 00 FF 40 00 00  joystick 0 (SA 0x33) BJM1: x +0.600 (slew +0.600), "
                    "y +0.000 (boom +0.000); buttons 1:on(enable) 2:off 3:off 4:off 5:off 6:off 7:off 8:off 9:off 10:off "
                    "11:off 12:off");
  EXPECT_NE(got[1].find("joystick 1 (SA 0x34) BJM1: x +0.000 (telescope +0.000), y +0.000 (arm +0.000); buttons 1:off "
                        "2:off(mode)"), std::string::npos) << got[1];
  EXPECT_NE(got[2].find("joystick 1 (SA 0x34) EJM1: grip_x +0.000 (unbound), grip_y +0.000 (unbound), theta +0.000 "
                        "(rotator +0.000)"), std::string::npos) << got[2];
  EXPECT_EQ(got[3].substr(0, 18), "0.003000 0CFDD633 ");  // tick 1: the same again
  EXPECT_NE(got[3].find("x +0.600 (slew +0.600)"), std::string::npos) << got[3];
  // tick 2: boom 0.253 on y (sign -1), rotator -0.5 on theta, mode held
  EXPECT_NE(got[6].find("y -0.253 (boom +0.253); buttons 1:on(enable)"), std::string::npos) << got[6];
  EXPECT_NE(got[7].find("2:on(mode)"), std::string::npos) << got[7];
  EXPECT_NE(got[8].find("theta -0.500 (rotator -0.500)"), std::string::npos) << got[8];
  // the neutral tick: everything neutral, buttons released
  EXPECT_NE(got[9].find("x +0.000 (slew +0.000), y +0.000 (boom +0.000); buttons 1:off(enable)"), std::string::npos)
      << got[9];
  EXPECT_NE(got[10].find("2:off(mode)"), std::string::npos) << got[10];
  EXPECT_NE(got[11].find("theta +0.000 (rotator +0.000)"), std::string::npos) << got[11];
}

TEST(CanToolsSeam, JsonDumpIsOneObjectPerFrame) {
  const FrameMap map = shippedMap();
  SocketPair pair;
  CanSocket a = pair.take(0);
  CanSocket b = pair.take(1);
  ASSERT_EQ(a.writeFrame(frame(kSensor0, {0x39, 0x30, 0x78, 0xEC, 0x00, 0x00, 0xC4, 0x09})), "");
  ASSERT_EQ(a.writeFrame(frame(CAN_ERR_FLAG | CAN_ERR_BUSOFF, {0, 0, 0, 0, 0, 0, 0, 0})), "");
  ASSERT_EQ(a.writeFrame(frame(0x123, {7})), "");
  std::ostringstream out;
  const DumpResult r = dumpFrames(map, b, out, {true, 3}, -1, [] { return 0.5; });
  EXPECT_EQ(r.end, DumpResult::End::kCount);
  const std::vector<std::string> got = lines(out.str());
  ASSERT_EQ(got.size(), 3u);
  EXPECT_EQ(json::parse(got[0])["kind"], "sensor");
  EXPECT_NEAR(json::parse(got[0])["fields"][3]["value"].get<double>(), 2.5, 1e-12);
  EXPECT_EQ(json::parse(got[1])["kind"], "error");  // error frames are read as such by the socket
  EXPECT_EQ(json::parse(got[1])["error"], "bus-off");
  EXPECT_EQ(json::parse(got[2])["kind"], "unknown");
  EXPECT_EQ(json::parse(got[2])["t"], 0.5);
}

TEST(CanToolsSeam, DumpWaitsForFramesAndEndsOnTheStopDescriptorOrWhenThePeerCloses) {
  const FrameMap map = shippedMap();
  {
    SocketPair pair;
    CanSocket b = pair.take(1);
    int stop[2];
    ASSERT_EQ(::pipe(stop), 0);
    std::thread late([&] {
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
      can_frame f = frame(0x080, {1});
      ASSERT_EQ(::write(pair.fd[0], &f, sizeof f), static_cast<ssize_t>(sizeof f));
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
      ASSERT_EQ(::write(stop[1], "s", 1), 1);
    });
    std::ostringstream out;
    const auto t0 = std::chrono::steady_clock::now();
    const DumpResult r = dumpFrames(map, b, out, {false, 0}, stop[0], [] { return 0.0; });
    const double waited = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    late.join();
    EXPECT_EQ(r.end, DumpResult::End::kStopped);
    EXPECT_EQ(r.frames, 1);
    EXPECT_GE(waited, 0.09);  // it waited for the stop byte, 100 ms after the start
    EXPECT_NE(out.str().find("not in the map"), std::string::npos) << out.str();
    ::close(stop[0]);
    ::close(stop[1]);
  }
  {
    SocketPair pair;
    CanSocket b = pair.take(1);
    can_frame f = frame(0x080, {1});
    ASSERT_EQ(::write(pair.fd[0], &f, sizeof f), static_cast<ssize_t>(sizeof f));
    ::close(pair.fd[0]);
    pair.fd[0] = -1;
    std::ostringstream out;
    const DumpResult r = dumpFrames(map, b, out, {false, 0}, -1, [] { return 0.0; });
    EXPECT_EQ(r.end, DumpResult::End::kClosed);
    EXPECT_EQ(r.frames, 1);  // the pending frame first, then the end; no "short read" line
    EXPECT_EQ(lines(out.str()).size(), 1u) << out.str();
  }
}

TEST(CanToolsSeam, StoppingTheScriptSendsNeutralAtOnce) {
  const FrameMap map = shippedMap();
  SocketPair pair;
  CanSocket a = pair.take(0);
  CanSocket b = pair.take(1);
  JoystickScript script = parseJoystickScript(json::parse(R"([
      {"t": 0, "functions": [0, 0, 1, 0, 0], "enable": true},
      {"t": 60, "functions": [0, 0, 1, 0, 0], "enable": true}])"));
  const ScriptPlayer player(map, script, 20.0);
  int stop[2];
  ASSERT_EQ(::pipe(stop), 0);
  ASSERT_EQ(::write(stop[1], "s", 1), 1);  // already stopped: tick 0 goes out, then neutral
  std::ostringstream log;
  const SendStats stats = playScript(player, a, stop[0], log);
  EXPECT_TRUE(stats.stopped);
  EXPECT_EQ(stats.frames_sent, 6);
  std::vector<can_frame> got;
  while (auto r = b.readFrame()) got.push_back(r->frame);
  ASSERT_EQ(got.size(), 6u);
  EXPECT_DOUBLE_EQ(readBack(map, {got.begin(), got.begin() + 3}).functions[2], 1.0);
  const Seen last = readBack(map, {got.begin() + 3, got.end()});
  EXPECT_DOUBLE_EQ(last.functions[2], 0.0);
  EXPECT_FALSE(last.enable);
  ::close(stop[0]);
  ::close(stop[1]);
}

TEST(CanToolsSeam, KeyboardKeysFromAPipeDriveTheFramesAndReleaseToNeutral) {
  const FrameMap map = shippedMap();
  SocketPair pair;
  CanSocket sim_end = pair.take(0);
  CanSocket peer = pair.take(1);
  int keys[2];
  ASSERT_EQ(::pipe(keys), 0);
  KeyboardJoystick kb(0.15);
  std::ostringstream log;
  SendStats stats;
  std::thread sim([&] { stats = playKeyboard(map, kb, sim_end, keys[0], -1, 50.0, log, nullptr); });

  // one frame set per tick (3 frames); collect ticks until `until` holds or 5 s pass
  std::vector<Seen> ticks;
  std::vector<can_frame> pending;
  auto collect = [&](const std::function<bool(const Seen&)>& until) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
    while (std::chrono::steady_clock::now() < deadline) {
      pollfd p{peer.fd(), POLLIN, 0};
      ::poll(&p, 1, 100);
      while (auto r = peer.readFrame()) {
        pending.push_back(r->frame);
        if (pending.size() == 3) {
          ticks.push_back(readBack(map, pending));
          pending.clear();
          if (until(ticks.back())) return true;
        }
      }
    }
    return false;
  };
  ASSERT_TRUE(collect([](const Seen&) { return true; }));  // the first tick: neutral, released
  EXPECT_DOUBLE_EQ(ticks[0].functions[0], 0.0);
  EXPECT_FALSE(ticks[0].enable);
  ASSERT_EQ(::write(keys[1], " 2d", 3), 3);  // enable, step 0.2, slew +
  ASSERT_TRUE(collect([](const Seen& s) { return s.functions[0] != 0.0; })) << log.str();
  EXPECT_DOUBLE_EQ(ticks.back().functions[0], 0.2);
  EXPECT_TRUE(ticks.back().enable);
  // no more keys: back to neutral after the hold time, enable still on
  const std::size_t deflected = ticks.size();
  ASSERT_TRUE(collect([](const Seen& s) { return s.functions[0] == 0.0; }));
  EXPECT_TRUE(ticks.back().enable);
  EXPECT_GE(ticks.size() - deflected, 3u);  // 0.15 s at 50 Hz is ~7 ticks; >= 3 allows for a loaded machine
  ASSERT_EQ(::write(keys[1], "lq", 2), 2);  // telescope + and quit at once
  sim.join();
  while (auto r = peer.readFrame()) pending.push_back(r->frame);
  ASSERT_GE(pending.size(), 3u);
  const Seen last = readBack(map, {pending.end() - 3, pending.end()});
  EXPECT_DOUBLE_EQ(last.functions[3], 0.0);
  EXPECT_FALSE(last.enable);
  EXPECT_EQ(stats.write_failures, 0) << log.str();
  ::close(keys[0]);
  ::close(keys[1]);
}

// ---------------------------------------------------------------- signals and terminal

namespace {
volatile std::sig_atomic_t g_previous_handler_ran = 0;
void previousHandler(int) { g_previous_handler_ran = 1; }
}  // namespace

TEST(SignalStop, ASignalBecomesReadableOnItsDescriptorAndThePreviousHandlerComesBack) {
  struct sigaction mine {}, saved{};
  mine.sa_handler = &previousHandler;
  sigemptyset(&mine.sa_mask);
  ASSERT_EQ(::sigaction(SIGTERM, &mine, &saved), 0);
  g_previous_handler_ran = 0;
  {
    SignalStop stop;
    pollfd p{stop.fd(), POLLIN, 0};
    EXPECT_EQ(::poll(&p, 1, 0), 0);  // nothing yet
    EXPECT_EQ(SignalStop::received(), nullptr);
    ASSERT_EQ(::raise(SIGTERM), 0);
    EXPECT_EQ(::poll(&p, 1, 1000), 1);
    ASSERT_NE(SignalStop::received(), nullptr);
    EXPECT_STREQ(SignalStop::received(), "SIGTERM");
    EXPECT_EQ(g_previous_handler_ran, 0);
  }
  ASSERT_EQ(::raise(SIGTERM), 0);
  EXPECT_EQ(g_previous_handler_ran, 1);
  ::sigaction(SIGTERM, &saved, nullptr);
}

TEST(RawTerminal, RawModeIsSetAndTheSavedSettingsComeBack) {
  const int master = ::posix_openpt(O_RDWR | O_NOCTTY);
  if (master < 0 || ::grantpt(master) != 0 || ::unlockpt(master) != 0) GTEST_SKIP() << "no pseudo-terminal here";
  const int slave = ::open(::ptsname(master), O_RDWR | O_NOCTTY);
  ASSERT_GE(slave, 0);
  termios before{}, during{}, after{};
  ASSERT_EQ(::tcgetattr(slave, &before), 0);
  ASSERT_TRUE(before.c_lflag & ICANON);  // a fresh pty is in canonical mode with echo
  ASSERT_TRUE(before.c_lflag & ECHO);
  {
    RawTerminal raw(slave);
    ASSERT_EQ(::tcgetattr(slave, &during), 0);
    EXPECT_FALSE(during.c_lflag & ICANON);
    EXPECT_FALSE(during.c_lflag & ECHO);
    EXPECT_TRUE(during.c_lflag & ISIG);  // Ctrl-C still raises SIGINT
    EXPECT_EQ(during.c_cc[VSUSP], _POSIX_VDISABLE);
    EXPECT_EQ(during.c_cc[VMIN], 1);
  }
  ASSERT_EQ(::tcgetattr(slave, &after), 0);
  EXPECT_EQ(after.c_lflag, before.c_lflag);
  EXPECT_EQ(after.c_iflag, before.c_iflag);
  EXPECT_EQ(after.c_cc[VSUSP], before.c_cc[VSUSP]);
  EXPECT_EQ(after.c_cc[VMIN], before.c_cc[VMIN]);
  ::close(slave);
  ::close(master);

  int p[2];
  ASSERT_EQ(::pipe(p), 0);
  try {
    RawTerminal raw(p[0]);
    ADD_FAILURE() << "a pipe is not a terminal";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("tcgetattr failed"), std::string::npos) << e.what();
  }
  ::close(p[0]);
  ::close(p[1]);
}
