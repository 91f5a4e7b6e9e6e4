#include "server/bench/bench_lidar_pipeline.hpp"

#include <sys/socket.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <stdexcept>
#include <thread>

#include <nlohmann/json.hpp>

#include "control/crane/parameters.hpp"
#include "perception/perception_config.hpp"
#include "perception/scene.hpp"
#include "server/can/can_socket.hpp"
#include "server/can/frame_map.hpp"
#include "server/clock.hpp"
#include "server/crane_backend.hpp"
#include "server/io_thread.hpp"
#include "server/lidar/livox_driver.hpp"
#include "server/machine/crane_machine.hpp"
#include "server/perception_worker.hpp"

namespace craneassist::bench {

Report benchLidarToSnapshot(double seconds, const std::string& crane_file, const std::string& perception_file,
                            const std::string& can_file, const std::string& scene_file, ServicePriorities priorities) {
  const crane::CraneModel model = crane::loadCraneModel(crane_file);
  const perception::PerceptionConfig pc = perception::loadPerceptionConfig(perception_file);
  const can::FrameMap map = can::loadFrameMap(can_file);
  perception::Scene scene;
  {
    std::ifstream in(scene_file);
    if (!in) throw std::runtime_error("cannot read " + scene_file);
    scene = perception::parseScene(nlohmann::json::parse(in), scene_file);
  }
  crane::JointVectorD q0 = crane::JointVectorD::Zero();
  q0[crane::kBoom] = 0.6;
  q0[crane::kArm] = -1.6;
  q0[crane::kTelescope] = 0.5;

  int bus[2];
  if (::socketpair(AF_UNIX, SOCK_SEQPACKET, 0, bus) != 0) throw std::runtime_error("socketpair failed");
  machine::CraneMachine crane_side(model, map, can::CanSocket::fromFd(bus[1]), q0, scene);
  server::CraneBackendSettings settings;
  settings.no_return_range = pc.lidar_no_return_free_m;
  settings.ground_z = scene.ground_z;
  // Every fitted Avia: the first found by its broadcast, the others at their address.
  const std::uint16_t discovery = lidar::freeUdpPort();
  int n = 0;
  for (const crane::SensorMount& m : model.lidar_mounts) {
    if (!m.enabled || m.model != crane::LidarModel::kAvia) continue;
    lidar::DeviceSimSettings d;
    d.address = "127.0.0." + std::to_string(60 + n);
    d.broadcast_code = "0TFDG3U9910143" + std::to_string(n);
    d.discovery_port = discovery;
    d.broadcast_s = 0.2;
    crane_side.addLidar(m.name, pc, d);
    server::LidarSource src;
    src.mount = m;
    src.driver.name = m.name;
    src.driver.cmd_port = 0;
    src.driver.data_port = 0;
    src.driver.frame_period_s = pc.lidar_frame_period;
    if (n == 0) {
      src.driver.broadcast_code = d.broadcast_code;
      src.driver.discovery_port = discovery;
    } else {
      src.driver.device_ip = d.address;
      src.driver.discovery_port = 0;
    }
    settings.lidars.push_back(src);
    ++n;
  }
  if (n == 0) throw std::runtime_error(crane_file + ": no fitted Avia to stream from");
  server::CraneBackend backend(model, settings, map, can::CanSocket::fromFd(bus[0]));
  server::IoThread can_io("can", priorities.can), lidar_io("lidar", priorities.lidar);
  can_io.attach(backend);
  for (server::IoAttachment* a : backend.lidarAttachments()) lidar_io.attach(*a);
  server::PerceptionWorker perception(backend, pc, 1.0, 1);
  perception.setStatsWindow(100000);
  perception.setRealtimePriority(priorities.perception);
  crane_side.start();
  backend.start();
  can_io.start();
  lidar_io.start();

  std::fprintf(stderr, "  the crane backend on %d live Avia(s) through the simulated machine, to the published snapshot "
               "(%.0f s, the crane slewing at 0.3 rad/s) ...\n", n, seconds);
  const double connect_until = server::serviceTime() + 10;
  const auto allStreaming = [&backend] {
    for (const assist::LidarStamp& s : backend.lidarStamps()) {
      if (s.stamp <= 0) return false;
    }
    return true;
  };
  while (server::serviceTime() < connect_until && !allStreaming()) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  const bool connected = allStreaming();
  perception.start();
  // The slew back and forth through the backend's valves, as the control loop commands it.
  const double t_start = server::serviceTime();
  double t = t_start;
  while ((t = server::serviceTime()) < t_start + seconds) {
    crane::ActuatedVectorD v = crane::ActuatedVectorD::Zero();
    v[crane::kSlew] = static_cast<long>((t - t_start) / 3.0) % 2 == 0 ? 0.3 : -0.3;
    backend.command(v);
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  backend.neutral();
  const server::PerceptionStats ps = perception.stats();
  const machine::MachineCounters mc = crane_side.counters();
  const std::string health = backend.health();
  perception.stop();
  lidar_io.stop();
  can_io.stop();
  backend.stop();
  crane_side.stop();

  Report r;
  r.add("lidar_snapshot_sensors", n, "fitted Avias through the simulated machine");
  r.add("lidar_snapshot_connected", connected ? 1 : 0, "1: every one streamed clouds within 10 s");
  r.add("lidar_snapshot_frames", static_cast<double>(ps.delivered), "live frames into published snapshots");
  r.add("lidar_snapshot_latency_ms_p50", ps.delivery_ms_p50,
        "a frame's last packet to the published snapshot that holds it (deskew, queue, perception step)");
  r.add("lidar_snapshot_latency_ms_p95", ps.delivery_ms_p95, "");
  r.add("lidar_snapshot_latency_ms_max", ps.delivery_ms_max, "");
  r.add("lidar_snapshot_step_ms_p50", ps.step_ms_p50, "the perception step on those frames (every sensor), median");
  r.add("lidar_snapshot_valve_frames", static_cast<double>(mc.valve_frames), "valve frames the machine received");
  std::fprintf(stderr, "  %s\n", health.c_str());
  return r;
}

}  // namespace craneassist::bench
