#include "control/crane/actuator.hpp"

#include <algorithm>
#include <cmath>

namespace craneassist::crane {

namespace {

// Piecewise-linear interpolation on a strictly increasing table; `inverse` swaps columns.
double interpolate(const std::vector<std::array<double, 2>>& table, double x, bool inverse) {
  const int in = inverse ? 1 : 0, out = inverse ? 0 : 1;
  x = std::clamp(x, 0.0, 1.0);
  for (size_t i = 1; i < table.size(); ++i) {
    if (x <= table[i][in]) {
      const double t = (x - table[i - 1][in]) / (table[i][in] - table[i - 1][in]);
      return table[i - 1][out] + t * (table[i][out] - table[i - 1][out]);
    }
  }
  return table.back()[out];
}

}  // namespace

double valveToVelocity(const ValveCurve& valve, double command, double gain_scale, double extra_deadband) {
  if (!std::isfinite(command)) return 0.0;
  const double magnitude = std::min(std::abs(command), 1.0);
  const double deadband = std::min(valve.deadband + extra_deadband, 0.95);
  if (magnitude <= deadband) return 0.0;
  const double stroke = (magnitude - deadband) / (1.0 - deadband);
  const double fraction = interpolate(valve.curve, stroke, false);
  const double full = command > 0 ? valve.full_velocity_positive : valve.full_velocity_negative;
  return std::copysign(fraction * full * gain_scale, command);
}

double velocityToValve(const ValveCurve& valve, double velocity) {
  if (!std::isfinite(velocity) || velocity == 0.0) return 0.0;
  const double full = velocity > 0 ? valve.full_velocity_positive : valve.full_velocity_negative;
  const double fraction = std::min(std::abs(velocity) / full, 1.0);
  const double stroke = interpolate(valve.curve, fraction, true);
  return std::copysign(valve.deadband + stroke * (1.0 - valve.deadband), velocity);
}

}  // namespace craneassist::crane
