// The machine's side of the CAN seam, for `bench server --backend crane`: what the valve
// controller, the joint sensors and the joysticks of a real crane put on the bus, on the
// other end of the socketpair that the service's crane backend holds.
//
// - Valve frames are decoded (can::decodeValves) and each arrival of the map's first valve
//   frame is time-stamped: its period and jitter are what the benchmark reports.
// - The actuated joints follow the spools as a first-order crane would (the valve curve's
//   velocity, integrated), so goals are driven and reached; sway reads 0.
// - Sensor frames go out every `sensor_period_s`, and joystick frames (sticks neutral; the
//   enable released until pressEnable(), then held) every `joystick_period_s`.
//
// One thread, poll()ing the socket and its own send times; SCHED_FIFO at `priority` when
// granted, so that the instrument adds as little as this machine allows.
#pragma once

#include <atomic>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

#include "control/crane/parameters.hpp"
#include "server/can/frame_map.hpp"

namespace craneassist::bench {

class ValvePeer {
 public:
  ValvePeer(const crane::CraneModel& model, const can::FrameMap& map, int fd, const crane::JointVectorD& q0,
            int priority);
  ~ValvePeer();  // stop(); closes fd
  ValvePeer(const ValvePeer&) = delete;
  ValvePeer& operator=(const ValvePeer&) = delete;

  void stop();
  // The operator presses the enable button and holds it (the service counts a button only
  // once it has seen it released after its start).
  void pressEnable() { enable_ = true; }
  // Arrival times (steady clock, s) of the map's first valve frame in [t0, t1].
  std::vector<double> valveArrivals(double t0, double t1) const;
  // Those arrivals' periods against the map's valve period.
  struct Timing {
    double period_ms_p50 = 0, jitter_ms_p99 = 0, jitter_ms_max = 0;  // jitter: |period - valve period|
    std::size_t frames = 0;
  };
  Timing timing(double t0, double t1, double valve_period_s) const;
  long framesReceived() const { return received_.load(); }
  long framesMoving() const { return moving_.load(); }  // valve frames with any spool open
  bool realtime() const { return realtime_; }

 private:
  void run();

  crane::CraneModel model_;
  can::FrameMap map_;
  int fd_;
  crane::JointVectorD q_;
  double sensor_period_s_ = 0.01, joystick_period_s_ = 0.02;
  std::atomic<bool> stop_{false}, enable_{false};
  std::atomic<long> received_{0}, moving_{0};
  mutable std::mutex mutex_;
  std::vector<double> arrivals_;
  bool realtime_ = false;
  std::thread thread_;
};

}  // namespace craneassist::bench
