// Scene geometry against independent computations: hand-worked points, dense sampling
// of the true surfaces, and ray hits worked out on paper.
#include "perception/scene.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <random>

namespace craneassist::perception {
namespace {

using Eigen::Vector3d;
using nlohmann::json;

constexpr double kTol = 1e-12;
const double kSqrt2 = std::sqrt(2.0);

// The world position of a point given in a box's own frame, rotated forwards here
// (the code under test rotates world points backwards).
Vector3d boxToWorld(const Box& box, const Vector3d& local) {
  const double c = std::cos(box.yaw), s = std::sin(box.yaw);
  return box.center + Vector3d(c * local.x() - s * local.y(), s * local.x() + c * local.y(),
                               local.z());
}

// Samples of the box surface on a grid of spacing at most `h` on every face.
std::vector<Vector3d> sampleBoxSurface(const Box& box, double h) {
  std::vector<Vector3d> samples;
  const Vector3d half = 0.5 * box.size;
  for (int axis = 0; axis < 3; ++axis) {
    const int u = (axis + 1) % 3, v = (axis + 2) % 3;
    const int nu = static_cast<int>(std::ceil(box.size[u] / h));
    const int nv = static_cast<int>(std::ceil(box.size[v] / h));
    for (double side : {-1.0, 1.0})
      for (int i = 0; i <= nu; ++i)
        for (int j = 0; j <= nv; ++j) {
          Vector3d local;
          local[axis] = side * half[axis];
          local[u] = -half[u] + box.size[u] * i / nu;
          local[v] = -half[v] + box.size[v] * j / nv;
          samples.push_back(boxToWorld(box, local));
        }
  }
  return samples;
}

// Samples of the cylinder surface: side wall and both discs, rims included.
std::vector<Vector3d> sampleCylinderSurface(const Cylinder& c, int n_angle, int n_height,
                                            int n_radius) {
  std::vector<Vector3d> samples;
  for (int a = 0; a < n_angle; ++a) {
    const double angle = 2 * M_PI * a / n_angle;
    const Vector3d dir(std::cos(angle), std::sin(angle), 0);
    for (int k = 0; k <= n_height; ++k)
      samples.push_back(c.base + c.radius * dir + Vector3d(0, 0, c.height * k / n_height));
    for (int r = 0; r <= n_radius; ++r)
      for (double z : {0.0, c.height})
        samples.push_back(c.base + c.radius * r / n_radius * dir + Vector3d(0, 0, z));
  }
  return samples;
}

// A query point and whether it lies inside the solid, as the test itself knows it.
struct Probe {
  Vector3d p;
  bool inside;
};

// The nearest surface sample lies at most `sampling_error` farther than the true
// nearest surface point, and never nearer; its sign comes from the probe.
template <class SignedDistance>
void expectMatchesSampledSurface(const std::vector<Probe>& probes,
                                 const std::vector<Vector3d>& samples, double sampling_error,
                                 SignedDistance signedDistance) {
  int inside = 0;
  for (const Probe& probe : probes) {
    double nearest = INFINITY;
    for (const Vector3d& s : samples) nearest = std::min(nearest, (probe.p - s).norm());
    const double got = signedDistance(probe.p);
    EXPECT_LE(std::abs(got), nearest + 1e-12) << "at " << probe.p.transpose();
    EXPECT_NEAR(got, probe.inside ? -nearest : nearest, sampling_error)
        << "at " << probe.p.transpose();
    inside += probe.inside;
  }
  EXPECT_GT(inside, 3);  // the inside branch was exercised too
}

TEST(BoxDistance, MatchesHandWorkedPointsOnFaceEdgeCornerAndInside) {
  const Box box{Vector3d(1, 2, 3), Vector3d(2, 4, 6)};  // half extents 1, 2, 3
  EXPECT_NEAR(distanceToBox(box, Vector3d(1 + 3, 2, 3)), 2.0, kTol);           // face
  EXPECT_NEAR(distanceToBox(box, Vector3d(1, 2, 3 - 3.5)), 0.5, kTol);         // bottom face
  EXPECT_NEAR(distanceToBox(box, Vector3d(1 + 2, 2 + 3, 3)), kSqrt2, kTol);    // edge
  EXPECT_NEAR(distanceToBox(box, Vector3d(2 + 1, 4 + 2, 6 + 2)), 3.0, kTol);   // corner: 1,2,2
  EXPECT_NEAR(distanceToBox(box, Vector3d(1 + 1, 2, 3)), 0.0, kTol);           // on a face
  EXPECT_NEAR(distanceToBox(box, Vector3d(1, 2, 3)), -1.0, kTol);              // centre
  EXPECT_NEAR(distanceToBox(box, Vector3d(1.5, 2, 3)), -0.5, kTol);            // near +x face
  EXPECT_NEAR(distanceToBox(box, Vector3d(1, 2, 5.8)), -0.2, kTol);            // near top
}

TEST(BoxDistance, FollowsTheYawAboutWorldZ) {
  // Turned by 90 degrees, the 2 x 4 footprint becomes 4 x 2 in world axes.
  const Box turned{Vector3d::Zero(), Vector3d(2, 4, 2), M_PI / 2};
  EXPECT_NEAR(distanceToBox(turned, Vector3d(3, 0, 0)), 1.0, kTol);
  EXPECT_NEAR(distanceToBox(turned, Vector3d(0, 2, 0)), 1.0, kTol);
  // Turned by 45 degrees, a unit-half-extent cube has its vertical edge at x = sqrt 2.
  const Box diamond{Vector3d::Zero(), Vector3d(2, 2, 2), M_PI / 4};
  EXPECT_NEAR(distanceToBox(diamond, Vector3d(3, 0, 0)), 3 - kSqrt2, kTol);
  EXPECT_NEAR(distanceToBox(diamond, Vector3d(1, 1, 0)), kSqrt2 - 1, kTol);  // face normal
}

TEST(BoxDistance, EqualsDistanceToDenselySampledSurfaceOfAYawedBox) {
  const Box box{Vector3d(0.5, -0.3, 1.2), Vector3d(1.0, 0.6, 0.4), 0.7};
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<Probe> probes;
  for (int n = 0; n < 100; ++n) {
    // Drawn in the box frame, where inside is plain to see, then placed in the world.
    const Vector3d local = Vector3d(u(rng), u(rng), u(rng)).cwiseProduct(box.size);
    probes.push_back({boxToWorld(box, local), (local.cwiseAbs() - 0.5 * box.size).maxCoeff() < 0});
  }
  const double h = 0.01;  // grid spacing: a face point is within h / sqrt 2 of a sample
  expectMatchesSampledSurface(probes, sampleBoxSurface(box, h), h / kSqrt2 + 1e-12,
                              [&](const Vector3d& p) { return distanceToBox(box, p); });
}

TEST(CylinderDistance, MatchesHandWorkedPointsOnSideTopRimAndInside) {
  const Cylinder c{Vector3d(1, 2, 0.5), 0.5, 2.0};  // occupies z in [0.5, 2.5]
  EXPECT_NEAR(distanceToCylinder(c, Vector3d(1 + 1.5, 2, 1.5)), 1.0, kTol);        // side
  EXPECT_NEAR(distanceToCylinder(c, Vector3d(1, 2 - 0.8, 2.0)), 0.3, kTol);        // side
  EXPECT_NEAR(distanceToCylinder(c, Vector3d(1.2, 2, 3.5)), 1.0, kTol);            // top
  EXPECT_NEAR(distanceToCylinder(c, Vector3d(1, 2.1, 0.0)), 0.5, kTol);            // bottom
  EXPECT_NEAR(distanceToCylinder(c, Vector3d(1 + 0.8, 2, 2.5 + 0.4)), 0.5, kTol);  // rim 0.3,0.4
  EXPECT_NEAR(distanceToCylinder(c, Vector3d(1, 2, 1.5)), -0.5, kTol);             // axis
  EXPECT_NEAR(distanceToCylinder(c, Vector3d(1, 2, 2.4)), -0.1, kTol);             // under top
  EXPECT_NEAR(distanceToCylinder(c, Vector3d(1.45, 2, 1.5)), -0.05, kTol);         // by wall
}

TEST(CylinderDistance, EqualsDistanceToDenselySampledSurface) {
  const Cylinder c{Vector3d(-0.4, 0.7, 0.2), 0.3, 0.8};
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<Probe> probes;
  for (int n = 0; n < 100; ++n) {
    const Vector3d d(2 * c.radius * u(rng), 2 * c.radius * u(rng), c.height * (0.5 + u(rng)));
    probes.push_back({c.base + d, d.head<2>().norm() < c.radius && d.z() > 0 && d.z() < c.height});
  }
  // Grid cells: arc x height on the wall, radial step x arc on the discs.
  const int n_angle = 360, n_height = 160, n_radius = 60;
  const double arc = 2 * M_PI * c.radius / n_angle;
  const double sampling_error =
      0.5 * std::max(std::hypot(arc, c.height / n_height), std::hypot(arc, c.radius / n_radius));
  expectMatchesSampledSurface(probes, sampleCylinderSurface(c, n_angle, n_height, n_radius),
                              sampling_error + 1e-12,
                              [&](const Vector3d& p) { return distanceToCylinder(c, p); });
}

Scene twoObstacleScene() {
  Scene scene;
  scene.ground_z = -0.5;
  scene.boxes.push_back(Box{Vector3d(5, 0, 1), Vector3d(2, 2, 2)});                 // x 4..6
  scene.cylinders.push_back(Cylinder{Vector3d(0, 5, 0), 1.0, 2.0, /*appear_at=*/3.0});
  return scene;
}

void expectNearest(const ObstacleDistance& got, double distance, int kind, int index) {
  EXPECT_NEAR(got.distance, distance, kTol);
  EXPECT_EQ(got.kind, kind);
  EXPECT_EQ(got.index, index);
}

TEST(SceneDistance, IsTheNearestOfGroundAndExistingObstacles) {
  const Scene scene = twoObstacleScene();
  EXPECT_NEAR(distanceToGround(scene, Vector3d(7, 7, 1.5)), 2.0, kTol);
  expectNearest(distanceToScene(scene, Vector3d(3.5, 0, 1), 10), 0.5, obstacle_kind::box, 0);
  expectNearest(distanceToScene(scene, Vector3d(0, 3.7, 1), 10), 0.3, obstacle_kind::cylinder, 0);
  expectNearest(distanceToScene(scene, Vector3d(-3, -3, 0), 10), 0.5, obstacle_kind::ground, -1);
}

TEST(SceneDistance, IgnoresObstaclesThatHaveNotAppearedYet) {
  const Scene scene = twoObstacleScene();  // the cylinder appears at t = 3
  const Vector3d p(0, 3.7, 1);
  expectNearest(distanceToScene(scene, p, 2.999), 1.5, obstacle_kind::ground, -1);
  expectNearest(distanceToScene(scene, p, 3.0), 0.3, obstacle_kind::cylinder, 0);
}

// The hit range, NaN for no hit.
double cast(const Scene& scene, const Vector3d& origin, const Vector3d& dir, double t = 0) {
  double range = NAN;
  return rayCast(scene, origin, dir, /*max_range=*/100, t, range) ? range : NAN;
}

TEST(RayCast, HitsTheGroundStraightDownAndObliquely) {
  Scene scene;
  scene.ground_z = 0.5;
  EXPECT_NEAR(cast(scene, Vector3d(1, 2, 10.5), Vector3d(0, 0, -1)), 10.0, kTol);
  EXPECT_NEAR(cast(scene, Vector3d(0, 0, 2.5), Vector3d(1, 0, -1).normalized()), 2 * kSqrt2, kTol);
  EXPECT_TRUE(std::isnan(cast(scene, Vector3d(0, 0, 2), Vector3d(1, 0, 0))));
  EXPECT_TRUE(std::isnan(cast(scene, Vector3d(0, 0, 2), Vector3d(0, 0.6, 0.8))));
}

TEST(RayCast, ReportsNoHitBeyondMaxRangeAndLeavesTheRangeUntouched) {
  Scene scene;  // ground at 0, 10 m below the origin
  double range = -7;
  EXPECT_FALSE(rayCast(scene, Vector3d(0, 0, 10), Vector3d(0, 0, -1), 9.99, 0, range));
  EXPECT_EQ(range, -7);
  EXPECT_TRUE(rayCast(scene, Vector3d(0, 0, 10), Vector3d(0, 0, -1), 10.0, 0, range));
  EXPECT_NEAR(range, 10.0, kTol);
}

TEST(RayCast, HitsTheNearFaceOfAnAxisAlignedBox) {
  Scene scene;
  scene.boxes.push_back(Box{Vector3d(5, 0, 1), Vector3d(2, 2, 2)});
  EXPECT_NEAR(cast(scene, Vector3d(0, 0, 1), Vector3d(1, 0, 0)), 4.0, kTol);
  EXPECT_NEAR(cast(scene, Vector3d(5, 0, 10), Vector3d(0, 0, -1)), 8.0, kTol);
  // A ray passing 1 cm beside the box runs on parallel to the ground: no hit.
  EXPECT_TRUE(std::isnan(cast(scene, Vector3d(0, 1.01, 1), Vector3d(1, 0, 0))));
  // A ray pointing away from the box does not see it behind its origin.
  EXPECT_TRUE(std::isnan(cast(scene, Vector3d(0, 0, 1), Vector3d(-1, 0, 0))));
}

TEST(RayCast, HitsAYawedBoxOnItsTurnedFaces) {
  // Cube of half extent 1 turned by 45 degrees: its footprint is |dx| + |dy| <= sqrt 2.
  Scene scene;
  scene.boxes.push_back(Box{Vector3d(5, 0, 1), Vector3d(2, 2, 2), M_PI / 4});
  EXPECT_NEAR(cast(scene, Vector3d(0, 0, 1), Vector3d(1, 0, 0)), 5 - kSqrt2, kTol);
  EXPECT_NEAR(cast(scene, Vector3d(0, 0.5, 1), Vector3d(1, 0, 0)), 5 - (kSqrt2 - 0.5), kTol);
  // At y = 1.2 the unturned box (|dy| <= 1) would be missed; the turned one is hit
  // close to its vertical edge.
  EXPECT_NEAR(cast(scene, Vector3d(0, 1.2, 1), Vector3d(1, 0, 0)), 5 - (kSqrt2 - 1.2), kTol);
  EXPECT_TRUE(std::isnan(cast(scene, Vector3d(0, 1.5, 1), Vector3d(1, 0, 0))));

  // A 4 x 1 slab tells the sense of the yaw apart. The ray y = 0.5 enters through a
  // long face, where |-sin(yaw) dx + cos(yaw) 0.5| = 0.5: turned by +30 degrees at
  // dx = cos30 - 1, turned by -30 degrees (the other long face) at dx = -(1 + cos30).
  Scene slab;
  slab.boxes.push_back(Box{Vector3d(5, 0, 1), Vector3d(4, 1, 2), M_PI / 6});
  const double cos30 = std::sqrt(3.0) / 2;
  EXPECT_NEAR(cast(slab, Vector3d(0, 0.5, 1), Vector3d(1, 0, 0)), 4 + cos30, kTol);
  slab.boxes[0].yaw = -M_PI / 6;
  EXPECT_NEAR(cast(slab, Vector3d(0, 0.5, 1), Vector3d(1, 0, 0)), 4 - cos30, kTol);
}

TEST(RayCast, HitsACylinderOnItsSideAndTopAndMissesAboveIt) {
  Scene scene;
  scene.ground_z = -1;
  scene.cylinders.push_back(Cylinder{Vector3d(5, 0, 0), 1.0, 2.0});
  EXPECT_NEAR(cast(scene, Vector3d(0, 0, 1), Vector3d(1, 0, 0)), 4.0, kTol);
  // Off-centre by 0.6: the wall is met at x = 5 - sqrt(1 - 0.36) = 4.2.
  EXPECT_NEAR(cast(scene, Vector3d(0, 0.6, 1), Vector3d(1, 0, 0)), 4.2, kTol);
  EXPECT_NEAR(cast(scene, Vector3d(5.3, 0.2, 10), Vector3d(0, 0, -1)), 8.0, kTol);
  EXPECT_TRUE(std::isnan(cast(scene, Vector3d(0, 0, 2.01), Vector3d(1, 0, 0))));
  // Diagonally down onto the top disc: from (2, 0, 5) along (1, 0, -1) reaches z = 2 at x = 5.
  EXPECT_NEAR(cast(scene, Vector3d(2, 0, 5), Vector3d(1, 0, -1).normalized()), 3 * kSqrt2, kTol);
}

TEST(RayCast, IgnoresObstaclesThatHaveNotAppearedYet) {
  Scene scene;
  scene.boxes.push_back(Box{Vector3d(5, 0, 1), Vector3d(2, 2, 2), 0, /*appear_at=*/5.0});
  scene.cylinders.push_back(Cylinder{Vector3d(0, 0, 0), 0.5, 3.0, /*appear_at=*/2.0});
  const Vector3d down(0, 0, -1);
  EXPECT_NEAR(cast(scene, Vector3d(5, 0, 10), down, 4.9), 10.0, kTol);  // ground
  EXPECT_NEAR(cast(scene, Vector3d(5, 0, 10), down, 5.0), 8.0, kTol);
  EXPECT_NEAR(cast(scene, Vector3d(0, 0, 10), down, 1.0), 10.0, kTol);
  EXPECT_NEAR(cast(scene, Vector3d(0, 0, 10), down, 2.0), 7.0, kTol);
}

TEST(RayCast, ReturnsTheNearestOfSeveralHitsAndZeroFromInsideASolid) {
  Scene scene;
  scene.boxes.push_back(Box{Vector3d(8, 0, 1), Vector3d(2, 2, 2)});
  scene.cylinders.push_back(Cylinder{Vector3d(4, 0, 0), 0.5, 2.0});
  EXPECT_NEAR(cast(scene, Vector3d(0, 0, 1), Vector3d(1, 0, 0)), 3.5, kTol);
  EXPECT_NEAR(cast(scene, Vector3d(8, 0, 1), Vector3d(1, 0, 0)), 0.0, kTol);
  EXPECT_NEAR(cast(scene, Vector3d(4, 0, 1), Vector3d(1, 0, 0)), 0.0, kTol);
  EXPECT_NEAR(cast(scene, Vector3d(0, 0, -1), Vector3d(1, 0, 0)), 0.0, kTol);
}

TEST(RayCast, NormalisesTheDirectionSoRangesAreMetres) {
  Scene scene;
  EXPECT_NEAR(cast(scene, Vector3d(0, 0, 3), Vector3d(0, 0, -7)), 3.0, kTol);
  EXPECT_TRUE(std::isnan(cast(scene, Vector3d(0, 0, 3), Vector3d::Zero())));
}

TEST(RayCast, HitPointsLieOnTheSurfaceAndTheRayBeforeThemIsFree) {
  // Random rays through a cluttered scene, checked against the distance functions.
  Scene scene;
  scene.boxes.push_back(Box{Vector3d(3, 1, 1), Vector3d(1, 2, 2), 0.4});
  scene.boxes.push_back(Box{Vector3d(-2, 3, 0.5), Vector3d(3, 0.5, 1), -1.1});
  scene.cylinders.push_back(Cylinder{Vector3d(0, -3, 0), 0.4, 4});
  scene.cylinders.push_back(Cylinder{Vector3d(-3, -1, 1), 1.0, 0.5});
  std::mt19937 rng(3);
  std::normal_distribution<double> gauss;
  const Vector3d origin(0, 0, 2.5);
  int hits = 0;
  for (int n = 0; n < 500; ++n) {
    const Vector3d dir = Vector3d(gauss(rng), gauss(rng), gauss(rng)).normalized();
    double range = 0;
    const bool hit = rayCast(scene, origin, dir, 20, 0, range);
    const double free_length = hit ? range : 20;
    if (hit) {
      ++hits;
      EXPECT_NEAR(distanceToScene(scene, origin + range * dir, 0).distance, 0, 1e-9);
    }
    for (double s = 0; s < free_length; s += 0.01)
      ASSERT_GT(distanceToScene(scene, origin + s * dir, 0).distance, -1e-9)
          << "ray " << dir.transpose() << " enters a solid at " << s << " before its hit";
  }
  EXPECT_GT(hits, 200);  // every ray more than 7 degrees below horizontal hits the ground
}

TEST(SceneParsing, ReadsAllFieldsFillsDefaultsAndRoundTrips) {
  const json j = json::parse(R"({"ground_z": -0.25,
    "boxes": [{"center": [4, 1, 1], "size": [0.6, 0.6, 2.0], "yaw": 0.3, "appear_at": 2.5},
              {"center": [0, 0, 0], "size": [1, 2, 3]}],
    "cylinders": [{"base": [3, -2, 0], "radius": 0.2, "height": 6.0}]})");
  const Scene scene = parseScene(j);
  ASSERT_EQ(scene.boxes.size(), 2u);
  ASSERT_EQ(scene.cylinders.size(), 1u);
  EXPECT_EQ(scene.boxes[0].center, Vector3d(4, 1, 1));
  EXPECT_EQ(scene.boxes[1].size, Vector3d(1, 2, 3));
  EXPECT_EQ(scene.cylinders[0].base, Vector3d(3, -2, 0));
  EXPECT_EQ(scene.cylinders[0].radius, 0.2);
  EXPECT_EQ(scene.cylinders[0].height, 6.0);
  // Everything else, defaults written out, compared through toJson.
  EXPECT_EQ(toJson(scene), json::parse(R"({"ground_z": -0.25,
    "boxes": [{"center": [4, 1, 1], "size": [0.6, 0.6, 2.0], "yaw": 0.3, "appear_at": 2.5},
              {"center": [0, 0, 0], "size": [1, 2, 3], "yaw": 0, "appear_at": 0}],
    "cylinders": [{"base": [3, -2, 0], "radius": 0.2, "height": 6.0, "appear_at": 0}]})"));
  EXPECT_EQ(toJson(parseScene(toJson(scene))), toJson(scene));
  EXPECT_EQ(toJson(parseScene(json::object())),
            json::parse(R"({"ground_z": 0, "boxes": [], "cylinders": []})"));
}

std::string sceneError(const json& j, const std::string& path = "scene") {
  try {
    parseScene(j, path);
  } catch (const SceneError& e) {
    return e.what();
  }
  return "no error";
}

TEST(SceneParsing, RefusesBadInputNamingTheFieldPath) {
  const json box = {{"center", {0, 0, 0}}, {"size", {1, 1, 1}}};
  const json cylinder = {{"base", {0, 0, 0}}, {"radius", 1}, {"height", 1}};
  const auto with = [](json j, const char* key, const json& value) {
    j[key] = value;
    return j;
  };
  EXPECT_EQ(sceneError({{"boxes", {box, with(box, "size", {1, 1, 0})}}}),
            "scene.boxes[1].size[2]: must be > 0");
  EXPECT_EQ(sceneError({{"boxes", {with(box, "center", {1, 2})}}}),
            "scene.boxes[0].center: expected an array of 3 numbers, got an array of 2");
  EXPECT_EQ(sceneError({{"boxes", {{{"size", {1, 1, 1}}}}}}),
            "scene.boxes[0].center: required field is missing");
  EXPECT_EQ(sceneError({{"boxes", {with(box, "colour", "red")}}}),
            "unknown field 'colour' in scene.boxes[0] (allowed: center, size, yaw, appear_at)");
  EXPECT_EQ(sceneError({{"groundz", 0}}),
            "unknown field 'groundz' in scene (allowed: ground_z, boxes, cylinders)");
  EXPECT_EQ(sceneError({{"cylinders", {with(cylinder, "radius", "wide")}}}),
            "scene.cylinders[0].radius: expected a number, got string");
  EXPECT_EQ(sceneError({{"cylinders", {cylinder, with(cylinder, "appear_at", -1)}}}),
            "scene.cylinders[1].appear_at: must be >= 0");
  EXPECT_EQ(sceneError({{"cylinders", json::object()}}),
            "scene.cylinders: expected an array, got object");
  EXPECT_EQ(sceneError({{"ground_z", INFINITY}}), "scene.ground_z: must be a finite number");
  EXPECT_EQ(sceneError({{"ground_z", true}}), "scene.ground_z: expected a number, got boolean");
  EXPECT_EQ(sceneError(json::array(), "world"), "world: expected an object, got array");
}

}  // namespace
}  // namespace craneassist::perception
