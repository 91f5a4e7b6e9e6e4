// `craneassist machine-sim`: the simulated machine (server/machine) on a CAN interface and
// on the LiDARs' network, so that `serve` on the crane backend runs against it on a desk:
// the plant behind the frame map's valve frames, its joint sensors and joysticks on the
// bus, and a Livox device for each `backend.crane_io.lidars` entry of the same server.json.
#pragma once

#include <string>

namespace craneassist::server {

struct MachineSimOptions {
  std::string config_file;                // server.json (the crane, its frame map, its LiDARs, the yard)
  std::string interface;                  // empty: the frame map's
  std::string scene_file;                 // empty: the config's sim.scene (open ground without one)
  std::string first_address = "127.0.0.2";  // devices found by broadcast code take this and the next addresses
  double seconds = 0;                     // 0: until SIGINT or SIGTERM
};
int runMachineSimCommand(const MachineSimOptions& options);

}  // namespace craneassist::server
