// A small SVG line plot for scenario results (`craneassist scenario --plot FILE.svg`):
// stacked panels sharing the time axis, as in the paper's figures (sway angles, per-link
// clearance), so that a person can look instead of read.
#pragma once

#include <string>
#include <vector>

namespace craneassist::sim {

struct PlotSeries {
  std::string label;
  std::string colour;         // CSS colour
  std::vector<double> values; // one per time sample
};

struct PlotPanel {
  std::string title, unit;
  std::vector<PlotSeries> series;
};

// Writes the panels over the common `time` axis; throws std::runtime_error if the file
// cannot be written.
void writeSvgPlot(const std::string& path, const std::string& title, const std::vector<double>& time,
                  const std::vector<PlotPanel>& panels);

}  // namespace craneassist::sim
