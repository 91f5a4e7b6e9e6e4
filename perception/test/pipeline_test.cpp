#include "perception/perception_pipeline.hpp"

#include <cmath>
#include <fstream>
#include <random>

#include <gtest/gtest.h>

#include "control/crane/test/test_model.hpp"
#include <nlohmann/json.hpp>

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

TEST(PerceptionConfig, DefaultFileLoadsAndABadValueIsNamed) {
  const PerceptionConfig c = defaultConfig();
  EXPECT_EQ(c.resolution, 0.1);
  EXPECT_EQ(c.max_distance, 3.0);
  std::ifstream in(std::string(CRANEASSIST_SOURCE_DIR) + "/deploy/config/perception.json");
  nlohmann::json j = nlohmann::json::parse(in);
  j["unknown"]["policy"] = "optimistic";
  try {
    parsePerceptionConfig(j);
    FAIL();
  } catch (const crane::ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("perception.unknown.policy"), std::string::npos) << e.what();
  }
  j = nlohmann::json::parse(std::ifstream(std::string(CRANEASSIST_SOURCE_DIR) + "/deploy/config/perception.json"));
  j["map"]["min"] = {-10.05, -10.0, -0.5};
  EXPECT_THROW(parsePerceptionConfig(j), crane::ConfigError);  // not aligned with OctoMap's voxels
}

TEST(SelfFilter, NoCranePointReachesTheMapAtTheDefaultInflation) {
  // The crane in free space (ground only), in many poses: every ray that hit the crane's
  // own geometry is removed; few ground points are lost.
  const crane::CraneModel& m = defaultCrane();
  const PerceptionConfig config = defaultConfig();
  const SelfFilter filter(m, config.self_filter_inflation, config.resolution, config.max_range);
  SimulatedLidar lidar(m, lidarMount(m.lidar_mount), lidarConfig(config));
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
  SimulatedLidar lidar(m, lidarMount(m.lidar_mount), lidarConfig(config));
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
  SimulatedLidar lidar(m, lidarMount(m.lidar_mount), lidarConfig(testConfig()));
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
  SimulatedLidar lidar(m, lidarMount(m.lidar_mount), lidarConfig(config));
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
}

}  // namespace
}  // namespace craneassist::perception
