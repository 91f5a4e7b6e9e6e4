// server.json "recording": what `serve --record DIR` records and how its files rotate
// (recording.hpp; the folder itself comes from the command line), and what recording costs.
#pragma once

#include <cstdint>

namespace craneassist::server {

struct RecordingConfig {
  double max_file_mib = 256;    // a new file past this size
  int max_files = 16;           // files kept in the folder, the oldest deleted (0: keep all)
  double cloud_hz = 1;          // /lidar/points, at most (0: none)
  int cloud_max_points = 5000;  // per message, evenly thinned
  double edf_hz = 0.5;          // /edf_slice, at most (0: none)
  double edf_z = 1.0;           // m, the slice's height
};

// What recording costs the threads that feed it: the encoding and the hand-over, per call.
struct RecordingCost {
  std::uint64_t calls = 0;
  double us_total = 0, us_max = 0;
  double meanUs() const { return calls ? us_total / static_cast<double>(calls) : 0; }
};
struct RecordingCosts {
  RecordingCost status;   // status + joint state, every cycle (network thread)
  RecordingCost message;  // an event, horizon or reference (network thread)
  RecordingCost command;  // a command with its answer (network thread)
  RecordingCost clouds;   // a perception step's clouds, when due (perception thread: thinning and the hand-over)
  RecordingCost slice;    // a distance-field slice, when due (network thread: the hand-over only)
  RecordingCost encode;   // a slice's or a cloud's encoding (the recording's encoder thread)
  std::uint64_t encode_dropped = 0;  // slices and clouds dropped, the encoder being behind
};

// server.json "foxglove": the live Foxglove WebSocket (`/foxglove`, net/foxglove_hub.hpp).
struct FoxgloveConfig {
  bool enabled = true;
  int max_sessions = 8;         // Foxglove connections at once (each also takes a viewer slot)
  double cloud_hz = 1;          // /lidar/points, at most (0: not offered)
  int cloud_max_points = 5000;  // per message, evenly thinned
  double edf_hz = 0.5;          // /edf_slice, at most (0: not offered)
  double edf_z = 1.0;           // m, the slice's height
};

}  // namespace craneassist::server
