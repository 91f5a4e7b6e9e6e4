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

double nearestSample(const std::vector<Vector3d>& samples, const Vector3d& p) {
  double best = INFINITY;
  for (const Vector3d& s : samples) best = std::min(best, (p - s).norm());
  return best;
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
  const double h = 0.01;
  const auto samples = sampleBoxSurface(box, h);
  // The nearest sample lies at most half a grid diagonal beyond the true nearest point.
  const double sampling_error = h / kSqrt2 + 1e-12;
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int inside = 0;
  for (int n = 0; n < 100; ++n) {
    const Vector3d p = box.center + Vector3d(u(rng), u(rng), u(rng)).cwiseProduct(box.size);
    // Inside or not, decided in the box frame by the test's own rotation.
    const double c = std::cos(box.yaw), s = std::sin(box.yaw);
    const Vector3d d = p - box.center;
    const Vector3d local(c * d.x() + s * d.y(), -s * d.x() + c * d.y(), d.z());
    const bool is_inside = (local.cwiseAbs() - 0.5 * box.size).maxCoeff() < 0;
    inside += is_inside;
    const double unsigned_distance = nearestSample(samples, p);
    const double expected = is_inside ? -unsigned_distance : unsigned_distance;
    const double got = distanceToBox(box, p);
    EXPECT_LE(std::abs(got), unsigned_distance + 1e-12) << "at " << p.transpose();
    EXPECT_NEAR(got, expected, sampling_error) << "at " << p.transpose();
  }
  EXPECT_GT(inside, 3);  // the sample exercised the inside branch too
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
  const int n_angle = 360, n_height = 160, n_radius = 60;
  const auto samples = sampleCylinderSurface(c, n_angle, n_height, n_radius);
  const double arc = 2 * M_PI * c.radius / n_angle;
  const double sampling_error =
      0.5 * std::max(std::hypot(arc, c.height / n_height), std::hypot(arc, c.radius / n_radius)) +
      1e-12;
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int inside = 0;
  for (int n = 0; n < 100; ++n) {
    const Vector3d p = c.base + Vector3d(2 * c.radius * u(rng), 2 * c.radius * u(rng),
                                         0.5 * c.height + c.height * u(rng));
    const Vector3d d = p - c.base;
    const bool is_inside = d.head<2>().norm() < c.radius && d.z() > 0 && d.z() < c.height;
    inside += is_inside;
    const double unsigned_distance = nearestSample(samples, p);
    const double got = distanceToCylinder(c, p);
    EXPECT_LE(std::abs(got), unsigned_distance + 1e-12) << "at " << p.transpose();
    EXPECT_NEAR(got, is_inside ? -unsigned_distance : unsigned_distance, sampling_error)
        << "at " << p.transpose();
  }
  EXPECT_GT(inside, 3);
}

Scene twoObstacleScene() {
  Scene scene;
  scene.ground_z = -0.5;
  scene.boxes.push_back(Box{Vector3d(5, 0, 1), Vector3d(2, 2, 2)});                 // x 4..6
  scene.cylinders.push_back(Cylinder{Vector3d(0, 5, 0), 1.0, 2.0, /*appear_at=*/3.0});
  return scene;
}

TEST(SceneDistance, IsTheNearestOfGroundAndExistingObstacles) {
  const Scene scene = twoObstacleScene();
  EXPECT_NEAR(distanceToGround(scene, Vector3d(7, 7, 1.5)), 2.0, kTol);
  const ObstacleDistance near_box = distanceToScene(scene, Vector3d(3.5, 0, 1), 10);
  EXPECT_NEAR(near_box.distance, 0.5, kTol);
  EXPECT_EQ(near_box.kind, obstacle_kind::box);
  EXPECT_EQ(near_box.index, 0);
  const ObstacleDistance near_cylinder = distanceToScene(scene, Vector3d(0, 3.7, 1), 10);
  EXPECT_NEAR(near_cylinder.distance, 0.3, kTol);
  EXPECT_EQ(near_cylinder.kind, obstacle_kind::cylinder);
  EXPECT_EQ(near_cylinder.index, 0);
  const ObstacleDistance near_ground = distanceToScene(scene, Vector3d(-3, -3, 0), 10);
  EXPECT_NEAR(near_ground.distance, 0.5, kTol);
  EXPECT_EQ(near_ground.kind, obstacle_kind::ground);
  EXPECT_EQ(near_ground.index, -1);
}

