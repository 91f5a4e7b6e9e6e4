#include "server/lidar_commands.hpp"

#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <exception>
#include <functional>
#include <memory>
#include <thread>

#include <nlohmann/json.hpp>

#include "perception/perception_pipeline.hpp"
#include "server/clock.hpp"
#include "server/configuration.hpp"
#include "server/io_thread.hpp"
#include "server/lidar/livox2_device_sim.hpp"
#include "server/lidar/livox2_driver.hpp"
#include "server/lidar/livox_device_sim.hpp"
#include "server/lidar/livox_driver.hpp"
#include "server/lidar/simulated_firings.hpp"
#include "server/server_config.hpp"
#include "server/service.hpp"

namespace craneassist::server {

namespace {

std::atomic<bool> g_stop{false};
void onSignal(int) { g_stop = true; }

// Runs `each_second` once a second until `seconds` (0: a signal) has passed.
template <class F>
void runFor(double seconds, F each_second) {
  g_stop = false;
  std::signal(SIGINT, onSignal);
  std::signal(SIGTERM, onSignal);
  const double start = serviceTime();
  double next = start + 1;
  while (!g_stop.load() && (seconds <= 0 || serviceTime() - start < seconds)) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    if (serviceTime() >= next) {
      each_second(serviceTime() - start);
      next += 1;
    }
  }
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);
}

}  // namespace

int runLidarSimCommand(const LidarSimOptions& o) {
  try {
    ServeOptions serve;
    serve.config_file = o.config_file;
    serve.sim = true;
    const Configuration all = loadConfiguration(resolveServeConfig(serve));
    const crane::SensorMount* mount = nullptr;
    for (const crane::SensorMount& m : all.crane.lidar_mounts) {
      if ((o.mount.empty() && m.enabled) || m.name == o.mount) {
        mount = &m;
        break;
      }
    }
    if (!mount) {
      std::fprintf(stderr, "craneassist lidar-sim: crane.json has no lidar mount '%s'\n", o.mount.c_str());
      return 2;
    }
    std::size_t index = static_cast<std::size_t>(mount - all.crane.lidar_mounts.data());
    const crane::JointVectorD q = all.sim_start;
    lidar::SimulatedFirings firings(all.crane, perception::lidarMount(*mount), perception::lidarConfig(all.perception, *mount, index),
                                    all.scene, [q](double) { return q; });
    const lidar::FiringSource source = [&firings](double t0, std::size_t n) { return firings(t0, n); };
    std::unique_ptr<lidar::SimulatedDevice> device;
    if (mount->model == crane::LidarModel::kMid360) {
      lidar::Device2SimSettings d;
      d.address = o.address;
      d.serial = o.serial;
      device = std::make_unique<lidar::Livox2DeviceSim>(d, source);
      std::fprintf(stderr,
                   "craneassist lidar-sim: '%s' (Mid-360, Livox SDK 2, serial %s) on %s, ports 56000-56400, answering "
                   "detections; the crane at its start pose in the configured yard\n",
                   mount->name.c_str(), o.serial.c_str(), o.address.c_str());
    } else {
      lidar::DeviceSimSettings d;
      d.address = o.address;
      d.broadcast_code = o.broadcast_code;
      d.discovery_host = o.discovery_host;
      d.discovery_port = o.discovery_port;
      device = std::make_unique<lidar::LivoxDeviceSim>(d, source);
      std::fprintf(stderr,
                   "craneassist lidar-sim: '%s' (Avia, Livox SDK 1, code %s) on %s:%u, broadcasting to %s:%u; the crane at "
                   "its start pose in the configured yard\n",
                   mount->name.c_str(), o.broadcast_code.c_str(), o.address.c_str(), d.port, o.discovery_host.c_str(),
                   o.discovery_port);
    }
    IoThread io("lidar-sim", 0);
    io.attach(*device);
    io.start();
    runFor(o.seconds, [&](double t) {
      const lidar::DeviceSimStats s = device->stats();
      std::printf("%.0f s: %s, %llu packets sent\n", t,
                  s.sampling ? "sampling" : s.handshaken ? "handshaken" : "broadcasting",
                  static_cast<unsigned long long>(s.packets_sent));
      std::fflush(stdout);
    });
    io.stop();
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "craneassist lidar-sim: %s\n", e.what());
    return 2;
  }
}

