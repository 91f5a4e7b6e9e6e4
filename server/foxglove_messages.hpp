// The crane in Foxglove's message shapes, JSON-encoded, with the JSON schemas Foxglove
// names them by (@foxglove/schemas: foxglove.FrameTransforms, foxglove.JointStates,
// foxglove.SceneUpdate, foxglove.PointCloud, foxglove.Grid, foxglove.Log). Shared by the
// recordings (recording.hpp) and the live Foxglove WebSocket (net/foxglove_hub.hpp), so that
// a recording and a live view of the same cycle carry the same bytes.
//
// Frames: `world` (z up, the column's base on the ground), one per crane body (column,
// boom, arm, telescope, cross, link, gripper: crane::kBodyNames, each the child of the one
// before, `column` the child of `world`) and one per fitted LiDAR (its mount's name, the
// child of its body; x along the sensor's view). Times are UTC; every builder returns one
// compact JSON text and throws std::invalid_argument on a non-finite number.
#pragma once

#include <array>
#include <string>
#include <string_view>
#include <vector>

#include "protocol/messages.hpp"

namespace craneassist::crane {
struct CraneModel;
}
namespace craneassist::perception {
struct PointCloud;
}

namespace craneassist::server::foxglove {

// JSON schemas (the title is the schema name).
std::string frameTransformsSchema();
std::string jointStatesSchema();
std::string sceneUpdateSchema();
std::string pointCloudSchema();
std::string gridSchema();
std::string logSchema();

// Base64 (RFC 4648, with padding): the bytes fields in JSON.
std::string base64(std::string_view bytes);

// world -> column -> ... -> gripper, and body -> sensor for every fitted mount, at q.
std::string frameTransformsJson(double utc, const crane::CraneModel& model, const std::array<double, 7>& q);
// Every joint's position and velocity by name (rad, rad/s; the telescope m, m/s).
std::string jointStatesJson(double utc, const std::vector<std::string>& names, const std::array<double, 7>& q,
                            const std::array<double, 7>& qd);
// The collision spheres of boom, arm and gripper at q (world frame), one entity "crane",
// coloured by link: what the planner and the MPC keep out of obstacles.
std::string craneSpheresJson(double utc, const crane::CraneModel& model, const std::array<double, 7>& q);
// A skeleton over time (protocol::Frame points in the welcome's order: boom pivot, arm
// pivot, telescope tip, grapple centre): the grapple's path as one line strip, and the
// skeleton at every `every`-th frame and at the last as a strip each. Entity `id`.
struct Rgba {
  double r = 0, g = 0, b = 0, a = 1;
};
std::string skeletonSceneJson(double utc, const std::string& id, const std::vector<protocol::Frame>& frames, Rgba colour,
                              int every);
// An empty update that deletes entity `id` (no plan any more).
std::string deletionSceneJson(double utc, const std::string& id);
// Every k-th point of the clouds, k chosen so at most max_points remain: packed float32
// x, y, z (12 bytes a point), all sensors and the whole field of view kept in view.
std::string thinnedPoints(const std::vector<perception::PointCloud>& scans, int max_points);
std::string pointCloudJson(double utc, std::string_view packed_xyz);
// A distance-field slice: per cell distance_mm (uint16) and unobserved (uint8).
std::string gridJson(double utc, const protocol::EdfSlice& slice);
// An event as a log line: stops and refusals WARNING, faults ERROR, the rest INFO.
std::string logJson(double utc, const protocol::Event& event);

}  // namespace craneassist::server::foxglove