TEST(SceneDistance, IgnoresObstaclesThatHaveNotAppearedYet) {
  const Scene scene = twoObstacleScene();  // the cylinder appears at t = 3
  const Vector3d p(0, 3.7, 1);
  EXPECT_EQ(distanceToScene(scene, p, 2.999).kind, obstacle_kind::ground);
  EXPECT_NEAR(distanceToScene(scene, p, 2.999).distance, 1.5, kTol);
  EXPECT_EQ(distanceToScene(scene, p, 3.0).kind, obstacle_kind::cylinder);
}

double castOrNan(const Scene& scene, const Vector3d& origin, const Vector3d& dir,
                 double max_range, double t) {
  double range = NAN;
  return rayCast(scene, origin, dir, max_range, t, range) ? range : NAN;
}

TEST(RayCast, HitsTheGroundStraightDownAndObliquely) {
  Scene scene;
  scene.ground_z = 0.5;
  EXPECT_NEAR(castOrNan(scene, Vector3d(1, 2, 10.5), Vector3d(0, 0, -1), 100, 0), 10.0, kTol);
  EXPECT_NEAR(castOrNan(scene, Vector3d(0, 0, 2.5), Vector3d(1, 0, -1).normalized(), 100, 0),
              2 * kSqrt2, kTol);
  EXPECT_TRUE(std::isnan(castOrNan(scene, Vector3d(0, 0, 2), Vector3d(1, 0, 0), 100, 0)));
  EXPECT_TRUE(std::isnan(castOrNan(scene, Vector3d(0, 0, 2), Vector3d(0, 0.6, 0.8), 100, 0)));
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
  EXPECT_NEAR(castOrNan(scene, Vector3d(0, 0, 1), Vector3d(1, 0, 0), 100, 0), 4.0, kTol);
  EXPECT_NEAR(castOrNan(scene, Vector3d(5, 0, 10), Vector3d(0, 0, -1), 100, 0), 8.0, kTol);
  // A ray passing 1 cm beside the box runs on parallel to the ground: no hit.
  EXPECT_TRUE(std::isnan(castOrNan(scene, Vector3d(0, 1.01, 1), Vector3d(1, 0, 0), 100, 0)));
  // A ray pointing away from the box does not see it behind its origin.
  EXPECT_TRUE(std::isnan(castOrNan(scene, Vector3d(0, 0, 1), Vector3d(-1, 0, 0), 100, 0)));
}

TEST(RayCast, HitsAYawedBoxOnItsTurnedFaces) {
  // Cube of half extent 1 turned by 45 degrees: its footprint is |dx| + |dy| <= sqrt 2.
  Scene scene;
  scene.boxes.push_back(Box{Vector3d(5, 0, 1), Vector3d(2, 2, 2), M_PI / 4});
  EXPECT_NEAR(castOrNan(scene, Vector3d(0, 0, 1), Vector3d(1, 0, 0), 100, 0), 5 - kSqrt2, kTol);
  EXPECT_NEAR(castOrNan(scene, Vector3d(0, 0.5, 1), Vector3d(1, 0, 0), 100, 0),
              5 - (kSqrt2 - 0.5), kTol);
  // At y = 1.2 the unturned box (|dy| <= 1) would be missed; the turned one is hit
  // close to its vertical edge.
  EXPECT_NEAR(castOrNan(scene, Vector3d(0, 1.2, 1), Vector3d(1, 0, 0), 100, 0),
              5 - (kSqrt2 - 1.2), kTol);
  EXPECT_TRUE(std::isnan(castOrNan(scene, Vector3d(0, 1.5, 1), Vector3d(1, 0, 0), 100, 0)));

  // A 4 x 1 slab turned by +-30 degrees tells the sense of the yaw apart. The ray
  // y = 0.5 meets the long face |-sin(yaw) dx + cos(yaw) 0.5| = 0.5 at
  // dx = +-(cos 30 - 1) resp. the other long face at dx = -(1 + cos 30).
  Scene slab;
  slab.boxes.push_back(Box{Vector3d(5, 0, 1), Vector3d(4, 1, 2), M_PI / 6});
  const double cos30 = std::sqrt(3.0) / 2;
  EXPECT_NEAR(castOrNan(slab, Vector3d(0, 0.5, 1), Vector3d(1, 0, 0), 100, 0), 4 + cos30, kTol);
  slab.boxes[0].yaw = -M_PI / 6;
  EXPECT_NEAR(castOrNan(slab, Vector3d(0, 0.5, 1), Vector3d(1, 0, 0), 100, 0), 4 - cos30, kTol);
}