int runLidarDumpCommand(const LidarDumpOptions& o) {
  try {
    const bool mid360 = o.model == "mid360";
    if (!mid360 && o.model != "avia") {
      std::fprintf(stderr, "craneassist lidar-dump: --model must be avia or mid360, not '%s'\n", o.model.c_str());
      return 2;
    }
    std::unique_ptr<lidar::LidarLink> driver;
    std::function<std::string()> ports;
    if (mid360) {
      lidar::Livox2Settings s;
      s.name = "dump";
      s.serial = o.serial;
      s.device_ip = o.device_ip;
      s.host_ip = o.host_ip;
      s.detection_target = o.detection_target;
      s.detection_port = o.discovery_port.value_or(56000);
      s.cmd_port = o.cmd_port.value_or(56101);
      s.point_port = o.data_port.value_or(56301);
      if (s.point_port == 0) s.push_port = s.imu_port = 0;  // any free ones beside it
      auto d = std::make_unique<lidar::Livox2Driver>(s, [](lidar::LidarFrame&&) {});
      lidar::Livox2Driver* raw = d.get();
      ports = [raw] {
        return "detection " + std::to_string(raw->detectionPort()) + ", commands " + std::to_string(raw->cmdPort()) +
               ", points " + std::to_string(raw->pointPort());
      };
      driver = std::move(d);
    } else {
      lidar::LivoxSettings s;
      s.name = "dump";
      s.broadcast_code = o.broadcast_code;
      s.device_ip = o.device_ip;
      s.host_ip = o.host_ip;
      s.discovery_port = o.discovery_port.value_or(55000);
      s.cmd_port = o.cmd_port.value_or(55501);
      s.data_port = o.data_port.value_or(56001);
      auto d = std::make_unique<lidar::LivoxDriver>(s, [](lidar::LidarFrame&&) {});
      lidar::LivoxDriver* raw = d.get();
      ports = [raw] {
        return "broadcasts " + std::to_string(raw->discoveryPort()) + ", commands " + std::to_string(raw->cmdPort()) +
               ", data " + std::to_string(raw->dataPort());
      };
      driver = std::move(d);
    }
    IoThread io("lidar-dump", 0);
    io.attach(*driver);
    io.start();
    const std::string& code = mid360 ? o.serial : o.broadcast_code;
    std::fprintf(stderr, "craneassist lidar-dump: looking for %s (%s); our ports: %s\n",
                 !code.empty() ? code.c_str() : !o.device_ip.empty() ? o.device_ip.c_str() : "any device",
                 mid360 ? "Mid-360, Livox SDK 2" : "Avia, Livox SDK 1", ports().c_str());
    lidar::LivoxStats last;
    runFor(o.seconds, [&](double t) {
      const lidar::LivoxStats st = driver->stats();
      const auto d = [&](std::uint64_t now, std::uint64_t before) { return static_cast<unsigned long long>(now - before); };
      if (o.json) {
        const nlohmann::json j = {{"t", t}, {"state", lidar::toString(st.state)}, {"device", st.device},
                                  {"packets_per_s", d(st.packets, last.packets)}, {"points_per_s", d(st.points, last.points)},
                                  {"lost", st.lost}, {"corrupt", st.corrupt}, {"unknown_type", st.unknown_type},
                                  {"foreign", st.foreign}, {"reordered", st.reordered}, {"frames", st.frames},
                                  {"handshakes", st.handshakes}, {"status", st.device_status}, {"last_drop", st.last_drop}};
        std::printf("%s\n", j.dump().c_str());
      } else {
        std::printf("%.0f s: %s %s | %llu packets/s, %llu points/s | lost %llu, corrupt %llu, unknown type %llu, foreign %llu, "
                    "reordered %llu | frames %llu | status %s%s%s\n",
                    t, lidar::toString(st.state), st.device.c_str(), d(st.packets, last.packets), d(st.points, last.points),
                    static_cast<unsigned long long>(st.lost), static_cast<unsigned long long>(st.corrupt),
                    static_cast<unsigned long long>(st.unknown_type), static_cast<unsigned long long>(st.foreign),
                    static_cast<unsigned long long>(st.reordered), static_cast<unsigned long long>(st.frames),
                    st.device_status.empty() ? "ok" : st.device_status.c_str(), st.last_drop.empty() ? "" : " | last drop: ",
                    st.last_drop.c_str());
      }
      std::fflush(stdout);
      last = st;
    });
    io.stop();
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "craneassist lidar-dump: %s\n", e.what());
    return 2;
  }
}

}  // namespace craneassist::server
