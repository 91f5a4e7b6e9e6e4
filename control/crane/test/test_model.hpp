// The default crane of deploy/config/crane.json, loaded once for the tests.
#pragma once

#include <random>

#include "control/crane/parameters.hpp"

namespace craneassist::crane::test {

inline const CraneModel& defaultCrane() {
  static const CraneModel model = loadCraneModel(std::string(CRANEASSIST_SOURCE_DIR) + "/deploy/config/crane.json");
  return model;
}

// A configuration drawn uniformly inside the joint limits (sway within +-0.4 rad).
inline JointVectorD randomConfiguration(const CraneModel& m, std::mt19937& rng) {
  JointVectorD q;
  for (int i = 0; i < kActuated; ++i) {
    q[i] = std::uniform_real_distribution<double>(m.limits[i].min, m.limits[i].max)(rng);
  }
  for (int i = kActuated; i < kJoints; ++i) q[i] = std::uniform_real_distribution<double>(-0.4, 0.4)(rng);
  return q;
}

inline JointVectorD randomVelocity(std::mt19937& rng, double scale = 0.5) {
  JointVectorD v;
  for (int i = 0; i < kJoints; ++i) v[i] = std::uniform_real_distribution<double>(-scale, scale)(rng);
  return v;
}

}  // namespace craneassist::crane::test
