// `craneassist edf`: builds the distance field from a list of occupied points through the
// same code the server uses and prints one distance a line for each query point.
#pragma once

#include <optional>
#include <string>
#include <vector>

namespace craneassist::server {

struct EdfCommand {
  std::string occupied_file;            // x y z per line, or .pcd
  double resolution = 0.1;              // m
  double max_distance = 3.0;            // m
  std::string query_file;               // x y z per line; empty: print a summary instead
  std::vector<double> bounds;           // xmin ymin zmin xmax ymax zmax, or empty
};

// Returns the process exit code; output on stdout, errors as exceptions.
int runEdfCommand(const EdfCommand& command);

}  // namespace craneassist::server
