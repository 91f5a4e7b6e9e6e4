// What the loopback tests of server/lidar share.
#pragma once

#include <chrono>
#include <functional>
#include <thread>

namespace craneassist::lidar::test {

// Polls `done` every 5 ms for at most `seconds`; its last answer.
inline bool waitFor(const std::function<bool()>& done, double seconds) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (std::chrono::steady_clock::now() < end) {
    if (done()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return done();
}

}  // namespace craneassist::lidar::test
