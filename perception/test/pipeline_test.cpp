#include "perception/perception_pipeline.hpp"

#include <cmath>
#include <fstream>
#include <random>

#include <gtest/gtest.h>

#include "control/crane/test/test_model.hpp"
#include <nlohmann/json.hpp>

#include "control/crane/collision_spheres.hpp"
#include "control/crane/dynamics.hpp"
#include "perception/scene.hpp"
#include "perception/simulated_lidar.hpp"

namespace craneassist::perception {
namespace {

using crane::test::defaultCrane;

PerceptionConfig defaultConfig() {
  return loadPerceptionConfig(std::string(CRANEASSIST_SOURCE_DIR) + "/deploy/config/perception.json");
}

// A smaller volume in front of the crane keeps the tests quick; same code, same settings.
PerceptionConfig testConfig(UnknownPolicy policy = UnknownPolicy::kFree) {
  PerceptionConfig c = defaultConfig();
  c.map_min = {-6.0, -6.0, -0.5};
  c.map_max = {10.0, 6.0, 5.5};
  c.unknown_policy = policy;
  return c;
}

crane::JointVectorD startPose() {
  crane::JointVectorD q;
  q << 0.0, 0.6, -1.6, 0.5, 0.0, 0.0, 0.0;
  return q;
}

// Parsing `j` fails with an error that names `field`.
void expectErrorNaming(const nlohmann::json& j, const std::string& field) {
  try {
    parsePerceptionConfig(j);
    ADD_FAILURE() << "no error for " << field;
  } catch (const crane::ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
  }
}

TEST(PerceptionConfig, DefaultFileLoadsAndABadValueIsNamed) {
  const PerceptionConfig c = defaultConfig();
  EXPECT_EQ(c.resolution, 0.1);
  EXPECT_EQ(c.max_distance, 3.0);
  std::ifstream in(std::string(CRANEASSIST_SOURCE_DIR) + "/deploy/config/perception.json");
  nlohmann::json j = nlohmann::json::parse(in);
  j["unknown"]["policy"] = "optimistic";
  expectErrorNaming(j, "perception.unknown.policy");
  j = nlohmann::json::parse(std::ifstream(std::string(CRANEASSIST_SOURCE_DIR) + "/deploy/config/perception.json"));
  j["map"]["min"] = {-10.05, -10.0, -0.5};
  EXPECT_THROW(parsePerceptionConfig(j), crane::ConfigError);  // not aligned with OctoMap's voxels
  // The sweep's grant: the shipped padded one, the inset one, nothing else.
  j = nlohmann::json::parse(std::ifstream(std::string(CRANEASSIST_SOURCE_DIR) + "/deploy/config/perception.json"));
  EXPECT_EQ(parsePerceptionConfig(j).sweep_grant, PerceptionConfig::SweepGrant::kPadded);
  j["unknown"]["sweep_grant"] = "inset";
  EXPECT_EQ(parsePerceptionConfig(j).sweep_grant, PerceptionConfig::SweepGrant::kInset);
  j["unknown"]["sweep_grant"] = "wide";
  expectErrorNaming(j, "perception.unknown.sweep_grant");
}

TEST(SelfFilter, NoCranePointReachesTheMapAtTheDefaultInflation) {
  // The crane in free space (ground only), in many poses: every ray that hit the crane's
  // own geometry is removed; few ground points are lost.
  const crane::CraneModel& m = defaultCrane();
  const PerceptionConfig config = defaultConfig();
  const SelfFilter filter(m, config.self_filter_inflation, config.resolution, config.max_range);
  SimulatedLidar lidar(m, lidarMount(m.lidar_mounts[0]), lidarConfig(config, m.lidar_mounts[0], 0));
  const Scene scene;  // ground at z = 0
  std::mt19937 rng(9);
  long crane_points = 0, survived = 0, lost = 0, total = 0;
  std::vector<std::uint8_t> kept;
  for (int trial = 0; trial < 12; ++trial) {
    crane::JointVectorD q = crane::JointVectorD::Zero();
    for (int i = 0; i < crane::kActuated; ++i) {
      q[i] = std::uniform_real_distribution<double>(m.limits[i].min, m.limits[i].max)(rng);
    }
    q[crane::kBoom] = std::uniform_real_distribution<double>(0.2, 1.2)(rng);
    q[crane::kArm] = std::uniform_real_distribution<double>(-2.2, -0.8)(rng);
    const PointCloud cloud = lidar.scan(scene, q, 0.1 * trial);
    filter.craneMask(cloud, q, kept);
    for (std::size_t i = 0; i < kept.size(); ++i) {
      ++total;
      if (lidar.lastHitCrane()[i]) {
        ++crane_points;
        survived += kept[i];
      } else {
        lost += 1 - kept[i];
      }
    }
  }
  EXPECT_GT(crane_points, 1000);  // the filter had real work
  EXPECT_EQ(survived, 0);
  EXPECT_LT(lost, total / 100) << lost << " ground points lost of " << total;
}

TEST(SelfFilter, RaysThatEndOnTheCraneClearSpaceUpToItsInflatedEnvelopeOnly) {
  // Every free end lies outside every inflated sphere, on the ray of a crane point, and
  // short of it; the space between the sensor and the crane is observed free in the map,
  // the inflated band around the crane is not.
  const crane::CraneModel& m = defaultCrane();
  const PerceptionConfig config = testConfig(UnknownPolicy::kNotKnownFree);
  const SelfFilter filter(m, config.self_filter_inflation, config.resolution, config.max_range);
  SimulatedLidar lidar(m, lidarMount(m.lidar_mounts[0]), lidarConfig(config, m.lidar_mounts[0], 0));
  crane::JointVectorD q = crane::JointVectorD::Zero();
  q[crane::kBoom] = 0.6;
  q[crane::kArm] = -1.6;
  q[crane::kTelescope] = 1.0;
  const PointCloud cloud = lidar.scan(Scene{}, q, 0.0);
  SelfFilterStats stats;
  const PointCloud out = filter.apply(cloud, q, &stats);
  ASSERT_GT(stats.removed_crane, 500);
  ASSERT_GT(stats.free_ends, 50);
  EXPECT_EQ(stats.free_ends, static_cast<int>(out.free_ends.size()));
  const crane::SphereSet<double> spheres = crane::collisionSpheres(m, q);
  for (const Eigen::Vector3f& e : out.free_ends) {
    for (int link = 0; link < crane::kLinks; ++link) {
      for (int k = 0; k < spheres.count[link]; ++k) {
        ASSERT_GT((e.cast<double>() - spheres.center[link][k]).norm(),
                  spheres.radius[link][k] + config.self_filter_inflation - 0.5 * config.resolution);
      }
    }
  }
  // Into a map: a cell just outside the gripper's inflated envelope on the sensor's side is
  // observed (rays that passed the crane by may observe the band too; the crane's own rays never do).
  PerceptionPipeline pipeline(m, config);
  pipeline.process(cloud, q);
  const crane::SphereSet<double> s = spheres;
  const Eigen::Vector3d grip = s.center[crane::kGripperLink][1];  // the grapple's upper sphere
  const double r = s.radius[crane::kGripperLink][1];
  const Eigen::Vector3d towards_sensor = (cloud.origin - grip).normalized();
  const GridSpec& grid = pipeline.grid();
  const auto observed = [&](const Eigen::Vector3d& p) { return pipeline.occupancy().isObserved(grid.index(grid.cellOf(p))); };
  EXPECT_TRUE(observed(grip + towards_sensor * (r + config.self_filter_inflation + 0.35)));
}

// Scans `frames` frames of `scene` into the pipeline with the crane at q.
void scanFrames(PerceptionPipeline& p, SimulatedLidar& lidar, const Scene& scene, const crane::JointVectorD& q,
                double& t, int frames) {
  for (int k = 0; k < frames; ++k) {
    p.process(lidar.scan(scene, q, t), q);
    t += 0.1;
  }
}

TEST(PerceptionPipeline, ABoxPlacedThenRemovedDisappearsFromOctoMapAndTheFieldWithinFourScans) {
  const crane::CraneModel& m = defaultCrane();
  const PerceptionConfig config = testConfig();
  PerceptionPipeline pipeline(m, config);
  SimulatedLidar lidar(m, lidarMount(m.lidar_mounts[0]), lidarConfig(config, m.lidar_mounts[0], 0));
  Scene with_box;
  with_box.boxes.push_back({{6.0, 1.6, 0.5}, {0.8, 0.8, 1.0}, 0.0, 0.0});
  const Scene empty;
  const crane::JointVectorD q = startPose();
  double t = 0;
  scanFrames(pipeline, lidar, with_box, q, t, 5);
  // Cells of the box's volume (above the ground layer) that the map holds as obstacles.
  const auto box_cells = [&] {
    int n = 0;
    const GridSpec& g = pipeline.grid();
    for (double x = 5.65; x < 6.4; x += 0.1)
      for (double y = 1.25; y < 2.0; y += 0.1)
        for (double z = 0.15; z < 1.0; z += 0.1) n += pipeline.occupancy().isObstacle(g.index(g.cellOf({x, y, z})));
    return n;
  };
  const Eigen::Vector3d top(6.0, 1.6, 0.95), above(6.0, 1.6, 1.4);
  EXPECT_EQ(pipeline.occupancy().state(top), CellState::kOccupied);
  EXPECT_LT(pipeline.snapshot()->distance(above), 0.45);  // the top face, 0.4 m below
  const int mapped = box_cells();
  EXPECT_GT(mapped, 100);  // the faces the sensor sees

  scanFrames(pipeline, lidar, empty, q, t, 4);
  // Within four scans (two misses clear a cell at the upper clamp; not every cell is
  // crossed by a ray in every scan): the box has left OctoMap (at most 5 % of its cells, where few rays
  // pass) and from the field (1.4 m above the ground, the point is clear of it).
  EXPECT_LE(box_cells(), mapped / 20) << box_cells() << " of " << mapped << " cells left";
  EXPECT_EQ(pipeline.occupancy().state(top), CellState::kFree);
  EXPECT_GT(pipeline.snapshot()->distance(above), 0.55);
}

TEST(PerceptionPipeline, UnknownSpaceWithinReachIsAnObstacleUnderTheSaferPolicy) {
  const crane::CraneModel& m = defaultCrane();
  PerceptionPipeline pipeline(m, testConfig(UnknownPolicy::kOccupiedWithinReach));
  SimulatedLidar lidar(m, lidarMount(m.lidar_mounts[0]), lidarConfig(testConfig(), m.lidar_mounts[0], 0));
  // in_view: in front of the crane, beside the boom's plane (the sensor sits 0.6 m to the
  // side of it); behind the crane is never seen, which is why this policy is not the default.
  const Eigen::Vector3d in_view(4.0, 1.5, 0.8), behind(-4.0, 0.0, 1.2);
  EXPECT_EQ(pipeline.snapshot()->distance(in_view), 0.0);  // nothing observed yet
  double t = 0;
  scanFrames(pipeline, lidar, Scene{}, startPose(), t, 10);
  EXPECT_GT(pipeline.snapshot()->distance(in_view), 0.5);   // seen free
  EXPECT_EQ(pipeline.snapshot()->distance(behind), 0.0);    // never seen, within reach
  PerceptionPipeline optimistic(m, testConfig(UnknownPolicy::kFree));
  EXPECT_EQ(optimistic.snapshot()->distance(behind), 3.0);  // saturated: no obstacle anywhere
}

TEST(PerceptionPipeline, SnapshotsAreVersionedAndStayUnchangedWhileTheNextScanIsIntegrated) {
  const crane::CraneModel& m = defaultCrane();
  const PerceptionConfig config = testConfig();
  PerceptionPipeline pipeline(m, config);
  SimulatedLidar lidar(m, lidarMount(m.lidar_mounts[0]), lidarConfig(config, m.lidar_mounts[0], 0));
  Scene scene;
  scene.boxes.push_back({{6.0, 1.6, 0.5}, {0.8, 0.8, 1.0}, 0.0, 0.0});
  double t = 0;
  scanFrames(pipeline, lidar, scene, startPose(), t, 2);
  const std::shared_ptr<const DistanceFieldSnapshot> held = pipeline.snapshot();
  const Eigen::Vector3d probe(6.0, 1.6, 1.4);
  const double before = held->distance(probe);
  const std::uint64_t version = held->version();
  scene.boxes[0].center.z() = 1.0;  // the box grows upwards: the field changes there
  scene.boxes[0].size.z() = 2.0;
  scanFrames(pipeline, lidar, scene, startPose(), t, 3);
  EXPECT_EQ(held->version(), version);
  EXPECT_EQ(held->distance(probe), before);
  EXPECT_EQ(pipeline.snapshot()->version(), version + 3);
  EXPECT_NEAR(pipeline.snapshot()->stamp(), t - 0.1, 1e-9);
  EXPECT_LT(pipeline.snapshot()->distance(probe), before);
  // Snapshots reuse their arrays: the first, the held one and the latest at most (one
  // array each under policy free), not one per scan.
  EXPECT_LE(pipeline.snapshotArrays(), 3u);
}

}  // namespace
}  // namespace craneassist::perception

