// One live LiDAR's link as the status message and health show it: a plain value, so that
// the backend interface needs nothing of the drivers.
#pragma once

#include <cstdint>
#include <string>

namespace craneassist::server {

struct LidarHealth {
  std::string name;           // its crane.json mount
  std::string state;          // searching | handshaking | connected | sampling
  double last_cloud = -1;     // service time of its last cloud; < 0: none yet
  std::uint64_t packets = 0, lost = 0, corrupt = 0, foreign = 0, reordered = 0;
  std::string device_status;  // the device's own word on itself ("" = all normal)
};

}  // namespace craneassist::server
