// The crane in Foxglove's shapes (foxglove_messages.hpp): the frame transforms compose back
// to the kinematics' own body poses, the collision spheres are the planner's, the packed
// fields decode to what went in, and a non-finite reading is refused rather than sent.
#include <cmath>
#include <cstring>

#include <gtest/gtest.h>
#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include "control/crane/collision_spheres.hpp"
#include "control/crane/kinematics.hpp"
#include "control/crane/parameters.hpp"
#include "perception/point_cloud.hpp"
#include "server/foxglove_messages.hpp"

namespace craneassist::server {
namespace {

const std::string kConfigDir = std::string(CRANEASSIST_SOURCE_DIR) + "/deploy/config";

std::string unbase64(const std::string& in) {
  auto value = [](char c) -> int {
    if (c >= 'A' && c <= 'Z') return c - 'A';
    if (c >= 'a' && c <= 'z') return c - 'a' + 26;
    if (c >= '0' && c <= '9') return c - '0' + 52;
    return c == '+' ? 62 : 63;
  };
  std::string out;
  for (std::size_t i = 0; i + 3 < in.size(); i += 4) {
    const int v = (value(in[i]) << 18) | (value(in[i + 1]) << 12) | ((in[i + 2] == '=' ? 0 : value(in[i + 2])) << 6) |
                  (in[i + 3] == '=' ? 0 : value(in[i + 3]));
    out += static_cast<char>((v >> 16) & 0xff);
    if (in[i + 2] != '=') out += static_cast<char>((v >> 8) & 0xff);
    if (in[i + 3] != '=') out += static_cast<char>(v & 0xff);
  }
  return out;
}

TEST(FoxgloveMessages, FrameTransformsComposeToTheKinematicsBodyPosesAndPlaceEveryFittedSensor) {
  const crane::CraneModel model = crane::loadCraneModel(kConfigDir + "/crane.json");
  const std::array<double, 7> q{0.7, 0.4, -0.9, 1.2, 0.05, -0.03, 0.4};
  const nlohmann::json j = nlohmann::json::parse(foxglove::frameTransformsJson(1.8e9 + 0.25, model, q));
  crane::JointVectorD qv;
  for (int i = 0; i < 7; ++i) qv[i] = q[static_cast<std::size_t>(i)];
  const crane::BodyFrames<double> f = crane::bodyFrames(model, qv);
  // Compose world -> body along the chain, as Foxglove does.
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  std::size_t fitted = 0;
  for (const auto& t : j["transforms"]) {
    Eigen::Isometry3d step = Eigen::Isometry3d::Identity();
    step.translation() = Eigen::Vector3d(t["translation"]["x"], t["translation"]["y"], t["translation"]["z"]);
    step.linear() = Eigen::Quaterniond(t["rotation"]["w"], t["rotation"]["x"], t["rotation"]["y"], t["rotation"]["z"]).toRotationMatrix();
    EXPECT_EQ(t["timestamp"]["sec"], 1800000000);
    EXPECT_NEAR(t["timestamp"]["nsec"].get<double>(), 2.5e8, 1e3);
    const std::string child = t["child_frame_id"];
    int body = -1;
    for (int b = 0; b < crane::kBodies; ++b) {
      if (child == crane::kBodyNames[static_cast<std::size_t>(b)]) body = b;
    }
    if (body < 0) {
      ++fitted;  // a sensor: on its mount's body, where crane.json puts it
      continue;
    }
    EXPECT_EQ(t["parent_frame_id"], body == 0 ? std::string("world") : std::string(crane::kBodyNames[static_cast<std::size_t>(body - 1)]));
    pose = pose * step;
    EXPECT_LT((pose.translation() - f.position[static_cast<std::size_t>(body)]).norm(), 1e-9) << child;
    EXPECT_LT((pose.linear() - f.rotation[static_cast<std::size_t>(body)]).norm(), 1e-9) << child;
  }
  std::size_t enabled = 0;
  for (const crane::SensorMount& m : model.lidar_mounts) enabled += m.enabled ? 1 : 0;
  EXPECT_EQ(fitted, enabled);
  EXPECT_EQ(j["transforms"].size(), static_cast<std::size_t>(crane::kBodies) + enabled);
}

TEST(FoxgloveMessages, CraneSpheresAreThePlannersCollisionSpheres) {
  const crane::CraneModel model = crane::loadCraneModel(kConfigDir + "/crane.json");
  const std::array<double, 7> q{0.2, 0.5, -1.0, 0.8, 0, 0, 0};
  const nlohmann::json j = nlohmann::json::parse(foxglove::craneSpheresJson(1e9, model, q));
  crane::JointVectorD qv;
  for (int i = 0; i < 7; ++i) qv[i] = q[static_cast<std::size_t>(i)];
  const crane::SphereSet<double> s = crane::collisionSpheres(model, qv);
  std::size_t n = 0;
  for (int link = 0; link < crane::kLinks; ++link) n += static_cast<std::size_t>(s.count[static_cast<std::size_t>(link)]);
  const auto& spheres = j["entities"][0]["spheres"];
  ASSERT_EQ(spheres.size(), n);
  const auto& first = spheres[0];
  EXPECT_NEAR(first["pose"]["position"]["x"].get<double>(), s.center[0][0].x(), 1e-9);
  EXPECT_NEAR(first["size"]["x"].get<double>(), 2 * s.radius[0][0], 1e-12);
}

TEST(FoxgloveMessages, PackedPointsAndGridCellsDecodeToWhatWentIn) {
  std::vector<perception::PointCloud> scans(2);
  for (int i = 0; i < 30; ++i) scans[0].points.emplace_back(static_cast<float>(i), 1.5f, -2.0f);
  for (int i = 0; i < 10; ++i) scans[1].points.emplace_back(100.0f + static_cast<float>(i), 0.0f, 0.0f);
  const std::string packed = foxglove::thinnedPoints(scans, 10);  // every 4th of 40
  ASSERT_EQ(packed.size(), 12u * 10u);
  const nlohmann::json pc = nlohmann::json::parse(foxglove::pointCloudJson(5.0, packed));
  const std::string bytes = unbase64(pc["data"]);
  ASSERT_EQ(bytes, packed);
  float p[3];
  std::memcpy(p, bytes.data() + 12 * 8, 12);  // the 33rd point: the second cloud's third
  EXPECT_FLOAT_EQ(p[0], 102.0f);

  protocol::EdfSlice s;
  s.nx = 3;
  s.ny = 2;
  s.resolution = 0.1f;
  s.max_distance = 2.55f;  // one byte step = 10 mm
  s.x0 = -1.0f;
  s.y0 = 2.0f;
  s.z = 1.0f;
  s.cells = {0, 1, 2, 100, 200, 255};
  s.unobserved = {0, 0, 1, 0, 1, 0};
  const nlohmann::json g = nlohmann::json::parse(foxglove::gridJson(5.0, s));
  const std::string cells = unbase64(g["data"]);
  ASSERT_EQ(cells.size(), 18u);
  const auto mm = [&](int i) { return static_cast<unsigned char>(cells[3 * i]) | (static_cast<unsigned char>(cells[3 * i + 1]) << 8); };
  EXPECT_EQ(mm(3), 1000);
  EXPECT_EQ(mm(5), 2550);
  EXPECT_EQ(cells[3 * 4 + 2], 1);
  EXPECT_NEAR(g["pose"]["position"]["x"].get<double>(), -1.05, 1e-6);  // the corner, half a cell out
  EXPECT_EQ(g["row_stride"], 9);
}

TEST(FoxgloveMessages, ANonFiniteReadingIsRefusedNotSent) {
  const crane::CraneModel model = crane::loadCraneModel(kConfigDir + "/crane.json");
  std::array<double, 7> q{};
  q[2] = std::nan("");
  EXPECT_THROW(foxglove::frameTransformsJson(1e9, model, q), std::invalid_argument);
  EXPECT_THROW(foxglove::jointStatesJson(1e9, {"a"}, q, {}), std::invalid_argument);
  EXPECT_THROW(foxglove::craneSpheresJson(1e9, model, q), std::invalid_argument);
}

TEST(FoxgloveMessages, EventsBecomeLogLinesWithALevel) {
  protocol::Event e;
  e.kind = "stop";
  e.text = "Stopped: an obstacle blocks the way.";
  e.code = "blocked_by_obstacle";
  const nlohmann::json j = nlohmann::json::parse(foxglove::logJson(1e9, e));
  EXPECT_EQ(j["level"], 3);
  EXPECT_EQ(j["name"], "stop");
  EXPECT_NE(j["message"].get<std::string>().find("[blocked_by_obstacle]"), std::string::npos);
  e.kind = "state";
  EXPECT_EQ(nlohmann::json::parse(foxglove::logJson(1e9, e))["level"], 2);
}

}  // namespace
}  // namespace craneassist::server
