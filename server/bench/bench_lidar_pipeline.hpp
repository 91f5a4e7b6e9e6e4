#pragma once

#include <string>

#include "server/bench/harness.hpp"

namespace craneassist::bench {

// The crane backend on live LiDARs, end to end to the map: its CAN bus a socketpair whose
// far end is the simulated machine (server/machine), a Livox device per fitted Avia of
// `crane_file` over the yard `scene_file` on loopback, the backend's drivers and deskew on
// a LiDAR I/O thread, the perception worker on `perception_file`; the crane slews back and
// forth at 0.3 rad/s on the backend's valve commands for `seconds`. Reports the time from
// each frame's last packet to the published snapshot that holds it.
// The threads run at the service's SCHED_FIFO priorities (server.json), as in the service;
// the simulated machine (on another box in reality) at normal scheduling beside them.
struct ServicePriorities {
  int can = 0, lidar = 0, perception = 0;  // 0: normal scheduling
};
Report benchLidarToSnapshot(double seconds, const std::string& crane_file, const std::string& perception_file,
                            const std::string& can_file, const std::string& scene_file, ServicePriorities priorities);

}  // namespace craneassist::bench