// ---- observed space (policy not_known_free) -------------------------------------------------

namespace craneassist::perception {
namespace {
namespace observed {

// A small map around a point: ground-level box of 4 x 4 x 2 m at 0.1 m, reach region all of it.
PerceptionConfig smallConfig() {
  PerceptionConfig c = defaultConfig();
  c.map_min = {0.0, -2.0, 0.0};
  c.map_max = {4.0, 2.0, 2.0};
  c.unknown_policy = UnknownPolicy::kNotKnownFree;
  c.swept_free_s = 60.0;
  return c;
}

GridSpec smallGrid(const PerceptionConfig& c) { return GridSpec::around(c.map_min, c.map_max, c.resolution); }

std::int64_t indexOf(const GridSpec& g, const Eigen::Vector3d& p) { return g.index(g.cellOf(p)); }

PointCloud cloudFrom(const Eigen::Vector3d& origin, const std::vector<Eigen::Vector3d>& points, double stamp) {
  PointCloud c;
  c.origin = origin;
  c.stamp = stamp;
  for (const Eigen::Vector3d& p : points) c.points.push_back(p.cast<float>());
  return c;
}

}  // namespace observed

TEST(ObservedSpace, WhatNoRayCrossedIsNotKnownFreeAndTheShadowBehindAHitStaysSo) {
  using namespace observed;
  const PerceptionConfig c = smallConfig();
  const GridSpec g = smallGrid(c);
  OccupancyMap map(c, g, ReachRegion{100.0, 100.0});
  const Eigen::Vector3d origin(0.05, 0.05, 1.05), hit(2.05, 0.05, 1.05);
  const Eigen::Vector3d before_hit(1.05, 0.05, 1.05), behind_hit(3.05, 0.05, 1.05), aside(1.05, 1.05, 1.05);
  EXPECT_TRUE(map.isNotKnownFree(indexOf(g, before_hit)));
  map.insert(cloudFrom(origin, {hit}, 0.0));
  EXPECT_FALSE(map.isNotKnownFree(indexOf(g, before_hit))) << "crossed by the ray: observed free";
  EXPECT_TRUE(map.isNotKnownFree(indexOf(g, hit))) << "occupied";
  EXPECT_TRUE(map.isNotKnownFree(indexOf(g, behind_hit))) << "the shadow behind the hit was never observed";
  EXPECT_TRUE(map.isNotKnownFree(indexOf(g, aside))) << "no ray went there";
  // Every change reported once, with its new state.
  int freed = 0;
  for (const OccupancyChange& ch : map.lastUnobservedChanges()) freed += ch.obstacle ? 0 : 1;
  EXPECT_GE(freed, 18);  // the ray's cells from the origin to just before the hit
}

// The parameters [t_in, t_out] of the segment a + t (b - a), t in [0, 1], inside the box
// [lo, hi]; empty when t_in > t_out.
std::pair<double, double> segmentInBox(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& lo,
                                       const Eigen::Vector3d& hi) {
  double t_in = 0, t_out = 1;
  for (int k = 0; k < 3; ++k) {
    const double d = b[k] - a[k];
    if (std::abs(d) < 1e-15) {
      if (a[k] < lo[k] || a[k] > hi[k]) return {1, 0};
      continue;
    }
    double t0 = (lo[k] - a[k]) / d, t1 = (hi[k] - a[k]) / d;
    if (t0 > t1) std::swap(t0, t1);
    t_in = std::max(t_in, t0);
    t_out = std::min(t_out, t1);
  }
  return {t_in, t_out};
}

TEST(ObservedSpace, ARayObservesExactlyTheCellsItsSegmentPassesThrough) {
  using namespace observed;
  const PerceptionConfig c = smallConfig();
  const GridSpec g = smallGrid(c);
  std::mt19937 rng(20261217);
  std::uniform_real_distribution<double> ux(0.01, 3.99), uy(-1.99, 1.99), uz(0.01, 1.99);
  int checked = 0, ambiguous = 0;
  for (int ray = 0; ray < 60; ++ray) {
    OccupancyMap map(c, g, ReachRegion{100.0, 100.0});
    const Eigen::Vector3d origin(ux(rng), uy(rng), uz(rng)), end(ux(rng), uy(rng), uz(rng));
    map.insert(cloudFrom(origin, {end}, 0.0));
    for (std::int64_t i = 0; i < g.cellCount(); ++i) {
      const Eigen::Vector3d centre = g.centerOf(g.cellAt(i));
      const Eigen::Vector3d half = Eigen::Vector3d::Constant(0.5 * g.resolution);
      // Cells the segment only grazes (within 1e-6 m of an edge or a face) may go either way.
      const auto [in_shrunk, out_shrunk] = segmentInBox(origin, end, centre - half * (1 - 1e-5), centre + half * (1 - 1e-5));
      const auto [in_grown, out_grown] = segmentInBox(origin, end, centre - half * (1 + 1e-5), centre + half * (1 + 1e-5));
      const bool surely = in_shrunk < out_shrunk, maybe = in_grown <= out_grown;
      if (surely != maybe) {
        ++ambiguous;
        continue;
      }
      ++checked;
      ASSERT_EQ(map.isObserved(i), surely) << "ray " << ray << " from " << origin.transpose() << " to " << end.transpose()
                                           << ", cell " << g.cellAt(i).transpose();
    }
  }
  EXPECT_GT(checked, 60 * 30000);
  EXPECT_LT(ambiguous, 60);
}

TEST(ObservedSpace, CellsOnlyCrossedHoldNoOctoMapNodeYetTheirMissesCountAsOctoMapWouldCountThem) {
  using namespace observed;
  const PerceptionConfig c = smallConfig();
  const GridSpec g = smallGrid(c);
  OccupancyMap map(c, g, ReachRegion{100.0, 100.0});
  const Eigen::Vector3d origin(0.05, 0.05, 1.05), far(3.05, 0.05, 1.05), middle(2.05, 0.05, 1.05);
  for (int k = 0; k < 3; ++k) map.insert(cloudFrom(origin, {far}, 0.1 * k));
  EXPECT_EQ(map.state(middle), CellState::kFree);
  EXPECT_TRUE(map.isObserved(indexOf(g, middle)));
  EXPECT_EQ(map.leafCount(), 1u) << "only the hit cell has a node";
  // Three misses put the cell at the lower clamp (log-odds -1.99 with prob_miss 0.3,
  // clamp_min 0.12); a hit (+0.85) leaves it free, as in OctoMap, so does a second, and
  // the third occupies it (-1.99 + 3 x 0.85 = 0.55).
  map.insert(cloudFrom(origin, {middle}, 0.3));
  EXPECT_EQ(map.state(middle), CellState::kFree);
  EXPECT_FALSE(map.isObstacle(indexOf(g, middle)));
  map.insert(cloudFrom(origin, {middle}, 0.4));
  EXPECT_EQ(map.state(middle), CellState::kFree);
  map.insert(cloudFrom(origin, {middle}, 0.5));
  EXPECT_EQ(map.state(middle), CellState::kOccupied);
  EXPECT_TRUE(map.isObstacle(indexOf(g, middle)));
  EXPECT_TRUE(map.isNotKnownFree(indexOf(g, middle)));
  // A cell hit without any miss before is occupied at once.
  const Eigen::Vector3d aside(1.05, 1.05, 1.05);
  map.insert(cloudFrom(origin, {aside}, 0.7));
  EXPECT_EQ(map.state(aside), CellState::kOccupied);
}

TEST(ObservedSpace, SpaceTheCraneSweptIsKnownFreeForSweptFreeSecondsAndAnObstacleSeenThereWinsAtOnce) {
  using namespace observed;
  const PerceptionConfig c = smallConfig();
  const GridSpec g = smallGrid(c);
  OccupancyMap map(c, g, ReachRegion{100.0, 100.0});
  const Eigen::Vector3d ball(2.05, 0.05, 1.05), other(1.05, -1.05, 0.55);
  const std::vector<SweptSphere> at_ball = {{ball, 0.3, 0.3}}, at_other = {{other, 0.3, 0.3}};
  const PointCloud nothing = cloudFrom({0.05, 0.05, 1.05}, {}, 0.0);
  map.insert(nothing, at_ball, 0.0);
  EXPECT_FALSE(map.isNotKnownFree(indexOf(g, ball)));
  EXPECT_FALSE(map.isNotKnownFree(indexOf(g, ball + Eigen::Vector3d(0.2, 0, 0))));
  EXPECT_TRUE(map.isNotKnownFree(indexOf(g, ball + Eigen::Vector3d(0.4, 0, 0)))) << "outside the sphere";
  // The crane has moved on; 30 s later its old volume is still known free ...
  map.insert(nothing, at_other, 30.0);
  EXPECT_FALSE(map.isNotKnownFree(indexOf(g, ball)));
  // ... and after swept_free_s (60 s) without a sweep it is not, while the new one is.
  map.insert(nothing, at_other, 61.0);
  EXPECT_TRUE(map.isNotKnownFree(indexOf(g, ball)));
  EXPECT_FALSE(map.isNotKnownFree(indexOf(g, other)));
  // An obstacle a sensor sees inside swept space is not free, the same scan.
  map.insert(cloudFrom({0.05, -1.05, 0.55}, {other}, 62.0), at_other, 62.0);
  EXPECT_TRUE(map.isNotKnownFree(indexOf(g, other)));
  for (int k = 0; k < 3; ++k) map.insert(cloudFrom({0.05, -1.05, 0.55}, {other}, 62.1 + k), at_other, 62.1 + k);
  EXPECT_TRUE(map.isNotKnownFree(indexOf(g, other))) << "sweeping does not clear what is occupied";
}

// The creep that a padded sweep allowed: a sphere pressing on unobserved space vouched for
// the band ahead of it, scan after scan. Now only the first sweep grants the padded
// sphere; later ones keep what is known free and grant only within grant_radius.
TEST(ObservedSpace, ASphereStandingAgainstUnobservedSpaceDoesNotExtendWhatIsKnownFree) {
  using namespace observed;
  const PerceptionConfig c = smallConfig();
  const GridSpec g = smallGrid(c);
  OccupancyMap map(c, g, ReachRegion{100.0, 100.0});
  const Eigen::Vector3d start(2.05, 0.05, 1.05), x(0.1, 0, 0);
  const PointCloud nothing = cloudFrom({0.05, 0.05, 1.05}, {}, 0.0);
  const auto at = [&](const Eigen::Vector3d& centre, double grant) {
    return std::vector<SweptSphere>{{centre, 0.31, grant}};
  };
  map.insert(nothing, at(start, 0.31), 0.0);  // the first sweep: the whole padded sphere
  EXPECT_GT(map.firstSweepGrants(), 0u);
  EXPECT_FALSE(map.isNotKnownFree(indexOf(g, start + 3 * x)));
  EXPECT_TRUE(map.isNotKnownFree(indexOf(g, start + 4 * x)));
  // Standing there, and one cell on: the padded sphere reaches the unobserved cell 0.4 m
  // out, the grant radius (0.21) does not; nothing new is vouched for.
  map.insert(nothing, at(start, 0.21), 0.1);
  map.insert(nothing, at(start + x, 0.21), 0.2);
  EXPECT_TRUE(map.isNotKnownFree(indexOf(g, start + 4 * x))) << "the padded band ahead stays unobserved";
  EXPECT_FALSE(map.isNotKnownFree(indexOf(g, start + 3 * x))) << "kept while the crane covers it";
  EXPECT_EQ(map.unvouchedGrants(), 0u);
  // A sphere that goes deeper than radius - grant_radius into unobserved space does
  // grant it, and the map counts it: the honest measure of a link entering unseen space.
  map.insert(nothing, at(start + 2 * x, 0.21), 0.3);
  EXPECT_FALSE(map.isNotKnownFree(indexOf(g, start + 4 * x)));
  EXPECT_GT(map.unvouchedGrants(), 0u);
}

TEST(ObservedSpace, ASurfaceFlickeringBetweenHitAndMissNeverTouchesTheUnobservedField) {
  using namespace observed;
  const PerceptionConfig c = smallConfig();
  const GridSpec g = smallGrid(c);
  OccupancyMap map(c, g, ReachRegion{100.0, 100.0});
  const Eigen::Vector3d origin(0.05, 0.05, 1.05), surface(2.05, 0.05, 1.05), beyond(3.05, 0.05, 1.05);
  map.insert(cloudFrom(origin, {surface}, 0.0));
  ASSERT_TRUE(map.isObstacle(indexOf(g, surface)));
  EXPECT_TRUE(map.isNotKnownFree(indexOf(g, surface)));
  EXPECT_FALSE(map.isUnobserved(indexOf(g, surface))) << "hit: observed";
  // Rays through the surface to a point beyond it clear it; hits bring it back. Each
  // step changes the occupied state; only the first ray beyond observes new cells.
  bool occupied = true;
  int flips = 0;
  for (int k = 1; k <= 12; ++k) {
    const bool through = k % 4 < 2;
    map.insert(cloudFrom(origin, {through ? beyond : surface}, 0.1 * k));
    const bool now = map.isObstacle(indexOf(g, surface));
    EXPECT_EQ(map.isNotKnownFree(indexOf(g, surface)), now) << k;
    if (k > 1) {
      EXPECT_TRUE(map.lastUnobservedChanges().empty()) << "step " << k;
    }
    flips += now != occupied ? 1 : 0;
    occupied = now;
  }
  EXPECT_GE(flips, 4) << "the surface's occupancy did change";
  EXPECT_FALSE(map.isUnobserved(indexOf(g, beyond)));
}

TEST(ObservedSpace, TheEffectiveDistanceIsTheSmallerOfOccupiedAndNotKnownFreePlusTheRelief) {
  using namespace observed;
  PerceptionConfig c = smallConfig();
  c.margin_relief = 0.1;
  const GridSpec g = smallGrid(c);
  DistanceField occupied(g, c.max_distance), unknown(g, c.max_distance);
  const Eigen::Vector3d obstacle(3.55, 0.05, 1.05), unobserved(0.55, 0.05, 1.05);
  occupied.setOccupiedIndex(indexOf(g, obstacle), true);
  unknown.setOccupiedIndex(indexOf(g, unobserved), true);
  occupied.update();
  unknown.update();
  const DistanceFieldSnapshot s(occupied, &unknown, c.margin_relief, 1, 0.0);
  EXPECT_TRUE(s.cellNotKnownFree(indexOf(g, obstacle))) << "occupied is never known free";
  EXPECT_FALSE(s.cellUnobserved(indexOf(g, obstacle)));
  EXPECT_TRUE(s.cellUnobserved(indexOf(g, unobserved)));
  ASSERT_TRUE(s.tracksObservedSpace());
  // Next to the unobserved cell: 0.5 m from it, 2.5 m from the obstacle.
  const Eigen::Vector3d p(1.05, 0.05, 1.05);
  EXPECT_NEAR(s.occupiedDistance(p), 2.5, 1e-5);
  EXPECT_NEAR(s.notKnownFreeDistance(p), 0.5, 1e-5);
  EXPECT_NEAR(s.distance(p), 0.6, 1e-5);
  EXPECT_TRUE(s.unobservedBinds(p));
  Eigen::Vector3d grad;
  s.distance(p, grad);
  EXPECT_NEAR(grad.x(), 1.0, 1e-4) << "the gradient points away from the unobserved cell";
  // Next to the obstacle the occupied field binds.
  const Eigen::Vector3d q(3.05, 0.05, 1.05);
  EXPECT_NEAR(s.distance(q), 0.5, 1e-5);
  EXPECT_NEAR(s.notKnownFreeDistance(q), 0.5, 1e-5) << "not known free includes what is occupied";
  EXPECT_FALSE(s.unobservedBinds(q));
  s.distance(q, grad);
  EXPECT_NEAR(grad.x(), -1.0, 1e-4);
  // Between cell centres the effective distance never exceeds either field's interpolant
  // (the per-cell minimum, interpolated), and at centres it equals their minimum.
  for (double x = 0.05; x < 3.95; x += 0.013) {
    const Eigen::Vector3d r(x, 0.08, 1.03);
    EXPECT_LE(s.distance(r), std::min(s.occupiedDistance(r), s.notKnownFreeDistance(r) + c.margin_relief) + 1e-6) << x;
  }
  EXPECT_NEAR(s.distance(Eigen::Vector3d(2.05, 0.05, 1.05)), std::min(1.5, 1.5 + c.margin_relief), 1e-5);
  // Without the second field nothing changes.
  const DistanceFieldSnapshot plain(occupied, 1, 0.0);
  EXPECT_FALSE(plain.tracksObservedSpace());
  EXPECT_NEAR(plain.distance(p), 2.5, 1e-5);
  EXPECT_FALSE(plain.unobservedBinds(p));
}

TEST(ObservedSpace, ThePipelineKnowsWhatItsSensorSawAndWhatTheCraneSwept) {
  const crane::CraneModel& m = defaultCrane();
  PerceptionConfig config = testConfig(UnknownPolicy::kNotKnownFree);
  PerceptionPipeline pipeline(m, config);
  SimulatedLidar lidar(m, lidarMount(m.lidar_mounts[0]), lidarConfig(config, m.lidar_mounts[0], 0));
  const Eigen::Vector3d in_view(4.0, 1.5, 0.8), behind(-4.0, 0.0, 1.2);
  EXPECT_NEAR(pipeline.snapshot()->distance(in_view), config.margin_relief, 1e-6) << "nothing observed yet";
  double t = 0;
  scanFrames(pipeline, lidar, Scene{}, startPose(), t, 10);
  const auto s = pipeline.snapshot();
  EXPECT_GT(s->distance(in_view), 0.5) << "seen free";
  EXPECT_NEAR(s->distance(behind), config.margin_relief, 1e-6) << "never seen, within reach";
  EXPECT_TRUE(s->unobservedBinds(behind));
  EXPECT_NEAR(s->occupiedDistance(behind), occupiedFieldCap(config), 1e-6) << "nothing occupied there";
  // The occupied field stops where the effective distance does: beyond it nobody reads it.
  EXPECT_NEAR(occupiedFieldCap(config), config.unknown_max_distance + config.margin_relief, 1e-12);
  EXPECT_NEAR(s->maxDistance(), occupiedFieldCap(config), 1e-6);
  PerceptionConfig free_policy = config;
  free_policy.unknown_policy = UnknownPolicy::kFree;
  EXPECT_EQ(occupiedFieldCap(free_policy), config.max_distance);
  // The crane's own spheres at the measured joints are known free, above the sensor's view too.
  const crane::SphereSet<double> spheres = crane::collisionSpheres(m, startPose());
  for (int link = 0; link < crane::kLinks; ++link) {
    for (int k = 0; k < spheres.count[link]; ++k) {
      const Eigen::Vector3d& centre = spheres.center[link][k];
      if (!pipeline.grid().contains(pipeline.grid().cellOf(centre))) continue;
      EXPECT_FALSE(pipeline.occupancy().isNotKnownFree(pipeline.grid().index(pipeline.grid().cellOf(centre))))
          << crane::kLinkNames[link] << " sphere " << k;
    }
  }
  EXPECT_GT(pipeline.occupancy().sweptCount(), 100u);
}

}  // namespace
}  // namespace craneassist::perception