TEST(RayCast, HitsACylinderOnItsSideAndTopAndMissesAboveIt) {
  Scene scene;
  scene.ground_z = -1;
  scene.cylinders.push_back(Cylinder{Vector3d(5, 0, 0), 1.0, 2.0});
  EXPECT_NEAR(castOrNan(scene, Vector3d(0, 0, 1), Vector3d(1, 0, 0), 100, 0), 4.0, kTol);
  // Off-centre by 0.6: the wall is met at x = 5 - sqrt(1 - 0.36) = 4.2.
  EXPECT_NEAR(castOrNan(scene, Vector3d(0, 0.6, 1), Vector3d(1, 0, 0), 100, 0), 4.2, kTol);
  EXPECT_NEAR(castOrNan(scene, Vector3d(5.3, 0.2, 10), Vector3d(0, 0, -1), 100, 0), 8.0, kTol);
  EXPECT_TRUE(std::isnan(castOrNan(scene, Vector3d(0, 0, 2.01), Vector3d(1, 0, 0), 100, 0)));
  // Diagonally down onto the top disc: from (2, 0, 5) along (1, 0, -1) reaches z = 2 at x = 5.
  EXPECT_NEAR(castOrNan(scene, Vector3d(2, 0, 5), Vector3d(1, 0, -1).normalized(), 100, 0),
              3 * kSqrt2, kTol);
}

TEST(RayCast, IgnoresObstaclesThatHaveNotAppearedYet) {
  Scene scene;
  scene.boxes.push_back(Box{Vector3d(5, 0, 1), Vector3d(2, 2, 2), 0, /*appear_at=*/5.0});
  scene.cylinders.push_back(Cylinder{Vector3d(0, 0, 0), 0.5, 3.0, /*appear_at=*/2.0});
  const Vector3d down(0, 0, -1);
  EXPECT_NEAR(castOrNan(scene, Vector3d(5, 0, 10), down, 100, 4.9), 10.0, kTol);  // ground
  EXPECT_NEAR(castOrNan(scene, Vector3d(5, 0, 10), down, 100, 5.0), 8.0, kTol);
  EXPECT_NEAR(castOrNan(scene, Vector3d(0, 0, 10), down, 100, 1.0), 10.0, kTol);
  EXPECT_NEAR(castOrNan(scene, Vector3d(0, 0, 10), down, 100, 2.0), 7.0, kTol);
}

TEST(RayCast, ReturnsTheNearestOfSeveralHitsAndZeroFromInsideASolid) {
  Scene scene;
  scene.boxes.push_back(Box{Vector3d(8, 0, 1), Vector3d(2, 2, 2)});
  scene.cylinders.push_back(Cylinder{Vector3d(4, 0, 0), 0.5, 2.0});
  EXPECT_NEAR(castOrNan(scene, Vector3d(0, 0, 1), Vector3d(1, 0, 0), 100, 0), 3.5, kTol);
  EXPECT_NEAR(castOrNan(scene, Vector3d(8, 0, 1), Vector3d(1, 0, 0), 100, 0), 0.0, kTol);
  EXPECT_NEAR(castOrNan(scene, Vector3d(4, 0, 1), Vector3d(1, 0, 0), 100, 0), 0.0, kTol);
  EXPECT_NEAR(castOrNan(scene, Vector3d(0, 0, -1), Vector3d(1, 0, 0), 100, 0), 0.0, kTol);
}

