#include "control/crane/collision_spheres.hpp"

namespace craneassist::crane {

void validateSphereCapacity(const CraneModel& m) {
  const auto check = [](int count, const char* what) {
    if (count > kMaxSpheresPerLink) {
      throw ConfigError(std::string("crane.collision: ") + what + " needs " + std::to_string(count) +
                        " spheres, more than the " + std::to_string(kMaxSpheresPerLink) +
                        " supported; increase the spacing");
    }
  };
  check(boomSphereCount(m), "the boom");
  check(armSphereCount(m) + telescopeSphereCount(m, m.limits[kTelescope].max), "the arm at full extension");
  check(static_cast<int>(m.collision.gripper.size()), "the gripper");
}

}  // namespace craneassist::crane
