// The simulated world's true geometry: a ground plane, boxes and vertical cylinders.
//
// This is the ground truth the simulated LiDAR sees and against which scenario results
// (`min_clearance`, `collided`) are measured; it is never what the controller plans on
// (that is the EDF built from point clouds). Obstacles may appear during a run: one with
// `appear_at > t` does not exist at scenario time t.
//
// All lengths in metres, angles in radians, times in seconds, world frame z up.
#pragma once

#include <Eigen/Core>
#include <nlohmann/json_fwd.hpp>

#include <stdexcept>
#include <string>
#include <vector>

namespace craneassist::perception {

// A solid box; `size` holds the full edge lengths along its own axes, which are the
// world axes turned by `yaw` about world z.
struct Box {
  Eigen::Vector3d center;
  Eigen::Vector3d size;
  double yaw = 0;
  double appear_at = 0;
};

// A solid vertical cylinder standing on `base`, the centre of its bottom disc.
struct Cylinder {
  Eigen::Vector3d base;
  double radius;
  double height;
  double appear_at = 0;
};

// The ground is the half-space z <= ground_z; it exists at all times.
struct Scene {
  double ground_z = 0;
  std::vector<Box> boxes;
  std::vector<Cylinder> cylinders;
};

// A scene description that does not follow the format; what() names the field path
// and the problem, e.g. "scene.boxes[1].size[2]: must be > 0".
class SceneError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Parses {"ground_z", "boxes": [{"center","size","yaw","appear_at"}],
// "cylinders": [{"base","radius","height","appear_at"}]}. Unknown keys are refused;
// ground_z, yaw and appear_at default to 0, boxes and cylinders to none. `path` is the
// name of `j` in error messages.
Scene parseScene(const nlohmann::json& j, const std::string& path = "scene");

// The inverse of parseScene: parseScene(toJson(s)) reproduces s exactly.
nlohmann::json toJson(const Scene& scene);

// Signed distances: positive outside, negative inside, zero on the surface. Each one
// is the exact Euclidean distance to the surface (inside: to the nearest surface point),
// so |gradient| = 1 almost everywhere and a sphere of that radius touches the solid.
double distanceToGround(const Scene& scene, const Eigen::Vector3d& p);
double distanceToBox(const Box& box, const Eigen::Vector3d& p);
double distanceToCylinder(const Cylinder& cylinder, const Eigen::Vector3d& p);

// Values of ObstacleDistance::kind.
namespace obstacle_kind {
inline constexpr int ground = 0;
inline constexpr int box = 1;
inline constexpr int cylinder = 2;
}  // namespace obstacle_kind

// `index` is the position in Scene::boxes or Scene::cylinders, -1 for the ground.
struct ObstacleDistance {
  double distance;
  int kind;
  int index;
};

// The nearest of the ground and the obstacles that exist at time t (appear_at <= t).
// On a tie the ground wins, then the lower kind, then the lower index.
ObstacleDistance distanceToScene(const Scene& scene, const Eigen::Vector3d& p, double t);

// First point where the ray origin + s * dir, 0 <= s <= max_range, meets the ground or
// an obstacle that exists at time t. `dir` should be a unit vector (it is normalised
// here, so hit_range is always a Euclidean distance); a zero `dir` never hits. An
// origin inside a solid hits at range 0. Returns false, leaving hit_range untouched,
// when nothing is hit.
bool rayCast(const Scene& scene, const Eigen::Vector3d& origin, const Eigen::Vector3d& dir,
             double max_range, double t, double& hit_range);

}  // namespace craneassist::perception
