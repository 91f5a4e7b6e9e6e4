// `craneassist lidar-sim` and `craneassist lidar-dump`: a simulated Livox device on an
// address of its own, and what a device sends, printed for commissioning.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

namespace craneassist::server {

struct LidarSimOptions {
  std::string config_file;            // server.json: the crane, perception, the yard and start pose
  std::string mount;                  // crane.json lidar mount (empty: the first)
  std::string address = "127.0.0.2";  // the device's own address
  std::string broadcast_code = "0TFDG3U99101431";  // an Avia's
  std::string serial = "47MDL9T0020193";           // a Mid-360's (SDK 2: no broadcast; it answers detections)
  std::string discovery_host = "127.0.0.1";
  std::uint16_t discovery_port = 55000;
  double seconds = 0;                 // 0: until SIGINT or SIGTERM
};
int runLidarSimCommand(const LidarSimOptions& options);

struct LidarDumpOptions {
  std::string model = "avia";         // or "mid360" (the Livox SDK 2 protocol)
  std::string broadcast_code;         // avia: empty: the device at `device_ip`, else the first heard
  std::string serial;                 // mid360: the same
  std::string device_ip;
  std::string host_ip = "127.0.0.1";  // our address on the LiDAR's network
  std::string detection_target = "255.255.255.255";  // mid360: where detection goes without device_ip
  // Ours; unset: the model's (avia 55000, 55501, 56001; mid360 56000, 56101, 56301).
  std::optional<std::uint16_t> discovery_port, cmd_port, data_port;
  double seconds = 0;                 // 0: until SIGINT or SIGTERM
  bool json = false;                  // one JSON object a line instead of text
};
int runLidarDumpCommand(const LidarDumpOptions& options);

}  // namespace craneassist::server
