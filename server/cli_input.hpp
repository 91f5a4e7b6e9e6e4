// Input of the command-line subcommands: number lists typed by a person, scene files.
// Errors are std::invalid_argument naming the option or the file.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "perception/scene.hpp"

namespace craneassist::server {

// Exactly `expected` finite numbers separated by spaces ("--start: 'x' is not a number").
std::vector<double> parseNumbers(const std::string& text, std::size_t expected, const std::string& what);

// A scene file (ground_z, boxes, cylinders), its errors prefixed with its path.
perception::Scene loadSceneFile(const std::string& path);

}  // namespace craneassist::server
