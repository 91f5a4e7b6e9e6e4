#include "server/machine_sim_command.hpp"

#include <chrono>
#include <cstdio>
#include <exception>
#include <thread>

#include <boost/asio/ip/address_v4.hpp>

#include "server/can/can_tools.hpp"
#include "server/can/codec.hpp"
#include "server/clock.hpp"
#include "server/configuration.hpp"
#include "server/machine/crane_machine.hpp"
#include "server/service.hpp"

namespace craneassist::server {

namespace {

std::string nthAddress(const std::string& first, unsigned k) {
  const auto a = boost::asio::ip::make_address_v4(first);
  return boost::asio::ip::address_v4(a.to_uint() + k).to_string();
}

}  // namespace

int runMachineSimCommand(const MachineSimOptions& o) {
  try {
    ServeOptions serve;
    serve.config_file = o.config_file;
    const ServerConfig config = resolveServeConfig(serve);
    // The machine stands where the simulated crane would, in the configured (or named) yard.
    ServerConfig as_sim = config;
    as_sim.backend = "sim";
    if (!o.scene_file.empty()) as_sim.scene_file = o.scene_file;
    const Configuration all = loadConfiguration(as_sim);
    const can::FrameMap map = can::loadFrameMap(config.can_config_file);
    const std::string interface = o.interface.empty() ? map.interface_name : o.interface;
    boost::system::error_code bad;
    (void)boost::asio::ip::make_address_v4(o.first_address, bad);  // named before the bus opens
    if (bad) {
      std::fprintf(stderr, "craneassist machine-sim: error: --first-address %s: not an IPv4 address\n", o.first_address.c_str());
      return 2;
    }

    std::optional<can::CanSocket> bus = can::openInterfaceOrReport("machine-sim", interface, can::valveFilters(map));
    if (!bus) return 1;
    machine::MachineSettings settings;
    settings.press_enable_when_the_service_appears = true;
    machine::CraneMachine crane_side(all.crane, map, std::move(*bus), all.sim_start, all.scene, settings);
    unsigned next_address = 0;
    for (std::size_t i = 0; i < config.lidars.size(); ++i) {
      const ServerConfig::LidarEntry& e = config.lidars[i];
      const std::string address = !e.device_ip.empty() ? e.device_ip : nthAddress(o.first_address, next_address++);
      if (e.model == "mid360") {
        lidar::Device2SimSettings d;
        d.address = address;
        d.serial = !e.serial.empty() ? e.serial : "47MDL9T00201" + std::to_string(90 + i % 10);
        crane_side.addLidar(e.mount, all.perception, d);
        std::fprintf(stderr, "craneassist machine-sim: LiDAR '%s' (Mid-360 protocol, serial %s) on %s, its ports 56000-56400\n",
                     e.mount.c_str(), d.serial.c_str(), d.address.c_str());
        continue;
      }
      lidar::DeviceSimSettings d;
      d.address = address;
      d.broadcast_code = !e.broadcast_code.empty() ? e.broadcast_code : "0TFDG3U9910143" + std::to_string(i % 10);
      d.discovery_host = e.host_ip;
      d.discovery_port = static_cast<std::uint16_t>(e.discovery_port != 0 ? e.discovery_port : 55000);
      crane_side.addLidar(e.mount, all.perception, d);
      std::fprintf(stderr, "craneassist machine-sim: LiDAR '%s' (Avia protocol, code %s) on %s:%u, broadcasting to %s:%u\n",
                   e.mount.c_str(), d.broadcast_code.c_str(), d.address.c_str(), d.port, d.discovery_host.c_str(),
                   d.discovery_port);
    }
    if (config.lidars.empty()) {
      std::fprintf(stderr, "craneassist machine-sim: %s names no backend.crane_io.lidars: the machine runs without LiDARs\n",
                   config.config_file.c_str());
    }
    crane_side.start();
    std::fprintf(stderr, "craneassist machine-sim: the crane '%s' on %s (valve frames in; sensor frames every 0.01 s, "
                 "joysticks every 0.02 s out, the enable pressed whenever the service's valve frames come (back)), until %s\n",
                 all.crane.name.c_str(), interface.c_str(), o.seconds > 0 ? "--seconds" : "SIGINT or SIGTERM");
    const can::SignalStop signals;
    const double start = serviceTime();
    double next = start + 1;
    while (can::SignalStop::received() == nullptr && (o.seconds <= 0 || serviceTime() - start < o.seconds)) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
      if (serviceTime() < next) continue;
      next += 1;
      const machine::MachineCounters c = crane_side.counters();
      const crane::JointVectorD q = crane_side.trueJoints();
      std::printf("%.0f s: q [%.3f %.3f %.3f %.3f %.3f]; valve frames %llu (%llu open), %llu valve timeouts, %llu write "
                  "failures",
                  serviceTime() - start, q[0], q[1], q[2], q[3], q[4], static_cast<unsigned long long>(c.valve_frames),
                  static_cast<unsigned long long>(c.valve_frames_moving), static_cast<unsigned long long>(c.valve_timeouts),
                  static_cast<unsigned long long>(c.write_failures));
      const std::vector<lidar::DeviceSimStats> ls = crane_side.lidarStats();
      for (std::size_t i = 0; i < ls.size(); ++i) {
        std::printf("; %s %s, %llu packets", config.lidars[i].mount.c_str(),
                    ls[i].sampling ? "sampling" : ls[i].handshaken ? "handshaken" : "broadcasting",
                    static_cast<unsigned long long>(ls[i].packets_sent));
      }
      std::printf("\n");
      std::fflush(stdout);
    }
    crane_side.stop();
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "craneassist machine-sim: error: %s\n", e.what());
    return 2;
  }
}

}  // namespace craneassist::server