TEST(RayCast, NormalisesTheDirectionSoRangesAreMetres) {
  Scene scene;
  EXPECT_NEAR(castOrNan(scene, Vector3d(0, 0, 3), Vector3d(0, 0, -7), 100, 0), 3.0, kTol);
  EXPECT_TRUE(std::isnan(castOrNan(scene, Vector3d(0, 0, 3), Vector3d::Zero(), 100, 0)));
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

TEST(SceneParsing, ReadsAllFieldsAndFillsDefaults) {
  const json j = json::parse(R"({
    "ground_z": -0.25,
    "boxes": [{"center": [4, 1, 1], "size": [0.6, 0.6, 2.0], "yaw": 0.3, "appear_at": 2.5},
              {"center": [0, 0, 0], "size": [1, 1, 1]}],
    "cylinders": [{"base": [3, -2, 0], "radius": 0.2, "height": 6.0}]})");
  const Scene scene = parseScene(j);
  EXPECT_EQ(scene.ground_z, -0.25);
  ASSERT_EQ(scene.boxes.size(), 2u);
  EXPECT_EQ(scene.boxes[0].center, Vector3d(4, 1, 1));
  EXPECT_EQ(scene.boxes[0].size, Vector3d(0.6, 0.6, 2.0));
  EXPECT_EQ(scene.boxes[0].yaw, 0.3);
  EXPECT_EQ(scene.boxes[0].appear_at, 2.5);
  EXPECT_EQ(scene.boxes[1].yaw, 0);
  EXPECT_EQ(scene.boxes[1].appear_at, 0);
  ASSERT_EQ(scene.cylinders.size(), 1u);
  EXPECT_EQ(scene.cylinders[0].base, Vector3d(3, -2, 0));
  EXPECT_EQ(scene.cylinders[0].radius, 0.2);
  EXPECT_EQ(scene.cylinders[0].height, 6.0);
  EXPECT_EQ(scene.cylinders[0].appear_at, 0);

  const Scene empty = parseScene(json::object());
  EXPECT_EQ(empty.ground_z, 0);
  EXPECT_TRUE(empty.boxes.empty() && empty.cylinders.empty());
}

TEST(SceneParsing, RoundTripsThroughToJson) {
  Scene scene = twoObstacleScene();
  scene.boxes[0].yaw = 0.123456789012345;
  EXPECT_EQ(toJson(parseScene(toJson(scene))), toJson(scene));
  EXPECT_EQ(parseScene(toJson(scene)).boxes[0].yaw, scene.boxes[0].yaw);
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
  const json ok_box = {{"center", {0, 0, 0}}, {"size", {1, 1, 1}}};
  json bad_size = ok_box;
  bad_size["size"] = {1, 1, 0};
  EXPECT_EQ(sceneError({{"boxes", {ok_box, bad_size}}}), "scene.boxes[1].size[2]: must be > 0");
  json extra = ok_box;
  extra["colour"] = "red";
  EXPECT_NE(sceneError({{"boxes", {extra}}}).find("unknown field 'colour' in scene.boxes[0]"),
            std::string::npos);
  EXPECT_NE(sceneError({{"groundz", 0}}).find("unknown field 'groundz' in scene"),
            std::string::npos);
  json short_center = ok_box;
  short_center["center"] = {1, 2};
  EXPECT_EQ(sceneError({{"boxes", {short_center}}}),
            "scene.boxes[0].center: expected an array of 3 numbers, got an array of 2");
  EXPECT_EQ(sceneError({{"boxes", {{{"size", {1, 1, 1}}}}}}),
            "scene.boxes[0].center: required field is missing");
  EXPECT_EQ(sceneError({{"cylinders", {{{"base", {0, 0, 0}}, {"radius", "thick"}, {"height", 1}}}}}),
            "scene.cylinders[0].radius: expected a number, got string");
  EXPECT_EQ(sceneError({{"cylinders", {{{"base", {0, 0, 0}}, {"radius", 1}, {"height", 1},
                                        {"appear_at", -1}}}}}),
            "scene.cylinders[0].appear_at: must be >= 0");
  EXPECT_EQ(sceneError({{"cylinders", json::object()}}),
            "scene.cylinders: expected an array, got object");
  EXPECT_EQ(sceneError({{"ground_z", INFINITY}}), "scene.ground_z: must be a finite number");
  EXPECT_EQ(sceneError({{"ground_z", true}}), "scene.ground_z: expected a number, got boolean");
  EXPECT_EQ(sceneError(json::array(), "world"), "world: expected an object, got array");
}

}  // namespace
}  // namespace craneassist::perception
